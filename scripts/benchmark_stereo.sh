#!/bin/bash
# Produces results/stereo.md: accuracy of the stereo stage (rendered planes, Middlebury, real
# pavement) and its speed per 824x449 frame (Google Benchmark), with the machine and load.
#
#   scripts/benchmark_stereo.sh [BUILD_DIR] [OUTPUT]     (defaults: build, results/stereo.md)
#
# Needs the targets stereo_eval and stereo_benchmark built in BUILD_DIR, and ../shared/data.
# With the pavemap binary (BUILD_DIR/pipelines/pavemap, or $PAVEMAP_BINARY) it also renders two
# `pavemap synth` flights (demo preset at 3 m and the same at 7 m, 80 frames each) and scores
# them against their true disparity.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build}"
output="${2:-$root/results/stereo.md}"
data="${PAVEMAP_SHARED_DATA:-$root/../shared/data}"
eval_bin="$build/benchmarks/stereo/stereo_eval"
bench_bin="$build/benchmarks/stereo/stereo_benchmark"
frames="${STEREO_EVAL_FRAMES:-6}"
pavemap="${PAVEMAP_BINARY:-$build/pipelines/pavemap}"
for bin in "$eval_bin" "$bench_bin"; do
  [[ -x "$bin" ]] || { echo "missing $bin: build targets stereo_eval stereo_benchmark" >&2; exit 1; }
done
tmp="$(mktemp -d)"
trap 'rm -rf "$tmp"' EXIT

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
"$eval_bin" synth --distances 3,5,7 --frames "$frames" > "$tmp/synth.md"
"$eval_bin" middlebury "$data/stereo_pairs" > "$tmp/middlebury.md"
"$eval_bin" pavement "$data/stereo_pairs" > "$tmp/pavement.md"
if [[ -x "$pavemap" ]]; then
  "$pavemap" synth -o "$tmp/synth_h3" --preset demo --max-frames 80 > /dev/null 2>&1
  echo '{"trajectory": {"height_m": 7.0}}' > "$tmp/h7.json"
  "$pavemap" synth -o "$tmp/synth_h7" --preset demo --max-frames 80 --config "$tmp/h7.json" > /dev/null 2>&1
  "$eval_bin" flight "$tmp/synth_h3" 2> /dev/null > "$tmp/flights.md"
  "$eval_bin" flight "$tmp/synth_h7" 2> /dev/null | tail -n 1 >> "$tmp/flights.md"
fi
load_bench="$(cut -d' ' -f1-3 /proc/loadavg)"
"$bench_bin" --benchmark_min_time=0.5 --benchmark_format=console 2> /dev/null > "$tmp/bench.txt"
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

{
  echo "# Stereo stage: accuracy and speed"
  echo
  echo "Produced by \`scripts/benchmark_stereo.sh $build\` (do not edit by hand)."
  echo
  echo "- date: $(date -u '+%Y-%m-%d %H:%M UTC')"
  echo "- commit: $(git -C "$root" rev-parse --short=12 HEAD)$(git -C "$root" diff --quiet -- src/stereo benchmarks/stereo || echo ' (+ uncommitted changes in src/stereo or benchmarks/stereo)')"
  echo "- machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')"
  echo "- load average (1/5/15 min): $load_before before the accuracy runs, $load_bench before the benchmark, $load_after after"
  echo
  echo "## Rendered planes (known truth)"
  echo
  echo "Command: \`stereo_eval synth --distances 3,5,7 --frames $frames\`. A fixed-seed textured plane"
  echo "(sum of sinusoids, wavelengths 2.5-25 px) rendered exactly for both cameras of the flight rig;"
  echo "disparity errors over valid pixels; angles between estimated and true normals (n_k columns: median"
  echo "over frames, 90 deg counted for an invalid plane)."
  echo
  cat "$tmp/synth.md"
  echo
  if [[ -f "$tmp/flights.md" ]]; then
    echo "## Synthetic flights (\`pavemap synth\`, true disparity every 10th frame)"
    echo
    echo "Commands: \`pavemap synth -o F --preset demo --max-frames 80\` (3 m) and the same with"
    echo "\`--config\` \`{\"trajectory\": {\"height_m\": 7.0}}\`; then \`stereo_eval flight F\`. The true n_k is"
    echo "the least-squares disparity plane of the true disparity map (camber and grade included); the"
    echo "reference normal map is NormalMapFromDisparity of the true disparity (same window)."
    echo
    cat "$tmp/flights.md"
    echo
  fi
  echo "## Middlebury (real stereo with ground truth)"
  echo
  echo "Command: \`stereo_eval middlebury $data/stereo_pairs\`. bad-2.0 counts every ground-truth pixel"
  echo "whose estimate is missing or off by more than 2 px; MAE is over ground-truth pixels with an estimate."
  echo "The search range is set to cover the ground truth for every method. Times are wall clock under the load above."
  echo
  cat "$tmp/middlebury.md"
  echo
  echo "## Real pavement pairs (ZED, 0.5-1 m, no ground truth)"
  echo
  echo "Command: \`stereo_eval pavement $data/stereo_pairs\` (f = 695 px, b = 0.1194 m, full-resolution Compute)."
  echo
  cat "$tmp/pavement.md"
  echo
  echo "## Speed per 824x449 frame (Google Benchmark)"
  echo
  echo "Command: \`stereo_benchmark --benchmark_min_time=0.5\`. Time = wall clock; process_cpu_ms = CPU of"
  echo "all threads per iteration (more robust on a shared machine). Argument = SGBM mode."
  echo
  echo '```'
  cat "$tmp/bench.txt"
  echo '```'
} > "$output"
echo "wrote $output"
