"""What the pothole scripts of benchmarks/mapping share: the runs of a
scripts/benchmark_mapping.sh work dir and the detected potholes deeper than 3 cm in each.

A work dir holds one directory per flight stretch, with `flight` (the stretch's view of the
flight, ground truth included) and one directory per pose source and motion-stereo setting
(`gt_on`, `vo_ba_on`, ...) holding map.ply, damage.csv and damage_score.json
(tests/mapping/score_damage.py).
"""
import json
import math
import os
import re

import numpy as np

RUNS = (("gt_on", "ground truth"), ("vo_ba_on", "VO + BA"))
DEEP_M = 0.03  # the potholes "deeper than 3 cm"


def flight_height_m(name):
    """The flight height in a benchmark flight's name ("_h<metres>_"); 3 m without one."""
    match = re.search(r"_h([\d.]+)_", name)
    return float(match.group(1)) if match else 3.0


def deep_detections(stretch):
    """(run dir, pose source, {pothole id: score entry}) for each run of the stretch that has
    a score and detected potholes deeper than DEEP_M."""
    for run, poses in RUNS:
        score_path = os.path.join(stretch, run, "damage_score.json")
        if not os.path.exists(score_path):  # e.g. a ground-truth-only run
            continue
        score = json.load(open(score_path))
        detected = {p["id"]: p for p in score["potholes"]
                    if p.get("detected") and p["true_depth_m"] > DEEP_M}
        if detected:
            yield os.path.join(stretch, run), poses, detected


def normalised_radius(x, y, pothole):
    """rho of points (x, y) in a damage.json pothole's ellipse: 1 on its rim."""
    cx, cy = pothole["centre_enu_m"][:2]
    a, b = pothole["semi_axes_m"]
    t = pothole.get("orientation_enu_rad", 0.0)
    dx, dy = x - cx, y - cy
    u = (math.cos(t) * dx + math.sin(t) * dy) / a
    v = (-math.sin(t) * dx + math.cos(t) * dy) / b
    return np.hypot(u, v)
