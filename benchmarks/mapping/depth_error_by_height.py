#!/usr/bin/env python3
"""Signed pothole depth errors (candidate max depth - true depth) of detected potholes deeper
than 3 cm, grouped by flight height (read from the benchmark flight names, "_h<metres>_";
3 m when the name has none) and pose source, over scripts/benchmark_mapping.sh work dirs
(their damage_score.json files, written by tests/mapping/score_damage.py).

  benchmarks/mapping/depth_error_by_height.py WORK_DIR [WORK_DIR...]
"""
import collections
import glob
import os
import sys

from benchmark_runs import deep_detections, flight_height_m


def main():
    errors = collections.defaultdict(list)
    for work in sys.argv[1:]:
        for stretch in sorted(glob.glob(os.path.join(work, "*"))):
            height = flight_height_m(os.path.basename(stretch))
            for _, poses, detected in deep_detections(stretch):
                for pothole in detected.values():
                    errors[(height, poses)].append(100.0 * pothole["depth_error_m"])
    print("| height m | poses | potholes | mean cm | min cm | max cm |")
    print("|---:|---|---:|---:|---:|---:|")
    for (height, poses), values in sorted(errors.items()):
        print(f"| {height:g} | {poses} | {len(values)} | {sum(values) / len(values):+.2f} | "
              f"{min(values):+.2f} | {max(values):+.2f} |")


if __name__ == "__main__":
    main()
