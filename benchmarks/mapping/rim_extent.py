#!/usr/bin/env python3
"""A rim-to-rim area for the detected potholes: the candidate's region grown over the
8-connected cells whose disc mean of all points' depths is at least K sigma_disc (the road's
disc-level noise around it, as in noise_maximum.py; a prototype on the map's x/y grid), against
the true ellipse's area, over scripts/benchmark_mapping.sh work dirs. Prints the median and
quartiles of the relative area error for K = 1.5, 2, 3 next to those of the reported area_m2
and, when damage.csv has it, of pavemap's own rim_area_m2 (K = 3 on the detector's grid).

  benchmarks/mapping/rim_extent.py WORK_DIR [WORK_DIR...]
"""
import csv
import glob
import os
import sys

import numpy as np
from scipy import ndimage

from benchmark_runs import deep_detections
import noise_maximum as nm

SIGMAS = (1.5, 2.0, 3.0)
EIGHT = np.ones((3, 3))


def region_and_sigma(cloud, centre):
    """The depressed region nearest `centre`, the road's disc means and sigma_disc."""
    g = nm.grids(cloud, centre)
    size = g["all"][0].shape[0]
    middle = size // 2
    depressed = g["depressed"][1] > 0
    labels, _ = ndimage.label(depressed, structure=EIGHT)
    ys, xs = np.nonzero(depressed)
    nearest = np.argmin((ys - middle) ** 2 + (xs - middle) ** 2)
    region = labels == labels[ys[nearest], xs[nearest]]
    road_disc = nm.disc_means(*g["all"], min_cells=10)
    grown = ndimage.binary_dilation(region, structure=EIGHT, iterations=nm.GROW_CELLS)
    rows, cols = np.mgrid[0:size, 0:size]
    ring = ~grown & (np.hypot(rows - middle, cols - middle) * nm.CELL_M < nm.RING_M) & np.isfinite(road_disc)
    sigma = 1.4826 * np.median(np.abs(road_disc[ring] - np.median(road_disc[ring])))
    return region, road_disc, sigma


def extent_area_m2(region, road_disc, sigma, k):
    deep = (np.nan_to_num(road_disc, nan=-1.0) >= k * sigma) | region
    labels, _ = ndimage.label(deep, structure=EIGHT)
    ids = np.unique(labels[region])
    return np.isin(labels, ids[ids > 0]).sum() * nm.CELL_M ** 2


def summary(errors):
    median, low, high = (100 * v for v in np.percentile(errors, [50, 25, 75]))
    return f"median {median:+.0f} %, quartiles {low:+.0f} / {high:+.0f} %"


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    reported, rim_reported, extents = [], [], {k: [] for k in SIGMAS}
    for work in sys.argv[1:]:
        for stretch in sorted(glob.glob(os.path.join(work, "*"))):
            for run_dir, _, detected in deep_detections(stretch):
                candidates = {int(c["id"]): c for c in csv.DictReader(open(os.path.join(run_dir, "damage.csv")))}
                cloud = nm.load_cloud(os.path.join(run_dir, "map.ply"))
                for pothole in detected.values():
                    c = candidates[pothole["largest_candidate"]]
                    region, road_disc, sigma = region_and_sigma(
                        cloud, (float(c["centre_x_m"]), float(c["centre_y_m"])))
                    reported.append(pothole["area_error_rel"])
                    if c.get("rim_area_m2"):
                        rim_reported.append(float(c["rim_area_m2"]) / pothole["true_area_m2"] - 1.0)
                    for k in SIGMAS:
                        area = extent_area_m2(region, road_disc, sigma, k)
                        extents[k].append(area / pothole["true_area_m2"] - 1.0)
    print(f"{len(reported)} detected potholes deeper than 3 cm")
    print("| area | error against the true ellipse |")
    print("|---|---|")
    print(f"| reported area_m2 (deeper than the threshold) | {summary(reported)} |")
    if rim_reported:
        print(f"| reported rim_area_m2 ({len(rim_reported)} with it) | {summary(rim_reported)} |")
    for k in SIGMAS:
        print(f"| region grown while the disc depth >= {k:g} sigma_disc | {summary(extents[k])} |")


if __name__ == "__main__":
    main()
