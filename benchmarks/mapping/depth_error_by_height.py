#!/usr/bin/env python3
"""Signed pothole depth errors (candidate max depth - true depth) of detected potholes deeper
than 3 cm, grouped by flight height (read from the benchmark flight names, "_h<metres>_";
3 m when the name has none) and pose source, over scripts/benchmark_mapping.sh work dirs
(their damage_score.json files, written by tests/mapping/score_damage.py).

  benchmarks/mapping/depth_error_by_height.py WORK_DIR [WORK_DIR...]
"""
import collections
import glob
import json
import os
import re
import sys


def main():
    errors = collections.defaultdict(list)
    for work in sys.argv[1:]:
        for path in sorted(glob.glob(os.path.join(work, "*", "*_on", "damage_score.json"))):
            flight = os.path.basename(os.path.dirname(os.path.dirname(path)))
            poses = "ground truth" if os.path.basename(os.path.dirname(path)) == "gt_on" else "VO + BA"
            match = re.search(r"_h([\d.]+)_", flight)
            height = float(match.group(1)) if match else 3.0
            for pothole in json.load(open(path))["potholes"]:
                if pothole.get("detected") and pothole["true_depth_m"] > 0.03:
                    errors[(height, poses)].append(100.0 * pothole["depth_error_m"])
    print("| height m | poses | potholes | mean cm | min cm | max cm |")
    print("|---:|---|---:|---:|---:|---:|")
    for (height, poses), values in sorted(errors.items()):
        print(f"| {height:g} | {poses} | {len(values)} | {sum(values) / len(values):+.2f} | "
              f"{min(values):+.2f} | {max(values):+.2f} |")


if __name__ == "__main__":
    main()
