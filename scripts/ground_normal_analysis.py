#!/usr/bin/python3
"""Ground-truth analysis of the ground-normal factor's two error sources, per flight.

1. Model error: the true local road normal under each frame (a plane fitted to the ground-truth
   surface points the left camera sees, groundtruth/surface.ply) against the single world
   normal n_w the factor assumes: the best one over the whole flight, and the one the VO would
   fix after its first Δ keyframes (the mean over the first `--init-s` seconds). Also against a
   sliding mean over ±W s (what a slowly varying n_w could follow).
2. Measurement error: the VO's per-frame n_k (map.bin of a `pavemap vo` run: the stereo fast
   path of `reconstruct`) against that true normal in the camera frame: bias (mean, per
   tangent axis) and spread (1.4826·MAD), in degrees.
From σ_total = σ_meas ⊕ σ_model the principled weight λ = 1/σ² (cost λ/2·|e|², |e| ≈ angle in
rad) is printed beside the default.

  scripts/ground_normal_analysis.py FLIGHT [VO_DIR] [--every N] [--json OUT]
"""
import argparse
import json
import math
import os
import struct
import sys

import numpy as np


def read_tum(path):
    rows = [l.split() for l in open(path) if l.strip() and not l.startswith("#")]
    return np.array([[float(v) for v in r] for r in rows])


def quat_to_r(q):  # x y z w
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def read_surface(path):
    with open(path, "rb") as f:
        count = 0
        while True:
            line = f.readline().decode().strip()
            if line.startswith("element vertex"):
                count = int(line.split()[2])
            if line == "end_header":
                break
        dtype = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("c", "u1")])
        data = np.frombuffer(f.read(count * dtype.itemsize), dtype=dtype)
    return np.stack([data["x"], data["y"], data["z"]], axis=1), data["c"]


def read_map_frames(path):
    """Frames of a map.bin (docs/ba.md): index -> (timestamp, R cam_from_world, n_k, valid)."""
    blob = open(path, "rb").read()
    magic, version, nf, nl, no = struct.unpack_from("<8sIQQQ", blob, 0)
    assert magic == b"PVMSPARS", path
    offset = 36 + 72 + 24
    frames = {}
    for _ in range(nf):
        idx, ts, kf = struct.unpack_from("<idB", blob, offset)
        q = struct.unpack_from("<4d", blob, offset + 13)
        n = struct.unpack_from("<3d", blob, offset + 13 + 56)
        valid = blob[offset + 101] == 1  # 0 invalid, 2 not measured (version 2)
        frames[idx] = (ts, quat_to_r(q), np.array(n), valid, bool(kf))
        offset += 102
    return frames


def fit_plane(points):
    """Least-squares plane with two trimming rounds (the stereo path is RANSAC + LS)."""
    keep = np.ones(len(points), bool)
    for _ in range(3):
        p = points[keep]
        c = p.mean(axis=0)
        _, _, vt = np.linalg.svd(p - c, full_matrices=False)
        n = vt[2]
        if n[2] < 0:
            n = -n
        r = np.abs((points - c) @ n)
        keep = r < max(0.02, 3.0 * 1.4826 * np.median(r[keep]))
    return n


def angle_deg(a, b):
    return math.degrees(math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b))))


def robust_sigma(v):
    v = np.asarray(v)
    return 1.4826 * np.median(np.abs(v - np.median(v)))


