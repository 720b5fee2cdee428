#!/usr/bin/python3
"""Error of the frame normals n_k of a sparse map's keyframes against the ground truth.

  benchmarks/ba/frame_normal_error.py MAP.bin GROUNDTRUTH_POSES.tum [--up X Y Z]

For a planar synthetic flight (scene.vertical_profile_scale 0, cross_slope 0, grade 0) the
true ground normal in the world frame is the world's up (0, 0, 1), so n_k's true value in each
keyframe's camera is R_cam_from_world · up. Prints, per tangent component of the true normal:
the bias, standard deviation and RMS of n_k's error (degrees), the robust σ estimate from
keyframe-to-keyframe differences that ba/normal_consistency.cc uses (pooled over both
components), and the lag-1/5/20 autocorrelation of the error. The map file layout is
documented in src/ba/sparse_map_io.h. Needs numpy.
"""
import argparse
import struct

import numpy as np

FRAME_RECORD_BYTES = 102


def read_keyframe_normals(path, keyframes_only=True):
    """(timestamp, normal_in_cam) of the keyframes (or all frames) with a valid ground normal."""
    data = open(path, "rb").read()
    if data[:8] != b"PVMSPARS":
        raise SystemExit(f"{path}: not a pavemap sparse map (magic {data[:8]!r})")
    num_frames, _, _ = struct.unpack_from("<QQQ", data, 12)
    offset = 8 + 4 + 24 + (2 * 4 + 5 * 8 + 3 * 8) + 3 * 8  # header, rig, n_w
    keyframes = []
    for _ in range(num_frames):
        _, timestamp, is_keyframe = struct.unpack_from("<idB", data, offset)
        normal = struct.unpack_from("<3d", data, offset + 69)
        valid = data[offset + 101] == 1  # 0 invalid, 2 not measured (version 2)
        if (is_keyframe or not keyframes_only) and valid:
            keyframes.append((timestamp, np.array(normal)))
        offset += FRAME_RECORD_BYTES
    return keyframes


def read_tum(path):
    poses = {}
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        values = [float(v) for v in line.split()]
        poses[round(values[0], 4)] = values[1:]
    return poses


def rotation_from_quaternion(x, y, z, w):
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def tangent_basis(normal):
    helper = np.array([1.0, 0, 0]) if abs(normal[0]) < 0.9 else np.array([0, 1.0, 0])
    b0 = np.cross(normal, helper)
    b0 /= np.linalg.norm(b0)
    return b0, np.cross(normal, b0)


def autocorrelation(series, lag):
    centred = series - series.mean()
    if lag >= len(series):
        return float("nan")
    return float((centred[:-lag] * centred[lag:]).sum() / (centred * centred).sum())


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("map")
    parser.add_argument("groundtruth")
    parser.add_argument("--up", type=float, nargs=3, default=[0.0, 0.0, 1.0])
    args = parser.parse_args()
    up = np.array(args.up) / np.linalg.norm(args.up)
    poses = read_tum(args.groundtruth)
    errors = []
    for timestamp, normal in read_keyframe_normals(args.map):
        pose = poses.get(round(timestamp, 4))
        if pose is None:
            continue
        world_from_cam = rotation_from_quaternion(*pose[3:7])
        true_normal = world_from_cam.T @ up
        normal = normal / np.linalg.norm(normal)
        if true_normal.dot(normal) < 0:
            true_normal = -true_normal
        b0, b1 = tangent_basis(true_normal)
        difference = normal - true_normal
        errors.append([b0.dot(difference), b1.dot(difference)])
    if len(errors) < 3:
        raise SystemExit("fewer than 3 keyframes matched the ground truth")
    errors = np.degrees(np.array(errors))
    steps = np.abs(np.diff(errors, axis=0)).ravel()
    difference_sigma = 1.4826 * np.median(steps) / np.sqrt(2.0)
    fmt = lambda v: "[" + ", ".join(f"{x:.3f}" for x in v) + "]"
    print(f"keyframes {len(errors)}")
    print(f"bias_deg {fmt(errors.mean(0))} sd_deg {fmt(errors.std(0))} "
          f"rms_deg {fmt(np.sqrt((errors ** 2).mean(0)))}")
    print(f"difference_sigma_deg {difference_sigma:.3f}")
    for lag in (1, 5, 20):
        print(f"autocorrelation_lag{lag} "
              f"{fmt([autocorrelation(errors[:, i], lag) for i in range(2)])}")


if __name__ == "__main__":
    main()
