#!/usr/bin/env python3
"""Mean depth error over each detected pothole's floor (map points within 0.6 of its true
ellipse, where the rendered floor is flat) next to its max-depth error, by flight height and
pose source, over scripts/benchmark_mapping.sh work dirs. A floor that reads right on average
while its max reads deep says the max's excess is the noise's maximum over the floor.

  benchmarks/mapping/pothole_floor_error.py WORK_DIR [WORK_DIR...]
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

FLOOR_RHO = 0.6  # the synthetic floor is flat inside 0.72 of the ellipse (src/synth/road_scene.cc)


def floor_mask(cloud, pothole):
    """Map points within FLOOR_RHO of the pothole's true ellipse."""
    return normalised_radius(cloud["x"], cloud["y"], pothole) < FLOOR_RHO


def main():
    errors = collections.defaultdict(list)  # (height, poses) -> [(floor error, max error) cm]
    for work in sys.argv[1:]:
        for flight_dir in sorted(glob.glob(os.path.join(work, "*", "flight"))):
            stretch = os.path.dirname(flight_dir)
            height = flight_height_m(os.path.basename(stretch))
            truth = json.load(open(os.path.join(flight_dir, "groundtruth", "damage.json")))
            for run_dir, poses, detected in deep_detections(stretch):
                cloud, _ = read_ply(os.path.join(run_dir, "map.ply"))
                for pothole in truth["potholes"]:
                    if pothole["id"] not in detected:
                        continue
                    floor = floor_mask(cloud, pothole)
                    if floor.sum() < 20:
                        continue
                    # Positive: reads deeper than the truth.
                    floor_error = -np.mean(cloud["scalar_height"][floor]) - pothole["depth_m"]
                    max_error = detected[pothole["id"]]["depth_error_m"]
                    errors[(height, poses)].append((100 * floor_error, 100 * max_error))
    for (height, poses), values in sorted(errors.items()):
        values = np.array(values)
        print(f"height {height:g} m, {poses}: {len(values)} potholes, floor mean error "
              f"{values[:, 0].mean():+.2f} cm, max-depth error {values[:, 1].mean():+.2f} cm")


if __name__ == "__main__":
    main()
