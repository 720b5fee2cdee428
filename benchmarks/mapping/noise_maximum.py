#!/usr/bin/env python3
"""How much of each detected pothole's max-depth error is the maximum of the map's noise: a
prototype of the correction that results/mapping_depth_bias.md proposes, run on the maps of
scripts/benchmark_mapping.sh work dirs (nothing in pavemap uses it yet).

  benchmarks/mapping/noise_maximum.py WORK_DIR [WORK_DIR...]

Per detected pothole deeper than 3 cm, on a 2 cm grid of the map's x/y around the candidate
(the detector's grid is in its ground frame; on these flights the two differ by the grade):
- d_max: the detector's max depth (deepest 5 cm-disc mean of the depressed cells);
- sigma_disc: the robust sigma of the disc means of ALL points' depths on the intact road
  within 0.75 m (outside the region grown by 4 cells);
- the competing floor F: the region's cells whose disc mean is within K sigma_disc of d_max
  (K = 3: the deepest reads 1-2 sigma above the floor, so 84-98 % of the floor cells stay in F);
- the noise maximum: F's shape translated over the intact road nearby (shifts on a lattice of
  F's extent, up to 1 m, off the grown region, every cell with data), and in each copy the
  largest disc mean of depth; the mean over the copies is what the same maximum reads where
  the true depth is 0. Fewer than 4 copies: no estimate (0).
The corrected depth is d_max minus that mean.
"""
import collections
import csv
import glob
import os
import sys

import numpy as np
from scipy import ndimage

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "mapping"))
from benchmark_runs import deep_detections, flight_height_m  # noqa: E402
from plain_ply_reader import read_ply  # noqa: E402

CELL_M = 0.02             # mapping.damage.cell_size_m
DISC_CELLS = 2            # mapping.damage.max_depth_radius_m 0.05 / cell, rounded down
THRESHOLD_M = 0.015       # -mapping.damage.depth_threshold_m
MIN_OBSERVATIONS = 2      # mapping.damage.min_observations
HALF_WINDOW_M = 1.4
RING_M = 0.75
GROW_CELLS = 4
K_SIGMA = 3.0
MAX_SHIFT_M = 1.0
MIN_COPIES = 4
DISC = [(dx, dy) for dx in range(-DISC_CELLS, DISC_CELLS + 1)
        for dy in range(-DISC_CELLS, DISC_CELLS + 1) if dx * dx + dy * dy <= DISC_CELLS ** 2]


def disc_means(sums, counts, min_cells):
    """Mean of the cell means over the disc about each cell (cells with data only)."""
    cell_mean = np.where(counts > 0, sums / np.maximum(counts, 1), 0.0)
    has = (counts > 0).astype(float)
    total, cells = np.zeros_like(sums), np.zeros_like(sums)
    for dx, dy in DISC:
        total += np.roll(np.roll(cell_mean, -dy, 0), -dx, 1)
        cells += np.roll(np.roll(has, -dy, 0), -dx, 1)
    return np.where(cells >= min_cells, total / np.maximum(cells, 1), np.nan)


def grids(cloud, centre):
    """Per-cell depth sums and counts around `centre`: all points, and the depressed ones."""
    size = int(2 * HALF_WINDOW_M / CELL_M) + 1
    near = (np.abs(cloud["x"] - centre[0]) < HALF_WINDOW_M) & (np.abs(cloud["y"] - centre[1]) < HALF_WINDOW_M)
    ix = np.floor((cloud["x"][near] - centre[0] + HALF_WINDOW_M) / CELL_M).astype(int)
    iy = np.floor((cloud["y"][near] - centre[1] + HALF_WINDOW_M) / CELL_M).astype(int)
    depth = -cloud["height"][near]
    out = {}
    for name, keep in (("all", np.ones(len(depth), bool)), ("depressed", depth > THRESHOLD_M)):
        sums, counts = np.zeros((size, size)), np.zeros((size, size))
        np.add.at(sums, (iy[keep], ix[keep]), depth[keep])
        np.add.at(counts, (iy[keep], ix[keep]), 1)
        out[name] = (sums, counts)
    return out


