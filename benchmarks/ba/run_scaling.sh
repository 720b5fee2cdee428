#!/usr/bin/env bash
# Full-BA time against the number of keyframes (100, 400, 1600) and the Ceres-threads
# determinism check; writes results/ba_scaling.md and results/ba_scaling.json.
#   benchmarks/ba/run_scaling.sh [BUILD_DIR]     (default: build)
# The BA runs single-threaded (deterministic mode), so CPU time is the figure to read on a
# shared machine; wall time is recorded beside it with the load average.
set -euo pipefail
cd "$(dirname "$0")/../.."
build="${1:-build}"
bench="$build/benchmarks/ba/ba_bench"
[[ -x "$bench" ]] || { echo "missing $bench (build the ba_bench target)" >&2; exit 1; }
mkdir -p results
json="results/ba_scaling.json"
load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
"$bench" --benchmark_format=console --benchmark_out="$json" --benchmark_out_format=json
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"
python3 - "$json" "$load_before" "$load_after" "$bench" <<'PY'
import json, math, subprocess, sys, datetime
path, load_before, load_after, bench = sys.argv[1:5]
data = json.load(open(path))
rows = [b for b in data["benchmarks"] if b["name"].startswith("BM_FullBa/")]
threads = [b for b in data["benchmarks"] if b["name"].startswith("BM_FullBaCeresThreads/")]
def fit(xs, ys):
    lx = [math.log(x) for x in xs]; ly = [math.log(y) for y in ys]
    mx = sum(lx) / len(lx); my = sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)
kf = [b["keyframes"] for b in rows]
wall = [b["real_time"] for b in rows]
cpu = [b["cpu_time"] for b in rows]
cpu_model = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True).stdout.strip()
out = []
out.append("# Full BA: time against the number of keyframes\n")
out.append("Produced by `benchmarks/ba/run_scaling.sh " + bench.rsplit("/benchmarks", 1)[0] + "` (Google Benchmark `ba_bench`, raw JSON in "
           "`results/ba_scaling.json`); do not edit by hand.\n")
out.append(f"- date (UTC): {datetime.datetime.utcnow():%Y-%m-%d %H:%M}, commit {commit}")
out.append(f"- machine: {nproc} cores, {cpu_model}")
out.append(f"- load average (1/5/15 min) before: {load_before}, after: {load_after} — the machine is shared;"
           " the BA is single-threaded (deterministic mode), so **CPU time** is the reliable figure,"
           " wall time is inflated by the load.")
out.append("- world: tests/ba/synthetic_ba_world.h — 3 m height, 5 cm baseline, 0.3 m between keyframes,"
           " 12 landmarks/m² on a 7 m wide road, 0.5-px noise at level 0, 0.5°/3 cm pose and 3 cm point"
           " perturbations, λ = 10000 (the default); keyframes only (no non-keyframe re-estimation); two solves"
           " (χ² rejection in between when anything is rejected).\n")
out.append("| keyframes | landmarks | residuals | LM iterations | linear solver | CPU time (s) | wall time (s) |")
out.append("|---:|---:|---:|---:|---|---:|---:|")
for b in rows:
    out.append(f"| {int(b['keyframes'])} | {int(b['landmarks'])} | {int(b['residuals'])} | {int(b['iterations'])} | SPARSE_SCHUR | {b['cpu_time']:.3f} | {b['real_time']:.3f} |")
out.append("")
if len(rows) >= 2:
    out.append(f"Fitted growth exponent (least squares on log time vs log keyframes): **CPU {fit(kf, cpu):.2f}**, wall {fit(kf, wall):.2f}"
               " (1 = linear). Per keyframe: " + ", ".join(f"{c / k * 1e3:.1f} ms" for k, c in zip(kf, cpu)) + " CPU.\n")
if threads:
    out.append("## Ceres threads and determinism (400 keyframes, `deterministic: false`)\n")
    out.append("| Ceres threads | CPU time (s) | wall time (s) | max |Δt| vs the 1-thread solution (m) |")
    out.append("|---:|---:|---:|---:|")
    for b in threads:
        t = b["name"].split("/")[2]
        out.append(f"| {t} | {b['cpu_time']:.3f} | {b['real_time']:.3f} | {b['max_diff_vs_1thread_m']:.3g} |")
    out.append("\nA non-zero difference with 2 threads is Ceres' order-dependent multithreaded sums; hence the"
               " default `ba.deterministic: true` (one Ceres thread).\n")
open("results/ba_scaling.md", "w").write("\n".join(out) + "\n")
print(open("results/ba_scaling.md").read())
PY
