#!/usr/bin/env bash
# Full-BA time against the number of keyframes: one problem (100, 400, 1600) and the default
# segmented solve (400, 1600, 3200); and the Ceres-threads determinism check; writes results/ba_scaling.md and results/ba_scaling.json.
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
segmented = [b for b in data["benchmarks"] if b["name"].startswith("BM_FullBaSegmented/")]
threads = [b for b in data["benchmarks"] if b["name"].startswith("BM_FullBaCeresThreads/")]
converged = [b for b in data["benchmarks"] if b["name"].startswith("BM_FullBaConverged/")]
def fit(xs, ys):
    lx = [math.log(x) for x in xs]; ly = [math.log(y) for y in ys]
    mx = sum(lx) / len(lx); my = sum(ly) / len(ly)
    return sum((a - mx) * (b - my) for a, b in zip(lx, ly)) / sum((a - mx) ** 2 for a in lx)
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
def table(title, rows):
    out.append(title + "\n")
    out.append("| keyframes | landmarks | residuals | segments | LM iterations | linear solver | CPU time (s) | wall time (s) | max keyframe centre error (m) |")
    out.append("|---:|---:|---:|---:|---:|---|---:|---:|---:|")
    for b in rows:
        out.append(f"| {int(b['keyframes'])} | {int(b['landmarks'])} | {int(b['residuals'])} | {int(b.get('segments', 1))} | {int(b['iterations'])} | SPARSE_SCHUR | {b['cpu_time']:.3f} | {b['real_time']:.3f} | {b.get('max_center_error_m', float('nan')):.3f} |")
    out.append("")
    if len(rows) >= 2:
        kf = [b["keyframes"] for b in rows]
        wall = [b["real_time"] for b in rows]
        cpu = [b["cpu_time"] for b in rows]
        out.append(f"Fitted growth exponent (least squares on log time vs log keyframes): **CPU {fit(kf, cpu):.2f}**, wall {fit(kf, wall):.2f}"
                   " (1 = linear). Per keyframe: " + ", ".join(f"{c / k * 1e3:.1f} ms" for k, c in zip(kf, cpu)) + " CPU.\n")
table("## One keyframe problem (`ba.segment_min_keyframes` 0)", rows)
if segmented:
    table("## The default: segments of 300 keyframes sharing 100 from 400 keyframes on"
          " (residuals and iterations summed over the segments)", segmented)
if converged:
    out.append("## The centre-error column, and the optimum (800 keyframes, tight tolerances)\n")
    out.append("This world starts every keyframe at the truth plus independent noise, with no drift, and its"
               " straight corridor (5 cm baseline) leaves a weak yaw mode. At the default tolerances the one"
               " solve stops near that drift-free start; solved to tight tolerances (function 1e-12, up to 300"
               " iterations) the one problem's optimum drifts as far as the segments do:\n")
    out.append("| solve | keyframes | segments | LM iterations | CPU time (s) | max keyframe centre error (m) |")
    out.append("|---|---:|---:|---:|---:|---:|")
    for b in converged:
        kind = "one problem" if b["name"].split("/")[2] == "0" else "segments"
        out.append(f"| {kind} | {int(b['keyframes'])} | {int(b.get('segments', 1))} | {int(b['iterations'])} | {b['cpu_time']:.3f} | {b['max_center_error_m']:.3f} |")
    out.append("\nSo the centre errors above measure how far each solve moves from a drift-free start along"
               " that weak mode, not the accuracy of its optimum; the segmented solve's accuracy on real VO"
               " maps (which drift) is in results/ba_segments.md and results/memory.md.\n")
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