def noise_maximum(cloud, centre):
    g = grids(cloud, centre)
    size = g["all"][0].shape[0]
    middle = size // 2
    depressed = g["depressed"][1] > 0
    labels, _ = ndimage.label(depressed, structure=np.ones((3, 3)))
    ys, xs = np.nonzero(depressed)
    nearest = np.argmin((ys - middle) ** 2 + (xs - middle) ** 2)
    region = labels == labels[ys[nearest], xs[nearest]]
    region_disc = np.where(region, disc_means(*g["depressed"], 1), np.nan)
    d_max = np.nanmax(region_disc)
    road_disc = disc_means(*g["all"], min_cells=10)
    grown = ndimage.binary_dilation(region, structure=np.ones((3, 3)), iterations=GROW_CELLS)
    rows, cols = np.mgrid[0:size, 0:size]
    ring = ~grown & (np.hypot(rows - middle, cols - middle) * CELL_M < RING_M) & np.isfinite(road_disc)
    sigma = 1.4826 * np.median(np.abs(road_disc[ring] - np.median(road_disc[ring])))
    fy, fx = np.nonzero(region & (region_disc >= d_max - K_SIGMA * sigma))
    step_y, step_x = fy.max() - fy.min() + 2, fx.max() - fx.min() + 2
    limit = int(MAX_SHIFT_M / CELL_M)
    maxima = []
    for ky in range(-(limit // step_y) - 1, limit // step_y + 2):
        for kx in range(-(limit // step_x) - 1, limit // step_x + 2):
            dy, dx = ky * step_y, kx * step_x
            if (ky, kx) == (0, 0) or np.hypot(dy, dx) > limit:
                continue
            ty, tx = fy + dy, fx + dx
            if ty.min() < 0 or tx.min() < 0 or ty.max() >= size or tx.max() >= size:
                continue
            values = road_disc[ty, tx]
            if grown[ty, tx].any() or not np.all(np.isfinite(values)):
                continue
            maxima.append(values.max())
    correction = float(np.mean(maxima)) if len(maxima) >= MIN_COPIES else 0.0
    return {"d_max": d_max, "sigma_disc": sigma, "floor_cells": len(fy),
            "region_cells": int(region.sum()), "copies": len(maxima), "correction": correction}


def load_cloud(path):
    data, _ = read_ply(path)
    valid = np.isfinite(data["scalar_height"]) & (data["scalar_observations"] >= MIN_OBSERVATIONS)
    return {"x": data["x"][valid], "y": data["y"][valid],
            "height": data["scalar_height"][valid].astype(float)}


def rows_of(work_dirs):
    rows = []
    for work in work_dirs:
        for stretch in sorted(glob.glob(os.path.join(work, "*"))):
            for map_dir, poses, detected in deep_detections(stretch):
                candidates = {int(c["id"]): c for c in csv.DictReader(open(os.path.join(map_dir, "damage.csv")))}
                cloud = load_cloud(os.path.join(map_dir, "map.ply"))
                for pothole in detected.values():
                    candidate = candidates[pothole["largest_candidate"]]
                    centre = (float(candidate["centre_x_m"]), float(candidate["centre_y_m"]))
                    result = noise_maximum(cloud, centre)
                    result.update({"stretch": f"{os.path.basename(work)}/{os.path.basename(stretch)}",
                                   "poses": poses, "id": pothole["id"],
                                   "height_m": flight_height_m(os.path.basename(stretch)),
                                   "true_m": pothole["true_depth_m"]})
                    rows.append(result)
    return rows


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    rows = rows_of(sys.argv[1:])
    print("| stretch | poses | pothole | height m | d_max error cm | sigma_disc cm | F / region cells | "
          "copies | noise maximum cm | corrected error cm |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in sorted(rows, key=lambda r: (r["height_m"], r["stretch"], r["poses"], r["id"])):
        print(f"| {r['stretch']} | {r['poses']} | {r['id']} | {r['height_m']:g} | "
              f"{100 * (r['d_max'] - r['true_m']):+.2f} | {100 * r['sigma_disc']:.2f} | "
              f"{r['floor_cells']} / {r['region_cells']} | {r['copies']} | {100 * r['correction']:.2f} | "
              f"{100 * (r['d_max'] - r['correction'] - r['true_m']):+.2f} |")
    by_height = collections.defaultdict(list)
    for r in rows:
        by_height[r["height_m"]].append(r)
    print()
    print("| height m | potholes | with an estimate | d_max error cm, mean / max | "
          "corrected, mean / max | with an estimate only: d_max / corrected mean cm |")
    print("|---:|---:|---:|---:|---:|---:|")
    for height, group in sorted(by_height.items()):
        raw = np.array([r["d_max"] - r["true_m"] for r in group]) * 100
        fixed = np.array([r["d_max"] - r["correction"] - r["true_m"] for r in group]) * 100
        has = np.array([r["copies"] >= MIN_COPIES for r in group])
        subset = f"{raw[has].mean():+.2f} / {fixed[has].mean():+.2f}" if has.any() else "-"
        print(f"| {height:g} | {len(group)} | {int(has.sum())} | {raw.mean():+.2f} / {raw.max():+.2f} | "
              f"{fixed.mean():+.2f} / {fixed.max():+.2f} | {subset} |")


if __name__ == "__main__":
    main()
