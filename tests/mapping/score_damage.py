#!/usr/bin/env python3
"""Scores the damage candidates of a pavemap map (OUT/damage.csv, OUT/map.ply) against a
synthetic flight's ground truth (FLIGHT/groundtruth/surface.ply, damage.json) and explains
every candidate: what lies under it and which error made it.

  score_damage.py OUT FLIGHT [--json RESULT.json] [--table]

A candidate is a pothole candidate. It is
  * on a pothole when its centre lies in a true pothole's ellipse grown by 10 cm (as
    benchmarks/mapping/evaluate_map.py matches them), or its polygon overlaps the ellipse;
  * on a crack when a true crack polyline passes within 2 cm of its polygon (cracks are
    damage too: such a candidate is not false, but it is counted apart, see docs/mapping.md);
  * false otherwise.
Per pothole: in the map (a map point within 10 cm of its centre, as evaluate_map.py) and
enclosed (at least 95 % of the true grid points of its ellipse grown by 15 cm have a map point
within 10 cm: the whole pothole and a rim of road around it were mapped; a pothole cut by the
map's edge is not, and the detector's enclosure test does not report it); detected, depth
error (candidate max depth - true depth), area error (candidate area / true ellipse area - 1).
Rates are given over the potholes deeper than 3 cm that are in the map and that are enclosed.

Per candidate the height the map gave it is split into three terms, averaged over the map
points inside its polygon whose scalar_height is below the threshold:
  scalar_height = (z_map - z_true)            fusion error (stereo, poses)
                + (z_true - road_true)        true depth below the local intact road
                + (road_true - fitted road)   surface-fit error (the rest)
road_true: a least-squares quadratic through the true surface's asphalt, patch and marking
grid points within 1.2 m of the candidate (potholes, cracks, kerb and shoulder left out).
Also, for the whole map, the cloud-to-surface error after removing the median error of each
5 m x 5 m block ("local"): a map fused on VO/BA poses inherits the trajectory's slow vertical
drift (cm over tens of metres), which moves whole stretches of road but not the heights above
the road that damage is measured by.
Also: the truth classes under the polygon, the share of empty 2 cm cells in a 15 cm ring
around it (the map's border), the mean observations and confidence of its points.
"""
import argparse
import csv
import json
import math
import os
import re
import sys

import numpy as np
from matplotlib.path import Path
from scipy.spatial import cKDTree

sys.path.insert(0, os.path.dirname(__file__))
from plain_ply_reader import read_ply  # noqa: E402

CLASS_NAMES = ["asphalt", "pothole", "crack", "patch", "marking", "shoulder", "kerb"]
DEPTH_THRESHOLD_M = -0.015
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563


def ecef(lat_deg, lon_deg, alt_m):
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    e2 = WGS84_F * (2.0 - WGS84_F)
    n = WGS84_A / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)
    return np.stack([(n + alt_m) * np.cos(lat) * np.cos(lon),
                     (n + alt_m) * np.cos(lat) * np.sin(lon),
                     (n * (1.0 - e2) + alt_m) * np.sin(lat)], axis=-1)


def to_enu_xy(lat_deg, lon_deg, origin):
    """Horizontal ENU of points at the origin's altitude (the polygons are drawn on the road;
    a few cm of altitude change the horizontal position by far less than a micrometre)."""
    lat0, lon0 = math.radians(origin["latitude_deg"]), math.radians(origin["longitude_deg"])
    p0 = ecef(origin["latitude_deg"], origin["longitude_deg"], origin["altitude_m"])
    d = ecef(np.asarray(lat_deg), np.asarray(lon_deg), origin["altitude_m"]) - p0
    east = -math.sin(lon0) * d[..., 0] + math.cos(lon0) * d[..., 1]
    north = (-math.sin(lat0) * math.cos(lon0) * d[..., 0] - math.sin(lat0) * math.sin(lon0) * d[..., 1]
             + math.cos(lat0) * d[..., 2])
    return np.stack([east, north], axis=-1)


