#!/usr/bin/env python3
"""Keyframe errors of one VO + BA run against the synthetic ground truth, as the mapping
benchmark sees them: the keyframes put in the truth's frame by tests/mapping/align_to_truth.py
(rotation from the keyframes' attitudes, translation from their mean position), then the 3-D
and vertical RMS of their positions. The vertical RMS is what the dense map's height error
follows (results/mapping_vo_ba_rms.md). Also the scale error of a Sim(3) fit of the positions
(a depth bias of the stereo shows there, not in the vertical error).

  keyframe_errors.py KEYFRAMES.tum GROUNDTRUTH_POSES.tum ALIGNMENT.json

ALIGNMENT.json is align_to_truth.py's output. Prints one JSON object.
"""
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tests", "mapping"))
from align_to_truth import quat_to_matrix, read_tum  # noqa: E402


def sim3_scale(source, target):
    """Umeyama's scale of the similarity that best maps source onto target."""
    sc, tc = source - source.mean(axis=0), target - target.mean(axis=0)
    u, s, vt = np.linalg.svd(sc.T @ tc)
    d = np.ones(3)
    if np.linalg.det(vt.T @ u.T) < 0:
        d[2] = -1.0
    return float((s * d).sum() / (sc ** 2).sum())


def main():
    keyframes, truth = read_tum(sys.argv[1]), read_tum(sys.argv[2])
    with open(sys.argv[3]) as f:
        alignment = json.load(f)
    index = np.clip(np.searchsorted(truth[:, 0], keyframes[:, 0] - 1e-3), 0, len(truth) - 1)
    ok = np.abs(truth[index, 0] - keyframes[:, 0]) < 1e-3
    source, target = keyframes[ok, 1:4], truth[index[ok], 1:4]
    rotation = quat_to_matrix(np.array(alignment["rotation_xyzw"]))
    aligned = source @ rotation.T + np.array(alignment["translation"])
    error = aligned - target
    print(json.dumps({
        "keyframes": int(ok.sum()),
        "path_m": float(np.linalg.norm(np.diff(target, axis=0), axis=1).sum()),
        "rms_3d_m": float(np.sqrt((error ** 2).sum(axis=1).mean())),
        "rms_vertical_m": float(np.sqrt((error[:, 2] ** 2).mean())),
        "rms_horizontal_m": float(np.sqrt((error[:, :2] ** 2).sum(axis=1).mean())),
        "sim3_scale_error": sim3_scale(source, target) - 1.0,
    }))


if __name__ == "__main__":
    main()
