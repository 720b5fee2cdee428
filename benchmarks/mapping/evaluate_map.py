#!/usr/bin/env python3
"""Scores a pavemap map (OUT/map.ply + OUT/damage.csv) against a synthetic flight's ground
truth (FLIGHT/groundtruth/surface.ply and damage.json). Both PLYs are read with a plain numpy
reader (tests/mapping/plain_ply_reader.py), distances with scipy's cKDTree.

  evaluate_map.py OUT FLIGHT [--json RESULT.json]

Metrics (DESIGN/issue 7):
  cloud-to-surface: signed vertical distance of each map point to the true heightfield
    (bilinear on the 5 cm grid), reported as mean |d|, RMS, p95 |d| and the bias (mean d);
  completeness: share of the true road grid points (classes asphalt, pothole, crack, patch,
    marking) inside the mapped corridor that have a map point within 2 cm (3-D);
  density: map points per m^2 of mapped road;
  potholes: a pothole is detected when a candidate's centre lies inside its ellipse grown by
    10 cm; depth error = candidate max depth - true depth; area error = candidate area / true
    ellipse area - 1; false candidates: candidates matching no pothole, per 100 m^2 mapped.
"""
import argparse
import csv
import json
import math
import os
import sys

import numpy as np
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "mapping"))
from plain_ply_reader import read_ply  # noqa: E402

ROAD_CLASSES = (0, 1, 2, 3, 4)


def true_height_sampler(surface):
    x, y, z = surface["x"], surface["y"], surface["z"]
    spacing = np.median(np.diff(np.unique(np.round(x, 4))))
    x0, y0 = x.min(), y.min()
    ix = np.round((x - x0) / spacing).astype(np.int64)
    iy = np.round((y - y0) / spacing).astype(np.int64)
    grid = np.full((iy.max() + 1, ix.max() + 1), np.nan)
    grid[iy, ix] = z

    def sample(px, py):
        gx = (px - x0) / spacing
        gy = (py - y0) / spacing
        jx = np.floor(gx).astype(np.int64)
        jy = np.floor(gy).astype(np.int64)
        ok = (jx >= 0) & (jy >= 0) & (jx + 1 < grid.shape[1]) & (jy + 1 < grid.shape[0])
        out = np.full(px.shape, np.nan)
        jx, jy, tx, ty = jx[ok], jy[ok], (gx - np.floor(gx))[ok], (gy - np.floor(gy))[ok]
        out[ok] = (grid[jy, jx] * (1 - tx) * (1 - ty) + grid[jy, jx + 1] * tx * (1 - ty) +
                   grid[jy + 1, jx] * (1 - tx) * ty + grid[jy + 1, jx + 1] * tx * ty)
        return out

    return sample, spacing


def inside_ellipse(px, py, pothole, grow):
    cx, cy = pothole["centre_enu_m"][0], pothole["centre_enu_m"][1]
    a, b = pothole["semi_axes_m"][0] + grow, pothole["semi_axes_m"][1] + grow
    t = pothole.get("orientation_enu_rad", 0.0)
    dx, dy = px - cx, py - cy
    u = math.cos(t) * dx + math.sin(t) * dy
    v = -math.sin(t) * dx + math.cos(t) * dy
    return (u / a) ** 2 + (v / b) ** 2 <= 1.0


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("flight")
    parser.add_argument("--json")
    args = parser.parse_args()

    cloud, _ = read_ply(os.path.join(args.out, "map.ply"))
    surface, _ = read_ply(os.path.join(args.flight, "groundtruth", "surface.ply"))
    damage = json.load(open(os.path.join(args.flight, "groundtruth", "damage.json")))
    candidates = list(csv.DictReader(open(os.path.join(args.out, "damage.csv"))))

    sample, spacing = true_height_sampler(surface)
    d = cloud["z"] - sample(cloud["x"], cloud["y"])
    valid = np.isfinite(d)
    d = d[valid]
    absd = np.abs(d)

    # The mapped corridor: true road grid points within 10 cm (horizontally) of the cloud.
    cloud_xy = np.stack([cloud["x"], cloud["y"]], axis=1)
    tree_xy = cKDTree(cloud_xy)
    road = np.isin(surface["surface_class"], ROAD_CLASSES)
    road_xy = np.stack([surface["x"][road], surface["y"][road]], axis=1)
    near, _ = tree_xy.query(road_xy, k=1, distance_upper_bound=0.10)
    in_corridor = np.isfinite(near)
    tree_xyz = cKDTree(np.stack([cloud["x"], cloud["y"], cloud["z"]], axis=1))
    road_xyz = np.stack([surface["x"][road], surface["y"][road], surface["z"][road]], axis=1)
    dist, _ = tree_xyz.query(road_xyz[in_corridor], k=1, distance_upper_bound=0.02)
    completeness = float(np.mean(np.isfinite(dist))) if len(dist) else 0.0
    mapped_area = float(np.sum(in_corridor)) * spacing * spacing

    potholes = []
    matched = set()
    for p in damage.get("potholes", []):
        centre = p["centre_enu_m"]
        seen = np.isfinite(tree_xy.query([[centre[0], centre[1]]], k=1, distance_upper_bound=0.10)[0][0])
        best = None
        for i, c in enumerate(candidates):
            cx, cy = float(c["centre_x_m"]), float(c["centre_y_m"])
            if inside_ellipse(cx, cy, p, 0.10):
                if best is None or float(c["area_m2"]) > float(candidates[best]["area_m2"]):
                    best = i
        for i, c in enumerate(candidates):
            if inside_ellipse(float(c["centre_x_m"]), float(c["centre_y_m"]), p, 0.10):
                matched.add(i)
        true_area = math.pi * p["semi_axes_m"][0] * p["semi_axes_m"][1]
        entry = {"id": p["id"], "true_depth_m": p["depth_m"], "true_area_m2": true_area,
                 "in_map": bool(seen), "detected": best is not None}
        if best is not None:
            c = candidates[best]
            entry["depth_m"] = float(c["max_depth_m"])
            entry["depth_error_m"] = float(c["max_depth_m"]) - p["depth_m"]
            entry["area_m2"] = float(c["area_m2"])
            entry["area_error_rel"] = float(c["area_m2"]) / true_area - 1.0
        potholes.append(entry)
    false_candidates = [c for i, c in enumerate(candidates) if i not in matched]

    deep = [p for p in potholes if p["in_map"] and p["true_depth_m"] > 0.03]
    result = {
        "num_points": int(len(cloud)),
        "cloud_to_surface": {
            "mean_abs_m": float(np.mean(absd)), "rms_m": float(np.sqrt(np.mean(d * d))),
            "p95_abs_m": float(np.percentile(absd, 95)), "bias_m": float(np.mean(d)),
            "num_scored": int(len(d)),
        },
        "completeness_2cm": completeness,
        "mapped_road_area_m2": mapped_area,
        "density_points_per_m2": float(len(cloud)) / mapped_area if mapped_area > 0 else 0.0,
        "potholes": potholes,
        "potholes_in_map": sum(p["in_map"] for p in potholes),
        "deep_potholes_in_map": len(deep),
        "deep_potholes_detected": sum(p["detected"] for p in deep),
        "num_candidates": len(candidates),
        "false_candidates": len(false_candidates),
        "false_candidates_per_100m2": 100.0 * len(false_candidates) / mapped_area if mapped_area else 0.0,
    }
    text = json.dumps(result, indent=2)
    print(text)
    if args.json:
        with open(args.json, "w") as f:
            f.write(text + "\n")


if __name__ == "__main__":
    main()