def tilt_drift(gt, est):
    """Roll/pitch error of an estimated trajectory: the world 'up' seen in each camera frame,
    estimate against ground truth, with the estimate's world rotated onto the ENU one (a) by the
    first frame (drift since the start, what a constant n_w fixed at the start can remove) and
    (b) by the best single rotation over the flight."""
    gt_by_t = {round(r[0], 4): r for r in gt}
    pairs = [(gt_by_t[round(r[0], 4)], r) for r in est if round(r[0], 4) in gt_by_t]
    r_gt = [quat_to_r(g[4:8]) for g, _ in pairs]
    r_est = [quat_to_r(e[4:8]) for _, e in pairs]
    align_first = r_gt[0] @ r_est[0].T
    m = sum(a @ b.T for a, b in zip(r_gt, r_est))
    u, _, vt = np.linalg.svd(m)
    align_best = u @ np.diag([1, 1, np.linalg.det(u @ vt)]) @ vt
    up = np.array([0.0, 0.0, 1.0])
    result = {}
    for name, align in (("from_first_frame", align_first), ("best_rotation", align_best)):
        ang = np.array([angle_deg(a.T @ up, b.T @ align.T @ up) for a, b in zip(r_gt, r_est)])
        result[name] = {"rms_deg": float(np.sqrt(np.mean(ang ** 2))), "median_deg": float(np.median(ang)),
                        "max_deg": float(ang.max()), "final_deg": float(ang[-1])}
    result["frames"] = len(pairs)
    return result


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("flight")
    ap.add_argument("vo_dir", nargs="?")
    ap.add_argument("--every", type=int, default=10)
    ap.add_argument("--init-s", type=float, default=3.0,
                    help="span over which the VO's n_w is fixed (Δ keyframes ≈ 3 s)")
    ap.add_argument("--window-s", type=float, default=5.0, help="half width of the sliding mean")
    ap.add_argument("--trajectory", help="a VO trajectory.tum (world_from_cam) whose tilt drift is measured")
    ap.add_argument("--json")
    args = ap.parse_args()

    calib = json.load(open(os.path.join(args.flight, "calibration.json")))
    fx, fy, cx, cy = calib["fx"], calib["fy"], calib["cx"], calib["cy"]
    w, h = calib["image_width"], calib["image_height"]
    gt = read_tum(os.path.join(args.flight, "groundtruth", "poses.tum"))
    surface, _ = read_surface(os.path.join(args.flight, "groundtruth", "surface.ply"))
    frames_csv = [l.split(",") for l in open(os.path.join(args.flight, "frames.csv")).read().split("\n")[1:] if l]
    vo_frames = read_map_frames(os.path.join(args.vo_dir, "map.bin")) if args.vo_dir else {}

    rows = []
    for i in range(0, len(gt), args.every):
        t = gt[i, 0]
        p = gt[i, 1:4]
        r_world_cam = quat_to_r(gt[i, 4:8])
        near = surface[np.abs(surface[:, 0] - p[0]) + np.abs(surface[:, 1] - p[1]) < 12.0]
        pc = (near - p) @ r_world_cam  # = R^T (X - p): points in the camera frame
        z = pc[:, 2]
        ok = z > 0.1
        u = fx * pc[ok, 0] / z[ok] + cx
        v = fy * pc[ok, 1] / z[ok] + cy
        inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        pts = near[ok][inside]
        if len(pts) < 100:
            continue
        n_world = fit_plane(pts)  # ENU, up
        # Normal seen by the camera, with the stereo stage's sign: towards the camera.
        n_cam = r_world_cam.T @ n_world
        if np.dot(n_cam, -(r_world_cam.T @ (pts.mean(0) - p))) < 0:
            n_cam = -n_cam
        rows.append({"i": i, "t": t, "n_world": n_world, "n_cam": n_cam, "r": r_world_cam,
                     "height": float(p[2] - pts[:, 2].mean())})
    nw = np.array([r["n_world"] for r in rows])
    ts = np.array([r["t"] for r in rows])
    best = nw.mean(0); best /= np.linalg.norm(best)
    init = nw[ts <= ts[0] + args.init_s].mean(0); init /= np.linalg.norm(init)
    a_best = np.array([angle_deg(n, best) for n in nw])
    a_init = np.array([angle_deg(n, init) for n in nw])
    a_slide = []
    for k, t in enumerate(ts):
        sel = np.abs(ts - t) <= args.window_s
        m = nw[sel].mean(0); m /= np.linalg.norm(m)
        a_slide.append(angle_deg(nw[k], m))
    a_slide = np.array(a_slide)
    # Frame-to-frame change of the true normal over 1 s (what relative drift sees).
    step = max(1, int(round(30.0 / args.every)))
    a_1s = np.array([angle_deg(nw[k], nw[k + step]) for k in range(len(nw) - step)])

    out = {"flight": os.path.basename(os.path.normpath(args.flight)), "samples": len(rows),
           "model": {
               "best_single_nw_deg": {"median": float(np.median(a_best)), "rms": float(np.sqrt(np.mean(a_best ** 2))),
                                      "max": float(a_best.max())},
               "init_nw_deg": {"median": float(np.median(a_init)), "rms": float(np.sqrt(np.mean(a_init ** 2))),
                               "max": float(a_init.max())},
               "sliding_pm%gs_deg" % args.window_s: {"median": float(np.median(a_slide)),
                                                   "rms": float(np.sqrt(np.mean(a_slide ** 2))),
                                                   "max": float(a_slide.max())},
               "change_over_1s_deg": {"median": float(np.median(a_1s)), "rms": float(np.sqrt(np.mean(a_1s ** 2)))},
           }}
    if vo_frames:
        # n_k against the true normal, in the camera frame, split on the camera's x and z axes
        # (x: rotation about z = roll-like; z: rotation about x = pitch-like for a nadir camera).
        errs, heights = [], []
        for r in rows:
            idx = int(r["i"])  # frame index == row of poses.tum in the synthetic flights
            if idx not in vo_frames or not vo_frames[idx][3]:
                continue
            n_k = vo_frames[idx][2] / np.linalg.norm(vo_frames[idx][2])
            n_t = r["n_cam"]
            # Tangent basis of the true normal: b0 along the camera's x axis (the error there
            # is a rotation about the camera's forward axis: roll for a nadir camera), b1 = n × b0.
            b0 = np.array([1.0, 0.0, 0.0]) - n_t[0] * n_t
            b0 /= np.linalg.norm(b0)
            b1 = np.cross(n_t, b0)
            e = n_k - n_t
            errs.append([math.degrees(e @ b0), math.degrees(e @ b1), 0.0, angle_deg(n_k, n_t)])
            heights.append(r["height"])
        errs = np.array(errs)
        out["measurement"] = {
            "samples": len(errs),
            "bias_deg_b0_b1": [float(v) for v in errs[:, :2].mean(0)],
            "median_bias_deg_b0_b1": [float(v) for v in np.median(errs[:, :2], 0)],
            "robust_sigma_deg_b0_b1": [float(robust_sigma(errs[:, c])) for c in range(2)],
            "angle_deg": {"median": float(np.median(errs[:, 3])), "rms": float(np.sqrt(np.mean(errs[:, 3] ** 2))),
                          "p95": float(np.percentile(errs[:, 3], 95))},
            "mean_height_m": float(np.mean(heights)),
        }
        # σ of one tangent component (the residual has two): measurement ⊕ model after init.
        s_meas = math.radians(float(np.sqrt(np.mean(np.array(out["measurement"]["robust_sigma_deg_b0_b1"]) ** 2))))
        s_model = math.radians(float(np.sqrt(np.mean(a_init ** 2)) / math.sqrt(2)))
        s_tot = math.hypot(s_meas, s_model)
        out["lambda"] = {"sigma_meas_deg": math.degrees(s_meas), "sigma_model_deg": math.degrees(s_model),
                         "sigma_total_deg": math.degrees(s_tot), "lambda_meas_only": 1 / s_meas ** 2,
                         "lambda_total": 1 / s_tot ** 2}
    if args.trajectory:
        out["vo_tilt"] = tilt_drift(gt, read_tum(args.trajectory))
    print(json.dumps(out, indent=1))
    if args.json:
        json.dump(out, open(args.json, "w"), indent=1)


if __name__ == "__main__":
    main()
