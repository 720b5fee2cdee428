#!/usr/bin/env python3
"""How much of a map's cloud-to-surface error a rigid motion could remove: for each map of
scripts/benchmark_mapping.sh work dirs, the vertical error e = z_map - z_true at the map's
points (every 10th), its RMS, and the RMS left after the best least-squares plane
e ~ a + b x + c y (what a small rigid rotation about a horizontal axis plus a vertical offset
does to a near-horizontal map). What stays is the map's bend, e.g. a trajectory's vertical
drift that is not a straight tilt, which no alignment of the whole map can take out.

  benchmarks/mapping/rigid_residual.py WORK_DIR [WORK_DIR...]
"""
import glob
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "mapping"))
from evaluate_map import true_height_sampler  # noqa: E402
from plain_ply_reader import read_ply  # noqa: E402


def rigid_residual(map_path, sample):
    cloud, _ = read_ply(map_path)
    cloud = cloud[::10]
    error = cloud["z"] - sample(cloud["x"], cloud["y"])
    ok = np.isfinite(error)
    x, y, error = cloud["x"][ok], cloud["y"][ok], error[ok]
    design = np.stack([np.ones_like(x), x - x.mean(), y - y.mean()], axis=1)
    plane, *_ = np.linalg.lstsq(design, error, rcond=None)
    residual = error - design @ plane
    rms = float(np.sqrt(np.mean(error ** 2)))
    rms_after = float(np.sqrt(np.mean(residual ** 2)))
    tilt_mrad = 1000.0 * float(np.hypot(plane[1], plane[2]))
    return rms, rms_after, tilt_mrad


def main():
    print("| work dir | flight | poses | RMS cm | RMS after the best plane cm | its tilt mrad |")
    print("|---|---|---|---:|---:|---:|")
    for work in sys.argv[1:]:
        for stretch in sorted(glob.glob(os.path.join(work, "*", "flight"))):
            stretch = os.path.dirname(stretch)
            surface, _ = read_ply(os.path.join(stretch, "flight", "groundtruth", "surface.ply"))
            sample, _ = true_height_sampler(surface)
            for run, label in (("gt_on", "ground truth"), ("vo_ba_on", "VO + BA")):
                path = os.path.join(stretch, run, "map.ply")
                if not os.path.exists(path):
                    continue
                rms, rms_after, tilt = rigid_residual(path, sample)
                print(f"| {work} | {os.path.basename(stretch)} | {label} | {100 * rms:.2f} | "
                      f"{100 * rms_after:.2f} | {tilt:.3f} |", flush=True)


if __name__ == "__main__":
    main()
