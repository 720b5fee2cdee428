#!/usr/bin/python3
"""How far the VO's image observations are from the true projections of their landmarks.

  benchmarks/vo/observation_errors.py FLIGHT MAP.bin [MAP.bin ...]

FLIGHT is a `pavemap synth` flight (or a view of one, scripts/lib/flight_view.sh) with
groundtruth/poses.tum (matched to the map's frames by timestamp) and groundtruth/disparity (the true left disparity x 256 of every 10th
frame); MAP.bin the sparse map of `pavemap vo FLIGHT` (format in docs/ba.md). A landmark is
scored when its first observation lies in a frame with a true disparity map: its true point is
that observation's pixel at the true depth (bilinear; skipped on depth edges, where the 2 x 2
neighbourhood spans more than 0.5 px), carried by the true poses into the frames of its other
observations. Per map it prints, over those other observations (errors beyond 2 px dropped as
mismatches): their number, the mean error along u and v, the median error length, the per-axis
RMS, and the slope of the u error against the landmark's image motion since its first
observation (a systematic pull of the aligned positions shows there), all in full-resolution
pixels. Needs numpy, scipy and PIL.
"""
import sys
from pathlib import Path

import numpy as np
from PIL import Image
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from concat_sparse_maps import read as read_sparse_map  # noqa: E402

EDGE_SPAN_PX = 0.5
MISMATCH_PX = 2.0


def read_rig(flight):
    import json
    calibration = json.load(open(flight / "calibration.json"))
    return (calibration["fx"], calibration["fy"], calibration["cx"], calibration["cy"],
            calibration["baseline_m"])


def true_disparity_reader(flight):
    lines = open(flight / "frames.csv").read().splitlines()[1:]
    cache = {}

    def at(frame_index, u, v):
        if frame_index not in cache:
            png = flight / "groundtruth" / "disparity" / Path(lines[frame_index].split(",")[1]).name
            cache[frame_index] = (np.asarray(Image.open(png), dtype=np.float32) / 256.0
                                  if png.exists() else None)
        image = cache[frame_index]
        if image is None:
            return None
        x0, y0 = int(np.floor(u)), int(np.floor(v))
        patch = image[y0:y0 + 2, x0:x0 + 2]
        if patch.shape != (2, 2) or (patch <= 0).any() or np.ptp(patch) > EDGE_SPAN_PX:
            return None
        a, c = u - x0, v - y0
        return ((1 - a) * (1 - c) * patch[0, 0] + a * (1 - c) * patch[0, 1] +
                (1 - a) * c * patch[1, 0] + a * c * patch[1, 1])
    return at


def observation_errors(flight, map_path):
    """Rows (error u, error v, motion u since the first observation) in pixels."""
    fx, fy, cx, cy, baseline = read_rig(flight)
    poses = np.loadtxt(flight / "groundtruth" / "poses.tum")
    world_from_cam_rotation = Rotation.from_quat(poses[:, 4:8]).as_matrix()
    world_from_cam_translation = poses[:, 1:4]
    disparity_at = true_disparity_reader(flight)
    _, (frames, _, observations) = read_sparse_map(map_path)
    frame_index = frames["frame_index"][observations["frame_id"]]
    # The true pose of each observation's frame, by timestamp (a view's poses.tum keeps the
    # whole flight's rows).
    pose_row = np.abs(poses[:, 0][None, :] - frames["timestamp_s"][:, None]).argmin(axis=1)
    pose_of = pose_row[observations["frame_id"]]
    order = np.lexsort((frame_index, observations["landmark_id"]))
    rows = []
    landmark = -1
    point_in_world = None
    for k in order:
        observation = observations[k]
        f = frame_index[k]
        u, v = observation["m"][0], observation["m"][1]
        if observation["landmark_id"] != landmark:
            landmark = observation["landmark_id"]
            point_in_world = None
            disparity = disparity_at(f, u, v)
            if disparity is None:
                continue
            depth = fx * baseline / disparity
            point_in_cam = depth * np.array([(u - cx) / fx, (v - cy) / fy, 1.0])
            p = pose_of[k]
            point_in_world = (world_from_cam_rotation[p] @ point_in_cam +
                              world_from_cam_translation[p])
            first_u = u
            continue
        if point_in_world is None:
            continue
        p = pose_of[k]
        point_in_cam = world_from_cam_rotation[p].T @ (point_in_world - world_from_cam_translation[p])
        rows.append((u - (fx * point_in_cam[0] / point_in_cam[2] + cx),
                     v - (fy * point_in_cam[1] / point_in_cam[2] + cy), u - first_u))
    rows = np.array(rows).reshape(-1, 3)
    keep = (np.abs(rows[:, 0]) < MISMATCH_PX) & (np.abs(rows[:, 1]) < MISMATCH_PX)
    return rows[keep]


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    flight = Path(sys.argv[1])
    print("| map | observations | mean u / v px | median px | RMS px | slope u~motion |")
    print("|---|---:|---:|---:|---:|---:|")
    for map_path in sys.argv[2:]:
        rows = observation_errors(flight, map_path)
        if len(rows) < 2:
            print(f"| {map_path} | {len(rows)} | – | – | – | – |")
            continue
        error_u, error_v, motion_u = rows[:, 0], rows[:, 1], rows[:, 2]
        slope = np.polyfit(motion_u, error_u, 1)[0]
        print(f"| {map_path} | {len(rows)} | {error_u.mean():+.4f} / {error_v.mean():+.4f} | "
              f"{np.median(np.hypot(error_u, error_v)):.3f} | "
              f"{np.sqrt((error_u ** 2 + error_v ** 2).mean() / 2):.3f} | {slope:+.2e} |")


if __name__ == "__main__":
    main()
