#!/usr/bin/env python3
"""Concatenates pavemap sparse maps (map.bin, format in docs/ba.md) into one longer map.

    scripts/concat_sparse_maps.py OUT.bin IN.bin [IN.bin ...]

Used by the memory benchmark (results/memory.md) to give the full BA a map ten times the
benchmark length without running the VO on 18 000 frames: each input becomes a segment with
its own frames and landmarks (ids, frame indices and timestamps shifted so they stay unique
and increasing), so the segments share no landmark and the BA fixes one gauge per segment.
The keyframe problem has the same size per keyframe as one long flight's (no loop closure:
a long flight's problem is banded too); it is a memory proxy, not an accuracy test.
"""
import sys

import numpy as np

HEADER = np.dtype([("magic", "S8"), ("version", "<u4"), ("frames", "<u8"), ("landmarks", "<u8"),
                   ("observations", "<u8")])
RIG_NORMAL_BYTES = 72 + 24
FRAME = np.dtype([("frame_index", "<i4"), ("timestamp_s", "<f8"), ("is_keyframe", "u1"),
                  ("q", "<f8", 4), ("t", "<f8", 3), ("n", "<f8", 3), ("d", "<f8"),
                  ("ground", "u1")])  # 0 invalid, 1 valid, 2 not measured
LANDMARK = np.dtype([("p", "<f8", 3), ("valid", "u1")])
OBSERVATION = np.dtype([("frame_id", "<i4"), ("landmark_id", "<i4"), ("m", "<f8", 3),
                        ("octave", "<i4"), ("has_right", "u1")])
TRAILER = b"PVMSEND\0"


def read(path):
    data = open(path, "rb").read()
    header = np.frombuffer(data, HEADER, 1)[0]
    # Version 2 only added "not measured" (2) to the ground byte, which is copied as it is.
    assert header["magic"] == b"PVMSPARS" and header["version"] in (1, 2), path
    offset = HEADER.itemsize
    rig_normal = data[offset:offset + RIG_NORMAL_BYTES]
    offset += RIG_NORMAL_BYTES
    parts = []
    for dtype, count in ((FRAME, header["frames"]), (LANDMARK, header["landmarks"]),
                         (OBSERVATION, header["observations"])):
        parts.append(np.frombuffer(data, dtype, int(count), offset).copy())
        offset += dtype.itemsize * int(count)
    assert data[offset:] == TRAILER, path
    return rig_normal, parts


def main():
    out, inputs = sys.argv[1], sys.argv[2:]
    rig_normal = None
    frames, landmarks, observations = [], [], []
    frame_offset = landmark_offset = index_offset = 0
    time_offset = 0.0
    for path in inputs:
        this_rig_normal, (f, l, o) = read(path)
        if rig_normal is None:
            rig_normal = this_rig_normal
        step = float(np.median(np.diff(f["timestamp_s"]))) if len(f) > 1 else 1.0 / 30
        f["frame_index"] += index_offset
        f["timestamp_s"] += time_offset - (f["timestamp_s"][0] if len(f) else 0.0)
        o["frame_id"] += frame_offset
        o["landmark_id"] += landmark_offset
        frames.append(f)
        landmarks.append(l)
        observations.append(o)
        frame_offset += len(f)
        landmark_offset += len(l)
        index_offset = int(f["frame_index"].max()) + 1 if len(f) else index_offset
        time_offset = float(f["timestamp_s"].max()) + step if len(f) else time_offset
    frames = np.concatenate(frames)
    landmarks = np.concatenate(landmarks)
    observations = np.concatenate(observations)
    header = np.zeros(1, HEADER)
    header[0] = (b"PVMSPARS", 2, len(frames), len(landmarks), len(observations))
    with open(out, "wb") as f:
        for part in (header.tobytes(), rig_normal, frames.tobytes(), landmarks.tobytes(),
                     observations.tobytes(), TRAILER):
            f.write(part)
    print("%s: %d frames (%d keyframes), %d landmarks, %d observations" %
          (out, len(frames), int(frames["is_keyframe"].sum()), len(landmarks), len(observations)))


if __name__ == "__main__":
    main()
