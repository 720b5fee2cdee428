#!/usr/bin/env bash
# Produces results/eval.md: agreement with evo on KITTI 00 and the speed of `pavemap evaluate`
# on a 26 000-frame trajectory against 10 Hz GPS.
#   benchmarks/eval/run_eval_results.sh [BUILD_DIR]   (default build-eval; run from the repo root)
set -euo pipefail
cd "$(dirname "$0")/../.."
build="${1:-build-eval}"
nice cmake --build "$build" --target eval_bench -j2 >/dev/null
# The binary links every module; while another module is half-written, reuse the last one.
if ! nice cmake --build "$build" --target pavemap -j2 >/dev/null 2>&1; then
  echo "warning: could not rebuild $build/pipelines/pavemap; using the existing binary" >&2
fi
data=../shared/data/trajectories/kitti00
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT

ape_cmd="$build/pipelines/pavemap evaluate --reference $data/KITTI_00_gt.txt --reference-times $data/KITTI_00_gt_times.txt --estimate orbslam2=$data/KITTI_00_ORB.txt --estimate-times orbslam2=$data/KITTI_00_gt_times.txt --no-plots -o OUT"
have_kitti=0
if [ -d "$data" ]; then
  have_kitti=1
  GLOG_minloglevel=1 ${ape_cmd/OUT/$out/kitti} >/dev/null
fi
load_before=$(cut -d' ' -f1-3 /proc/loadavg)
bench=$(GLOG_minloglevel=1 nice "$build/benchmarks/eval/eval_bench" --benchmark_min_time=1 2>/dev/null | grep -E '^BM_|^Benchmark|^---')
load_after=$(cut -d' ' -f1-3 /proc/loadavg)

{
  echo "# Evaluation module: agreement with evo, speed"
  echo
  echo "Produced by \`benchmarks/eval/run_eval_results.sh\` (never edited by hand)."
  echo
  echo "- date: $(date -u '+%Y-%m-%d %H:%M UTC')"
  echo "- commit: $(git rev-parse --short=12 HEAD)$(git diff --quiet -- eval || echo ' (eval/ modified)')"
  echo "- machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
  echo "- load average (1/5/15 min) before / after the benchmark: $load_before / $load_after"
  echo
  echo "## KITTI 00, ORB-SLAM2 stereo estimate vs ground truth (../shared/data/trajectories/kitti00)"
  echo
  if [ "$have_kitti" = 1 ]; then
    echo "Command: \`${ape_cmd/OUT/\/tmp\/kitti}\`"
    echo
    /usr/bin/env python3 - "$out/kitti/metrics.json" <<'PY'
import json, sys
m = json.load(open(sys.argv[1]))["estimates"][0]["metrics"]
evo_ape = dict(rmse=1.30345, mean=1.15700, median=1.06562, sd=0.60028, min=0.06931, max=3.58795)
evo_rpe = dict(rmse=0.22626, mean=0.16902, median=0.13848, max=1.27221)
print("| metric | statistic | evo (README) | pavemap | difference (m) |")
print("|---|---|---:|---:|---:|")
for label, key, ref in (("APE 3-D, SE(3)-aligned (evo_ape -a)", "ate_3d", evo_ape),
                        ("RPE translation, δ = 10 m, consecutive pairs (evo_rpe)", "rpe_translation", evo_rpe)):
    for stat, value in ref.items():
        ours = m[key][stat]
        print(f"| {label} | {stat} | {value:.5f} | {ours:.5f} | {ours - value:+.1e} |")
print()
print(f"Pairs used by the RPE: {m['rpe_translation']['count']} (evo selects them along the "
      "estimate's path; along the ground truth's path there would be 356, RMSE 0.21814 m).")
print(f"Samples in the APE: {m['ate_3d']['count']}.")
PY
  else
    echo "../shared/data/trajectories/kitti00 is absent on this machine: not measured."
  fi
  echo
  echo "## Speed: 26 000 frames (30 Hz) against 10 Hz GPS (8 667 fixes)"
  echo
  echo "Command: \`nice $build/benchmarks/eval/eval_bench --benchmark_min_time=1\` (Release build)."
  echo "\`BM_EvaluateEstimateInMemory\`: association, Umeyama, ATE, RDE on in-memory poses (what"
  echo "\`reconstruct\` calls). \`BM_RunEvaluateFilesToFiles\`: the whole \`pavemap evaluate\` from"
  echo "trajectory.tum + gps.csv to metrics.json, CSVs and tables (no plots); its wall time includes"
  echo "an fsync per output file. With the load average above 2 the wall times are not trustworthy;"
  echo "the CPU column is the better figure then."
  echo
  echo '```'
  echo "$bench"
  echo '```'
} > results/eval.md
echo "wrote results/eval.md"
