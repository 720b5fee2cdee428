#!/usr/bin/env python3
"""Radial depth profile of each detected pothole (map against the true surface) next to its
max-depth error, over scripts/benchmark_mapping.sh work dirs, and a summary by the pothole's
size in the image (its smaller semi-axis in pixels at the flight's height). It says where in
the pothole the map's depth departs from the truth: at the centre (the max depth) or at the
walls (blur).

  benchmarks/mapping/pothole_profile.py WORK_DIR [WORK_DIR...]

Map depth: mean of -scalar_height over the map points in each band of the normalised radius
rho of the true ellipse. True depth: the same over groundtruth/surface.ply (a 5 cm grid),
relative to a plane fitted to the true surface at rho > 1.3 within 0.6 m of the centre (the
rendered floor is flat inside rho 0.72 with +-10 % gravel on it, src/synth/road_scene.cc).
"""
import collections
import glob
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "mapping"))
from benchmark_runs import deep_detections, flight_height_m, normalised_radius  # noqa: E402
from plain_ply_reader import read_ply  # noqa: E402

BANDS = ((0.0, 0.3), (0.3, 0.5), (0.5, 0.7), (0.7, 0.85), (0.85, 1.0))
NEAR_M = 0.6
ROAD_RHO = 1.3
SMALL_PX = 10.0  # smaller semi-axis below this many pixels: a "small" pothole in the summary


def near(cloud, pothole):
    cx, cy = pothole["centre_enu_m"][:2]
    return (np.abs(cloud["x"] - cx) < NEAR_M) & (np.abs(cloud["y"] - cy) < NEAR_M)


def true_depths(surface, pothole):
    """(rho, depth) of the true surface points near the pothole, depth below the road plane."""
    sel = near(surface, pothole)
    x, y, z = surface["x"][sel], surface["y"][sel], surface["z"][sel]
    rho = normalised_radius(x, y, pothole)
    road = rho > ROAD_RHO
    design = np.c_[x, y, np.ones(len(x))]
    plane = np.linalg.lstsq(design[road], z[road], rcond=None)[0]
    return rho, design @ plane - z


def map_depths(cloud, pothole):
    sel = near(cloud, pothole)
    rho = normalised_radius(cloud["x"][sel], cloud["y"][sel], pothole)
    return rho, -cloud["scalar_height"][sel].astype(float)


def band_means(rho, depth):
    means = []
    for lo, hi in BANDS:
        inside = (rho >= lo) & (rho < hi)
        means.append(float(np.mean(depth[inside])) if inside.any() else float("nan"))
    return means


def profiles(work_dirs, fx_px):
    """One row per detected pothole deeper than 3 cm and pose source."""
    rows = []
    for work in work_dirs:
        for flight_dir in sorted(glob.glob(os.path.join(work, "*", "flight"))):
            stretch = os.path.dirname(flight_dir)
            name = os.path.basename(stretch)
            height = flight_height_m(name)
            truth = json.load(open(os.path.join(flight_dir, "groundtruth", "damage.json")))
            surface, _ = read_ply(os.path.join(flight_dir, "groundtruth", "surface.ply"))
            for run_dir, poses, detected in deep_detections(stretch):
                cloud, _ = read_ply(os.path.join(run_dir, "map.ply"))
                for pothole in truth["potholes"]:
                    if pothole["id"] not in detected:
                        continue
                    rows.append({
                        "stretch": f"{os.path.basename(work)}/{name}", "poses": poses,
                        "id": pothole["id"], "height_m": height,
                        "depth_cm": 100 * pothole["depth_m"],
                        "semi_minor_px": min(pothole["semi_axes_m"]) * fx_px / height,
                        "map_cm": [100 * v for v in band_means(*map_depths(cloud, pothole))],
                        "true_cm": [100 * v for v in band_means(*true_depths(surface, pothole))],
                        "max_error_cm": 100 * detected[pothole["id"]]["depth_error_m"],
                    })
    return rows


def print_rows(rows):
    bands = " | ".join(f"rho {lo:g}-{hi:g} map / true cm" for lo, hi in BANDS)
    print(f"| stretch | poses | pothole | height m | depth cm | semi-minor px | {bands} | max-depth error cm |")
    print("|---|---|---:|---:|---:|---:|" + "---:|" * len(BANDS) + "---:|")
    for r in sorted(rows, key=lambda r: (r["semi_minor_px"], r["stretch"], r["poses"])):
        cells = " | ".join(f"{m:.2f} / {t:.2f}" for m, t in zip(r["map_cm"], r["true_cm"]))
        print(f"| {r['stretch']} | {r['poses']} | {r['id']} | {r['height_m']:g} | {r['depth_cm']:.1f} | "
              f"{r['semi_minor_px']:.1f} | {cells} | {r['max_error_cm']:+.2f} |")


def print_summary(rows):
    groups = collections.defaultdict(list)
    for r in rows:
        groups[r["semi_minor_px"] < SMALL_PX].append(r)
    print()
    print("| smaller semi-axis | potholes | centre (rho < 0.3) map - true cm, mean / max | "
          "rho 0.5-0.85 map - true cm, mean | max-depth error cm, mean / max |")
    print("|---|---:|---:|---:|---:|")
    for small in (True, False):
        group = groups[small]
        if not group:
            continue
        centre = np.array([r["map_cm"][0] - r["true_cm"][0] for r in group])
        walls = np.array([np.nanmean(np.subtract(r["map_cm"][2:4], r["true_cm"][2:4])) for r in group])
        errors = np.array([r["max_error_cm"] for r in group])
        label = f"< {SMALL_PX:g} px" if small else f">= {SMALL_PX:g} px"
        print(f"| {label} | {len(group)} | {np.nanmean(centre):+.2f} / {np.nanmax(centre):+.2f} | "
              f"{np.nanmean(walls):+.2f} | {errors.mean():+.2f} / {errors.max():+.2f} |")


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    fx_px = 425.0  # configs/cameras/realsense_d435i.json, every benchmark flight
    rows = profiles(sys.argv[1:], fx_px)
    print_rows(rows)
    print_summary(rows)


if __name__ == "__main__":
    main()
