#!/usr/bin/python3
"""How much of the feature stereo's disparity error a landmark keeps from frame to frame.

  benchmarks/vo/landmark_disparity_errors.py FLIGHT MAP.bin [MAP.bin ...]

FLIGHT is a `pavemap synth` flight (or a view of one, scripts/lib/flight_view.sh) with
groundtruth/disparity (the true left disparity x 256 of every 10th frame), MAP.bin the sparse
map of `pavemap vo FLIGHT` (format in docs/ba.md). Every stereo observation (u_l, v, u_r) in a
frame with a true disparity map is scored: error = (u_l - u_r) - true disparity at (u_l, v)
(bilinear). Per map it prints the error's mean and RMS over the observations and a one-way
random-effects split of its variance by landmark (landmarks with >= 2 scored observations):
  - "common": the share of the variance that a landmark's observations share (the intraclass
    correlation). Those errors are the same in every frame that sees the landmark, so more
    frames of one landmark do not average them out; only more landmarks do.
  - "landmark-mean RMS": the RMS of the landmarks' mean errors, and what it would be were the
    observations independent (RMS / sqrt(observations per landmark)).
Pixels whose true disparity is unknown (0) or that sit on a depth edge (the 3 x 3 neighbourhood
spans more than 0.5 px) are skipped. Needs numpy and PIL.
"""
import sys
from pathlib import Path

import numpy as np
from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from concat_sparse_maps import read as read_sparse_map  # noqa: E402

EDGE_SPAN_PX = 0.5


def true_disparity_by_frame_index(flight):
    """frame index (row of frames.csv) -> true disparity (float32, px) where rendered."""
    maps = {}
    lines = open(flight / "frames.csv").read().splitlines()[1:]
    for index, line in enumerate(lines):
        left = line.split(",")[1]
        png = flight / "groundtruth" / "disparity" / Path(left).name
        if png.exists():
            maps[index] = np.asarray(Image.open(png), dtype=np.float32) / 256.0
    return maps


def bilinear(image, u, v):
    u0, v0 = np.floor(u).astype(int), np.floor(v).astype(int)
    fu, fv = u - u0, v - v0
    top = image[v0, u0] * (1 - fu) + image[v0, u0 + 1] * fu
    bottom = image[v0 + 1, u0] * (1 - fu) + image[v0 + 1, u0 + 1] * fu
    return top * (1 - fv) + bottom * fv


def scored_observations(flight, map_path):
    """(landmark ids, disparity errors) of the stereo observations in frames with a truth."""
    _, (frames, _, observations) = read_sparse_map(map_path)
    truth = true_disparity_by_frame_index(flight)
    landmark_ids, errors = [], []
    stereo = observations[observations["has_right"] != 0]
    for frame_id in np.unique(stereo["frame_id"]):
        row = int(frames[frame_id]["frame_index"])  # the frame's row in FLIGHT/frames.csv
        disparity = truth.get(row)
        if disparity is None:
            continue
        these = stereo[stereo["frame_id"] == frame_id]
        u, v, u_right = these["m"][:, 0], these["m"][:, 1], these["m"][:, 2]
        height, width = disparity.shape
        inside = (u >= 1) & (u < width - 2) & (v >= 1) & (v < height - 2)
        u, v, u_right, ids = u[inside], v[inside], u_right[inside], these["landmark_id"][inside]
        ui, vi = np.round(u).astype(int), np.round(v).astype(int)
        patch = np.stack([disparity[vi + dv, ui + du] for dv in (-1, 0, 1) for du in (-1, 0, 1)])
        usable = (patch.min(0) > 0) & (patch.max(0) - patch.min(0) <= EDGE_SPAN_PX)
        true_d = bilinear(disparity, u[usable], v[usable])
        errors.append((u[usable] - u_right[usable]) - true_d)
        landmark_ids.append(ids[usable])
    if not errors:
        raise SystemExit(f"{map_path}: no stereo observation in a frame with a true disparity")
    return np.concatenate(landmark_ids), np.concatenate(errors)


def variance_split(landmark_ids, errors):
    """One-way random-effects ANOVA over landmarks with >= 2 observations."""
    order = np.argsort(landmark_ids, kind="stable")
    ids, values = landmark_ids[order], errors[order]
    _, starts, counts = np.unique(ids, return_index=True, return_counts=True)
    keep = counts >= 2
    groups = [values[s:s + c] for s, c in zip(starts[keep], counts[keep])]
    n = np.array([len(g) for g in groups], dtype=float)
    means = np.array([g.mean() for g in groups])
    total_n, k = n.sum(), len(groups)
    grand = np.concatenate(groups).mean()
    within = sum(((g - g.mean()) ** 2).sum() for g in groups) / (total_n - k)
    between = (n * (means - grand) ** 2).sum() / (k - 1)
    n0 = (total_n - (n ** 2).sum() / total_n) / (k - 1)
    common = max(0.0, (between - within) / n0)
    return {"landmarks": k, "observations": int(total_n), "per_landmark": total_n / k,
            "common_share": common / (common + within),
            "landmark_mean_rms": float(np.sqrt((means ** 2).mean())),
            "independent_rms": float(np.sqrt((np.concatenate(groups) ** 2).mean() * (1 / n).mean()))}


def main():
    if len(sys.argv) < 3:
        raise SystemExit(__doc__)
    flight = Path(sys.argv[1])
    for map_path in sys.argv[2:]:
        ids, errors = scored_observations(flight, map_path)
        split = variance_split(ids, errors)
        print(f"{map_path}: {len(errors)} observations, mean {errors.mean():+.4f} px, "
              f"rms {np.sqrt((errors ** 2).mean()):.4f} px; {split['landmarks']} landmarks "
              f"({split['per_landmark']:.1f} observations each): common {split['common_share']:.2f}, "
              f"landmark-mean rms {split['landmark_mean_rms']:.4f} px "
              f"(independent: {split['independent_rms']:.4f})")


if __name__ == "__main__":
    main()
