#!/usr/bin/env python3
"""Builds results/vo.md from the runs of vo_accuracy.sh (no hand-edited numbers)."""
import datetime
import json
import math
import os
import subprocess
import sys


def distance_flown(poses_path):
    points = []
    with open(poses_path) as f:
        for line in f:
            if line.startswith('#') or not line.strip():
                continue
            v = [float(x) for x in line.split()]
            points.append(v[1:4])
    return sum(math.dist(a, b) for a, b in zip(points, points[1:])), len(points)


def percentile(values, q):
    values = sorted(values)
    if not values:
        return float('nan')
    position = q * (len(values) - 1)
    low = int(math.floor(position))
    high = min(len(values) - 1, low + 1)
    return values[low] + (position - low) * (values[high] - values[low])


def main():
    root, work = sys.argv[1], sys.argv[2]
    extra = ' '.join(sys.argv[3:])
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    rows = []
    timing = []
    for name in sorted(os.listdir(work)):
        flight = os.path.join(root, name)
        gt = os.path.join(flight, 'groundtruth', 'poses.tum')
        if not os.path.isfile(gt):
            continue
        distance, frames = distance_flown(gt)
        row = {'name': name, 'distance': distance, 'frames': frames}
        if not all(os.path.isfile(os.path.join(work, name, v, 'eval', 'metrics.json'))
                   for v in ('lambda0', 'default')):
            print(f'{name}: runs incomplete, left out', file=sys.stderr)
            continue
        for variant in ('lambda0', 'default'):
            out = os.path.join(work, name, variant)
            metrics = json.load(open(os.path.join(out, 'eval', 'metrics.json')))
            m = metrics['estimates'][0]['metrics']
            report = json.load(open(os.path.join(out, 'vo_report.json')))
            row[variant] = {
                'ate_h': m['ate_horizontal']['rmse'],
                'ate_v': m['ate_vertical']['rmse'],
                'ate_v_max': m['ate_vertical']['max'],
                'tracked': report['summary']['num_tracked'],
                'keyframes': report['summary']['num_keyframes'],
                'gaps': report['report']['gaps'],
                'lambda': report['options']['normal_weight'],
            }
            if variant == 'default':
                frames_stats = report['report']['frames']
                timing.append((name, [f['features_ms'] + f['tracking_ms'] for f in frames_stats],
                               [f['features_cpu_ms'] + f['tracking_cpu_ms'] for f in frames_stats],
                               [f['mapping_cpu_ms'] for f in frames_stats if f['keyframe']]))
        rows.append(row)

    commit = subprocess.run(['git', '-C', repo, 'rev-parse', '--short=12', 'HEAD'],
                            capture_output=True, text=True).stdout.strip()
    cpu = 'unknown'
    with open('/proc/cpuinfo') as f:
        for line in f:
            if line.startswith('model name'):
                cpu = line.split(':', 1)[1].strip()
                break
    load = open('/proc/loadavg').read().split()[:3]
    lines = []
    lines.append('# VO accuracy and speed on synthetic flights')
    lines.append('')
    lines.append('Produced by `benchmarks/vo/vo_accuracy.sh` (this table: `vo_accuracy_table.py`); '
                 'do not edit by hand.')
    lines.append('')
    lines.append(f'- Command: `benchmarks/vo/vo_accuracy.sh build/pipelines/pavemap {root} {work} {extra}`')
    lines.append(f'- Date: {datetime.datetime.utcnow().strftime("%Y-%m-%d %H:%M UTC")}, commit {commit}')
    lines.append(f'- Machine: {os.cpu_count()} cores, {cpu}; load average when the table was '
                 f'written: {" ".join(load)}')
    lines.append('- Method: `pavemap vo` (ground normal n_k per frame from the stereo stage\'s '
                 'ComputeGroundPlane, no dense prior), λ = 0 vs the default λ; `pavemap evaluate` '
                 'against groundtruth/poses.tum, SE(3) Umeyama alignment over the whole flight, '
                 'no GPS. ATE = horizontal RMSE (paper), z = vertical RMSE and max.')
    lines.append('')
    lines.append('| flight | frames | distance (m) | ATE λ=0 (m) | ATE λ=0 (%) | ATE default (m) | '
                 'ATE default (%) | change | z RMSE λ=0 / default (m) | z max λ=0 / default (m) | '
                 'tracked | gaps (default) |')
    lines.append('|---|---|---|---|---|---|---|---|---|---|---|---|')
    for row in rows:
        a, b = row['lambda0'], row['default']
        d = row['distance']
        change = (b['ate_h'] - a['ate_h']) / a['ate_h'] * 100 if a['ate_h'] > 0 else float('nan')
        gaps = '; '.join(f"{g['first_frame']}-{g['last_frame']} {g['reason']} ({g['resumed_by']})"
                         for g in b['gaps']) or 'none'
        lines.append(
            f"| {row['name']} | {row['frames']} | {d:.1f} | {a['ate_h']:.4f} | "
            f"{100 * a['ate_h'] / d:.3f} | {b['ate_h']:.4f} | {100 * b['ate_h'] / d:.3f} | "
            f"{change:+.1f} % | {a['ate_v']:.4f} / {b['ate_v']:.4f} | "
            f"{a['ate_v_max']:.4f} / {b['ate_v_max']:.4f} | {b['tracked']}/{row['frames']} | {gaps} |")
    if rows:
        lam = rows[0]['default']['lambda']
        lines.append('')
        lines.append(f'Default λ = {lam:g}. "change" = (ATE default − ATE λ=0) / ATE λ=0.')
    lines.append('')
    lines.append('## Tracking time per frame (default λ; features + stereo + tracking, '
                 'excluding the dense disparity / ground-normal stage and local mapping)')
    lines.append('')
    lines.append('| flight | wall median (ms) | wall p95 (ms) | CPU median (ms) | CPU p95 (ms) | '
                 'local mapping CPU median per keyframe (ms) |')
    lines.append('|---|---|---|---|---|---|')
    for name, wall, cpu_ms, mapping in timing:
        lines.append(f'| {name} | {percentile(wall, 0.5):.1f} | {percentile(wall, 0.95):.1f} | '
                     f'{percentile(cpu_ms, 0.5):.1f} | {percentile(cpu_ms, 0.95):.1f} | '
                     f'{percentile(mapping, 0.5):.1f} |')
    lines.append('')
    lines.append('Wall times were taken while other jobs loaded the machine (see the load '
                 'average above); the process CPU time is the figure to compare with the '
                 '15 ms target on an idle machine.')
    out = os.path.join(repo, 'results', 'vo.md')
    os.makedirs(os.path.dirname(out), exist_ok=True)
    with open(out + '.tmp', 'w') as f:
        f.write('\n'.join(lines) + '\n')
    os.replace(out + '.tmp', out)
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
