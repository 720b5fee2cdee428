#!/usr/bin/python3
"""Compares two map.ply files of the same flight point by point (same fusion, e.g. before and
after a speed change): how many points match, and for the matched ones the largest position
and height change and the angle between the normals.

Usage: compare_maps.py A/map.ply B/map.ply  ->  prints JSON.
Points are matched by their position rounded to 0.1 mm; a point present in only one map is
counted as unmatched.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tests", "mapping"))
from plain_ply_reader import read_ply  # noqa: E402


def main():
    if len(sys.argv) != 3:
        sys.exit(__doc__)
    a, b = read_ply(sys.argv[1])[0], read_ply(sys.argv[2])[0]
    out = {"points_a": int(len(a)), "points_b": int(len(b))}

    def keys(v):
        q = np.round(np.stack([v["x"], v["y"], v["z"]], axis=1) * 1e4).astype(np.int64)
        return [tuple(r) for r in q]

    index_b = {k: i for i, k in enumerate(keys(b))}
    pairs = [(i, index_b[k]) for i, k in enumerate(keys(a)) if k in index_b]
    out["matched"] = len(pairs)
    if pairs:
        ia = np.array([p[0] for p in pairs])
        ib = np.array([p[1] for p in pairs])
        na = np.stack([a["nx"][ia], a["ny"][ia], a["nz"][ia]], axis=1).astype(np.float64)
        nb = np.stack([b["nx"][ib], b["ny"][ib], b["nz"][ib]], axis=1).astype(np.float64)
        cos = np.clip(np.sum(na * nb, axis=1) / np.linalg.norm(na, axis=1) / np.linalg.norm(nb, axis=1), -1, 1)
        angle = np.degrees(np.arccos(cos))
        out["normal_angle_deg"] = {"median": float(np.median(angle)), "p95": float(np.percentile(angle, 95)),
                                   "p99": float(np.percentile(angle, 99)), "max": float(angle.max())}
        out["max_height_change_m"] = float(np.max(np.abs(a["scalar_height"][ia] - b["scalar_height"][ib])))
        out["colour_identical"] = bool(np.all(a["red"][ia] == b["red"][ib]) and np.all(a["green"][ia] == b["green"][ib]))
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
