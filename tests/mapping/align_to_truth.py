#!/usr/bin/env python3
"""Writes an enu_from_world.json (the format pavemap's eval stage writes and `pavemap fuse
--enu-from-world` reads) that aligns a reconstruction's keyframes to the synthetic ground
truth with a rigid SE(3) (no scale: stereo is metric), and prints the keyframes' position
residual after it (ATE RMS, metres). The rotation is the chordal mean of the keyframes'
truth_R_i * est_R_i^T, not a fit of positions: positions along a nearly straight path leave
the roll about the path unobservable (a 6 m segment came out tilted by 0.6 deg, which showed
as 2 cm of cloud-to-surface error that the map does not have). The translation then matches
the mean positions.

  align_to_truth.py KEYFRAMES.tum GROUNDTRUTH_POSES.tum ORIGIN.json OUT.json

Used by scripts/benchmark_mapping.sh to score the map built on the VO/BA poses against the
true surface: the GPS alignment `reconstruct` uses is off by the GPS error (~1 m), which says
nothing about the map's own shape; this alignment leaves only the trajectory's drift and
local pose errors, which is what the map quality depends on.
"""
import json
import sys

import numpy as np


def read_tum(path):
    rows = []
    with open(path) as f:
        for line in f:
            if line.startswith("#") or not line.strip():
                continue
            rows.append([float(v) for v in line.split()])
    return np.array(rows)


def quat_to_matrix(q):
    x, y, z, w = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def main():
    keyframes, truth = read_tum(sys.argv[1]), read_tum(sys.argv[2])
    with open(sys.argv[3]) as f:
        origin = json.load(f)
    # Truth at each keyframe's timestamp (frames share the clock; 1 ms tolerance).
    index = np.searchsorted(truth[:, 0], keyframes[:, 0] - 1e-3)
    index = np.clip(index, 0, len(truth) - 1)
    ok = np.abs(truth[index, 0] - keyframes[:, 0]) < 1e-3
    source = keyframes[ok, 1:4]
    target = truth[index[ok], 1:4]
    if len(source) < 3:
        sys.exit(f"{sys.argv[1]}: fewer than 3 keyframes match the ground truth's timestamps")
    # Chordal mean of truth_R_i est_R_i^T: the rotation closest to their sum.
    total = np.zeros((3, 3))
    for q_est, q_true in zip(keyframes[ok, 4:8], truth[index[ok], 4:8]):
        total += quat_to_matrix(q_true) @ quat_to_matrix(q_est).T
    u, _, vt = np.linalg.svd(total)
    d = np.eye(3)
    if np.linalg.det(u @ vt) < 0:
        d[2, 2] = -1.0
    rotation = u @ d @ vt
    translation = target.mean(axis=0) - rotation @ source.mean(axis=0)
    residual = target - (source @ rotation.T + translation)
    ate = float(np.sqrt(np.mean(np.sum(residual ** 2, axis=1))))
    # Rotation matrix -> quaternion (x, y, z, w).
    m = rotation
    w = np.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2.0
    x = np.copysign(np.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2.0, m[2, 1] - m[1, 2])
    y = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2.0, m[0, 2] - m[2, 0])
    z = np.copysign(np.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2.0, m[1, 0] - m[0, 1])
    out = {
        "scale": 1.0,
        "rotation_xyzw": [float(x), float(y), float(z), float(w)],
        "translation": [float(v) for v in translation],
        "origin_lat_lon_alt": [origin["latitude_deg"], origin["longitude_deg"], origin["altitude_m"]],
        "aligned_to": "ground truth (SE3 over the keyframes)",
        "keyframes": int(len(source)),
        "ate_rms_m": ate,
    }
    with open(sys.argv[4], "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps({"keyframes": int(len(source)), "ate_rms_m": ate,
                      "path_length_m": float(np.sum(np.linalg.norm(np.diff(target, axis=0), axis=1)))}))


if __name__ == "__main__":
    main()
