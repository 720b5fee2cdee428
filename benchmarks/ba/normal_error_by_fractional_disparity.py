#!/usr/bin/python3
"""n_k's error against the fractional part of the disparity, on a planar synthetic flight.

  benchmarks/ba/normal_error_by_fractional_disparity.py FLIGHT MAP.bin

FLIGHT is a `pavemap synth` flight over a planar road (the planar twins of
benchmarks/accuracy/planar_twins: the road is the plane z = 0 of the ground-truth world),
MAP.bin the sparse map of `pavemap vo FLIGHT` (its frames' ground normals n_k). For every frame
with a ground-truth disparity map (groundtruth/disparity, every 10th frame) it prints three
errors of the normal, in the components of frame_normal_error.py (1: about the baseline,
2: about the image's vertical), in degrees:
  - "all": a least-squares plane through the true disparity of every pixel (what a plane fit
    of perfect stereo over the whole footprint gives: kerbs, shoulders and potholes included);
  - "road": the same through the pixels within 0.01 px of the true road plane (checks the
    conventions: ~0);
  - "n_k": the VO map's frame normal.
Then n_k's error binned by the fractional part of the disparity at the principal point, and its
correlation with cos/sin of 2π times that fraction: a sub-pixel bias of the stereo shows up as
a periodic dependence (results/normal_test.md, session 22). Needs numpy and PIL.
"""
import argparse
import json
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parent))
from frame_normal_error import (read_keyframe_normals, read_tum,  # noqa: E402
                                rotation_from_quaternion, tangent_basis)


def error_components(normal, truth):
    if truth.dot(normal) < 0:
        normal = -normal
    b0, b1 = tangent_basis(truth)
    difference = normal - truth
    return np.degrees([b0.dot(difference), b1.dot(difference)])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("flight", type=Path)
    parser.add_argument("map")
    args = parser.parse_args()
    calibration = json.load(open(args.flight / "calibration.json"))
    f, cx, cy = calibration["fx"], calibration["cx"], calibration["cy"]
    baseline = calibration["baseline_m"]
    poses = read_tum(args.flight / "groundtruth" / "poses.tum")
    normals = {round(t, 4): n / np.linalg.norm(n)
               for t, n in read_keyframe_normals(args.map, keyframes_only=False)}
    rows = []
    v, u = np.mgrid[0:calibration["image_height"], 0:calibration["image_width"]].astype(float)
    rays = np.stack([(u - cx) / f, (v - cy) / f, np.ones_like(u)], -1)
    for line in open(args.flight / "frames.csv").readlines()[1:]:
        timestamp, left, _ = line.strip().split(",")
        disparity_png = args.flight / "groundtruth" / "disparity" / Path(left).name
        if not disparity_png.exists():
            continue
        timestamp = round(float(timestamp), 4)
        pose = poses.get(timestamp)
        normal = normals.get(timestamp)
        if pose is None or normal is None:
            continue
        cam_from_world = rotation_from_quaternion(*pose[3:7]).T
        down_in_cam = cam_from_world @ np.array([0.0, 0.0, -1.0])
        height = pose[2]
        true_disparity = np.asarray(Image.open(disparity_png)).astype(float) / 256.0
        valid = true_disparity > 0
        plane_disparity = f * baseline * (rays @ down_in_cam) / height
        road = valid & (np.abs(true_disparity - plane_disparity) < 0.01)
        errors = []
        for mask in (valid, road):
            a = np.stack([u[mask], v[mask], np.ones(mask.sum())], 1)
            ka, kb, kc = np.linalg.lstsq(a, true_disparity[mask], rcond=None)[0]
            fitted = np.array([ka * f, kb * f, kc + ka * cx + kb * cy])
            errors.append(error_components(-fitted / np.linalg.norm(fitted), -down_in_cam))
        errors.append(error_components(normal, -down_in_cam))
        centre_disparity = f * baseline * down_in_cam[2] / height
        rows.append([centre_disparity, *np.concatenate(errors)])
    if len(rows) < 3:
        raise SystemExit("fewer than 3 frames with a ground-truth disparity and a frame normal")
    rows = np.array(rows)
    fmt = lambda values: "[" + ", ".join(f"{x:+.3f}" for x in values) + "]"
    print(f"frames {len(rows)}, principal-point disparity {rows[:, 0].min():.3f}-"
          f"{rows[:, 0].max():.3f} px")
    for name, columns in (("all", [1, 2]), ("road", [3, 4]), ("n_k", [5, 6])):
        error = rows[:, columns]
        print(f"{name:5s} bias_deg {fmt(error.mean(0))} rms_deg "
              f"{fmt(np.sqrt((error ** 2).mean(0)))}")
    fraction = rows[:, 0] % 1.0
    for low in np.arange(0.0, 1.0, 0.125):
        in_bin = (fraction >= low) & (fraction < low + 0.125)
        if in_bin.any():
            print(f"fraction {low:.3f}-{low + 0.125:.3f}: frames {in_bin.sum():3d}, "
                  f"n_k error {fmt(rows[in_bin][:, 5:7].mean(0))}")
    for component in (0, 1):
        error = rows[:, 5 + component]
        print(f"component {component + 1}: correlation with cos / sin 2π·fraction "
              f"{np.corrcoef(error, np.cos(2 * np.pi * fraction))[0, 1]:+.2f} / "
              f"{np.corrcoef(error, np.sin(2 * np.pi * fraction))[0, 1]:+.2f}")


if __name__ == "__main__":
    main()