def parse_polygon(wkt, georeferenced, origin):
    numbers = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?(?:[eE]-?\d+)?", wkt)]
    pairs = np.array(numbers).reshape(-1, 2)
    if georeferenced:
        return to_enu_xy(pairs[:, 1], pairs[:, 0], origin)
    return pairs


def ellipse_value(x, y, pothole, grow):
    cx, cy = pothole["centre_enu_m"][0], pothole["centre_enu_m"][1]
    a, b = pothole["semi_axes_m"][0] + grow, pothole["semi_axes_m"][1] + grow
    t = pothole.get("orientation_enu_rad", 0.0)
    dx, dy = np.asarray(x) - cx, np.asarray(y) - cy
    u = math.cos(t) * dx + math.sin(t) * dy
    v = -math.sin(t) * dx + math.cos(t) * dy
    return (u / a) ** 2 + (v / b) ** 2


def grown_path(polygon, grow):
    centre = polygon.mean(axis=0)
    out = []
    for p in polygon:
        d = p - centre
        n = np.linalg.norm(d)
        out.append(p + (d / n * grow if n > 0 else 0.0))
    return Path(np.array(out))


def segment_points(polyline, step=0.01):
    pts = []
    for a, b in zip(polyline[:-1], polyline[1:]):
        a, b = np.asarray(a[:2]), np.asarray(b[:2])
        n = max(1, int(math.ceil(np.linalg.norm(b - a) / step)))
        for k in range(n + 1):
            pts.append(a + (b - a) * k / n)
    return np.array(pts) if pts else np.zeros((0, 2))


def quadratic_fit(x, y, z, cx, cy):
    dx, dy = x - cx, y - cy
    a = np.stack([np.ones_like(dx), dx, dy, dx * dx, dx * dy, dy * dy], axis=1)
    coef, *_ = np.linalg.lstsq(a, z, rcond=None)

    def evaluate(px, py):
        ex, ey = px - cx, py - cy
        return coef[0] + coef[1] * ex + coef[2] * ey + coef[3] * ex * ex + coef[4] * ex * ey + coef[5] * ey * ey

    return evaluate


def true_sampler(surface):
    x, y, z = surface["x"], surface["y"], surface["z"]
    spacing = float(np.median(np.diff(np.unique(np.round(x, 4)))))
    x0, y0 = x.min(), y.min()
    ix = np.round((x - x0) / spacing).astype(np.int64)
    iy = np.round((y - y0) / spacing).astype(np.int64)
    grid = np.full((iy.max() + 1, ix.max() + 1), np.nan)
    grid[iy, ix] = z

    def sample(px, py):
        gx, gy = (px - x0) / spacing, (py - y0) / spacing
        jx, jy = np.floor(gx).astype(np.int64), np.floor(gy).astype(np.int64)
        ok = (jx >= 0) & (jy >= 0) & (jx + 1 < grid.shape[1]) & (jy + 1 < grid.shape[0])
        out = np.full(np.shape(px), np.nan)
        jx, jy = jx[ok], jy[ok]
        tx, ty = (gx - np.floor(gx))[ok], (gy - np.floor(gy))[ok]
        out[ok] = (grid[jy, jx] * (1 - tx) * (1 - ty) + grid[jy, jx + 1] * tx * (1 - ty) +
                   grid[jy + 1, jx] * (1 - tx) * ty + grid[jy + 1, jx + 1] * tx * ty)
        return out

    return sample, spacing


