#!/usr/bin/env python3
"""Totals of several scripts/benchmark_mapping.sh work dirs (motion stereo on): potholes deeper
than 3 cm detected / enclosed by the map, false candidates per 100 m2 of mapped road, the
largest |depth error| and each map's cloud-to-surface RMS, per pose source.
  benchmarks/mapping/total_runs.py LABEL=WORK_DIR[,WORK_DIR...] [LABEL=...]"""
import glob
import json
import os
import sys


def total(dirs):
    out = {}
    for d in dirs:
        for f in sorted(glob.glob(os.path.join(d, "bench*", "*_on", "damage_score.json"))):
            run = os.path.basename(os.path.dirname(f))[:-len("_on")]
            score = json.load(open(f))
            fit = json.load(open(os.path.join(os.path.dirname(f), "eval.json")))
            a = out.setdefault(run, dict(det=0, enc=0, false=0, area=0.0, maxerr=0.0, rms=[]))
            a["det"] += score["deep_enclosed_detected"]
            a["enc"] += score["deep_potholes_enclosed"]
            a["false"] += score["false_candidates"]
            a["area"] += score["mapped_road_area_m2"]
            if score["max_abs_depth_error_m"] is not None:
                a["maxerr"] = max(a["maxerr"], score["max_abs_depth_error_m"])
            a["rms"].append(round(fit["cloud_to_surface"]["rms_m"] * 100, 2))
    for run, a in out.items():
        print(f"  {run:6s}: potholes >3 cm detected {a['det']}/{a['enc']} = "
              f"{100 * a['det'] / a['enc']:.1f} %, false {a['false']} on {a['area']:.0f} m2 = "
              f"{100 * a['false'] / a['area']:.2f} per 100 m2, largest |depth error| "
              f"{100 * a['maxerr']:.2f} cm, RMS cm {a['rms']}")


for arg in sys.argv[1:]:
    label, dirs = arg.split("=", 1)
    print(f"{label} ({dirs})")
    total(dirs.split(","))