def main():
    parser = argparse.ArgumentParser()
    parser.add_argument("out")
    parser.add_argument("flight")
    parser.add_argument("--json")
    parser.add_argument("--table", action="store_true", help="print one line per candidate")
    args = parser.parse_args()

    cloud, comments = read_ply(os.path.join(args.out, "map.ply"))
    georeferenced = any(c.startswith("frame: ENU") or c.startswith("frame ENU") for c in comments)
    surface, _ = read_ply(os.path.join(args.flight, "groundtruth", "surface.ply"))
    with open(os.path.join(args.flight, "groundtruth", "damage.json")) as f:
        damage = json.load(f)
    with open(os.path.join(args.flight, "groundtruth", "origin.json")) as f:
        origin = json.load(f)
    with open(os.path.join(args.out, "damage.csv")) as f:
        candidates = list(csv.DictReader(f))

    sample, spacing = true_sampler(surface)
    cloud_xy = np.stack([cloud["x"], cloud["y"]], axis=1)
    tree_cloud = cKDTree(cloud_xy)
    truth_xy = np.stack([surface["x"], surface["y"]], axis=1)
    tree_truth = cKDTree(truth_xy)
    classes = surface["surface_class"]

    # The mapped road area (as evaluate_map.py): true road grid points within 10 cm of the map.
    road = np.isin(classes, (0, 1, 2, 3, 4))
    near, _ = tree_cloud.query(truth_xy[road], k=1, distance_upper_bound=0.10)
    mapped_area = float(np.sum(np.isfinite(near))) * spacing * spacing
    mapped_length_points = np.isfinite(tree_cloud.query(truth_xy, k=1, distance_upper_bound=0.10)[0])

    crack_points = [segment_points(c["polyline_enu_m"]) for c in damage.get("cracks", [])]
    crack_points = np.concatenate([p for p in crack_points if len(p)]) if crack_points else np.zeros((0, 2))
    crack_tree = cKDTree(crack_points) if len(crack_points) else None
    potholes = damage.get("potholes", [])

    rows = []
    pothole_match = {p["id"]: [] for p in potholes}
    for index, c in enumerate(candidates):
        polygon = parse_polygon(c["polygon_wkt"], georeferenced, origin)
        centre = np.array([float(c["centre_x_m"]), float(c["centre_y_m"])])
        path = Path(polygon)
        row = {"id": int(c["id"]), "x": centre[0], "y": centre[1], "area_m2": float(c["area_m2"]),
               "max_depth_m": float(c["max_depth_m"]), "mean_depth_m": float(c["mean_depth_m"])}
        # Potholes.
        on_pothole = None
        for p in potholes:
            inside = ellipse_value(centre[0], centre[1], p, 0.10) <= 1.0
            overlap = bool(np.any(ellipse_value(polygon[:, 0], polygon[:, 1], p, 0.0) <= 1.0)) or \
                path.contains_point((p["centre_enu_m"][0], p["centre_enu_m"][1]))
            if inside or overlap:
                on_pothole = p["id"]
                pothole_match[p["id"]].append(index)
        row["pothole"] = on_pothole
        # Cracks.
        row["crack"] = False
        if crack_tree is not None:
            near_idx = crack_tree.query_ball_point(centre, r=float(np.max(np.linalg.norm(polygon - centre, axis=1))) + 0.05)
            if near_idx:
                row["crack"] = bool(np.any(grown_path(polygon, 0.02).contains_points(crack_points[near_idx])))
        # Truth classes under the polygon (grown by half a truth cell).
        box = tree_truth.query_ball_point(centre, r=float(np.max(np.linalg.norm(polygon - centre, axis=1))) + 0.2)
        box = np.array(box, dtype=np.int64)
        under = box[grown_path(polygon, 0.5 * spacing).contains_points(truth_xy[box])] if len(box) else box
        hist = np.bincount(classes[under], minlength=7) if len(under) else np.zeros(7, dtype=int)
        row["classes"] = {CLASS_NAMES[k]: int(hist[k]) for k in range(7) if hist[k]}
        ring = box[grown_path(polygon, 0.20).contains_points(truth_xy[box])] if len(box) else box
        ring_classes = np.bincount(classes[ring], minlength=7) if len(ring) else np.zeros(7, dtype=int)
        row["kerb_near"] = bool(ring_classes[6] > 0)
        row["shoulder_near"] = bool(ring_classes[5] > 0)
        row["marking_near"] = bool(ring_classes[4] > 0)
        row["patch_near"] = bool(ring_classes[3] > 0)
        # Map points inside, and below the threshold.
        idx = np.array(tree_cloud.query_ball_point(centre, r=float(np.max(np.linalg.norm(polygon - centre, axis=1))) + 0.02), dtype=np.int64)
        inside = idx[path.contains_points(cloud_xy[idx])] if len(idx) else idx
        low = inside[cloud["scalar_height"][inside] < DEPTH_THRESHOLD_M]
        if len(low) == 0:
            low = inside
        px, py, pz = cloud["x"][low], cloud["y"][low], cloud["z"][low]
        h = cloud["scalar_height"][low].astype(np.float64)
        zt = sample(px, py)
        # The true intact road around it.
        local = np.array(tree_truth.query_ball_point(centre, r=1.2), dtype=np.int64)
        local = local[np.isin(classes[local], (0, 3, 4))] if len(local) else local
        if len(local) >= 30:
            road_fit = quadratic_fit(surface["x"][local], surface["y"][local], surface["z"][local],
                                     centre[0], centre[1])
            road_true = road_fit(px, py)
            row["true_depth_m"] = float(np.nanmean(zt - road_true))
            if len(under):
                row["true_min_m"] = float(np.min(surface["z"][under] - road_fit(surface["x"][under], surface["y"][under])))
        else:
            road_true = np.full(len(px), np.nan)
            row["true_depth_m"] = float("nan")
        row["fusion_error_m"] = float(np.nanmean(pz - zt))
        row["fit_error_m"] = float(np.nanmean(h - (pz - zt) - (zt - road_true)))
        row["height_m"] = float(np.mean(h))
        row["observations"] = float(np.mean(cloud["scalar_observations"][low]))
        row["confidence"] = float(np.mean(cloud["scalar_confidence"][low]))
        # Border: empty 2 cm cells in the 15 cm ring around the polygon.
        gx = np.arange(polygon[:, 0].min() - 0.15, polygon[:, 0].max() + 0.15, 0.02)
        gy = np.arange(polygon[:, 1].min() - 0.15, polygon[:, 1].max() + 0.15, 0.02)
        mx, my = np.meshgrid(gx, gy)
        cells = np.stack([mx.ravel(), my.ravel()], axis=1)
        in_ring = grown_path(polygon, 0.15).contains_points(cells) & ~path.contains_points(cells)
        if np.any(in_ring):
            dist, _ = tree_cloud.query(cells[in_ring], k=1, distance_upper_bound=0.02)
            row["ring_empty"] = float(np.mean(~np.isfinite(dist)))
        else:
            row["ring_empty"] = 0.0
        # The most likely cause.
        if row["pothole"] is not None:
            cause = "pothole"
        elif row["crack"]:
            cause = "crack"
        elif row["kerb_near"]:
            cause = "kerb"
        elif hist[5] * 2 >= max(1, hist.sum()):
            cause = "shoulder"
        elif row["ring_empty"] > 0.3:
            cause = "border"
        elif row.get("true_depth_m", 0.0) < -0.01:
            cause = "true depression"
        elif row["fusion_error_m"] <= row["fit_error_m"]:
            cause = "fusion"
        else:
            cause = "surface fit"
        row["cause"] = cause
        rows.append(row)

    error = cloud["z"] - sample(cloud["x"], cloud["y"])
    finite = np.isfinite(error)
    block_key = (np.floor(cloud["x"][finite] / 5.0).astype(np.int64) * 100003 +
                 np.floor(cloud["y"][finite] / 5.0).astype(np.int64))
    local_error = error[finite].copy()
    for key in np.unique(block_key):
        in_block = block_key == key
        local_error[in_block] -= np.median(local_error[in_block])
    local = {"rms_m": float(np.sqrt(np.mean(local_error ** 2))) if len(local_error) else float("nan"),
             "p95_abs_m": float(np.percentile(np.abs(local_error), 95)) if len(local_error) else float("nan")}

    per_pothole = []
    for p in potholes:
        seen = bool(np.isfinite(tree_cloud.query([p["centre_enu_m"][:2]], k=1, distance_upper_bound=0.10)[0][0]))
        true_area = math.pi * p["semi_axes_m"][0] * p["semi_axes_m"][1]
        around = np.array(tree_truth.query_ball_point(p["centre_enu_m"][:2], r=max(p["semi_axes_m"]) + 0.2), dtype=np.int64)
        if len(around):
            around = around[ellipse_value(truth_xy[around, 0], truth_xy[around, 1], p, 0.15) <= 1.0]
        covered = np.isfinite(tree_cloud.query(truth_xy[around], k=1, distance_upper_bound=0.10)[0]) if len(around) else np.zeros(0, bool)
        enclosed = bool(len(covered) and np.mean(covered) >= 0.95)
        entry = {"id": p["id"], "true_depth_m": p["depth_m"], "true_area_m2": true_area, "in_map": seen,
                 "enclosed": enclosed, "detected": bool(pothole_match[p["id"]])}
        if pothole_match[p["id"]]:
            best = max(pothole_match[p["id"]], key=lambda i: rows[i]["area_m2"])
            # Several candidates on one pothole: the area is their sum, the depth the deepest.
            entry["num_candidates"] = len(pothole_match[p["id"]])
            entry["depth_m"] = max(rows[i]["max_depth_m"] for i in pothole_match[p["id"]])
            entry["depth_error_m"] = entry["depth_m"] - p["depth_m"]
            entry["area_m2"] = sum(rows[i]["area_m2"] for i in pothole_match[p["id"]])
            entry["area_error_rel"] = entry["area_m2"] / true_area - 1.0
            entry["largest_candidate"] = rows[best]["id"]
        per_pothole.append(entry)

    deep = [p for p in per_pothole if p["in_map"] and p["true_depth_m"] > 0.03]
    deep_enclosed = [p for p in deep if p["enclosed"]]
    false_rows = [r for r in rows if r["pothole"] is None and not r["crack"]]
    not_pothole = [r for r in rows if r["pothole"] is None]
    causes = {}
    for r in false_rows:
        causes[r["cause"]] = causes.get(r["cause"], 0) + 1
    depth_errors = [p["depth_error_m"] for p in deep if p["detected"]]
    result = {
        "mapped_road_area_m2": mapped_area,
        "cloud_to_surface_local_5m": local,
        "num_candidates": len(rows),
        "on_pothole": sum(r["pothole"] is not None for r in rows),
        "on_crack_only": sum(r["pothole"] is None and r["crack"] for r in rows),
        "false_candidates": len(false_rows),
        "false_per_100m2": 100.0 * len(false_rows) / mapped_area if mapped_area else 0.0,
        "not_on_pothole_per_100m2": 100.0 * len(not_pothole) / mapped_area if mapped_area else 0.0,
        "false_by_cause": causes,
        "potholes_in_map": sum(p["in_map"] for p in per_pothole),
        "deep_potholes_in_map": len(deep),
        "deep_potholes_detected": sum(p["detected"] for p in deep),
        "deep_potholes_enclosed": len(deep_enclosed),
        "deep_enclosed_detected": sum(p["detected"] for p in deep_enclosed),
        "max_abs_depth_error_m": max((abs(e) for e in depth_errors), default=None),
        "potholes": per_pothole,
        "candidates": rows,
    }
    if args.table:
        print(f"{'id':>4} {'x':>8} {'y':>8} {'area':>6} {'maxd':>6} {'h':>6} {'fus':>6} {'true':>6} "
              f"{'fit':>6} {'obs':>5} {'conf':>5} {'ring':>5}  cause        classes")
        for r in rows:
            print(f"{r['id']:4d} {r['x']:8.2f} {r['y']:8.2f} {r['area_m2']:6.3f} {100 * r['max_depth_m']:6.2f} "
                  f"{100 * r['height_m']:6.2f} {100 * r['fusion_error_m']:6.2f} {100 * r.get('true_depth_m', float('nan')):6.2f} "
                  f"{100 * r['fit_error_m']:6.2f} {r['observations']:5.1f} {r['confidence']:5.2f} {r['ring_empty']:5.2f}  "
                  f"{r['cause']:<12} {r['classes']}")
    summary = {k: v for k, v in result.items() if k != "candidates"}
    print(json.dumps(summary, indent=2))
    if args.json:
        with open(args.json, "w") as f:
            f.write(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()
