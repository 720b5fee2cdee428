#!/usr/bin/env bash
# Measures the dense map (issue 7) and writes results/mapping.md:
#  1. renders a synthetic flight (pavemap synth, demo preset, photo textures), fuses it with
#     the ground-truth poses (fusion alone, no VO/BA error), scores it against
#     groundtruth/surface.ply and damage.json (benchmarks/mapping/evaluate_map.py);
#  2. SGBM disparity error vs the true disparity, with and without the photometric refinement;
#  3. the real-pavement single-pair test (pothole found).
# Usage: scripts/benchmark_mapping.sh [BUILD_DIR] [DURATION_S]
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build-mapping}"
duration="${2:-8}"
work="$(mktemp -d /tmp/pavemap_mapping_bench.XXXXXX)"
trap 'rm -rf "$work"' EXIT
pavemap="$build/pipelines/pavemap"
python=/usr/bin/python3
cd "$root"

"$pavemap" synth -o "$work/flight" --preset demo --duration-s "$duration" \
  --texture-dir ../shared/data/textures > "$work/synth.log" 2>&1
/usr/bin/time -v "$pavemap" fuse "$work/out" --flight "$work/flight" \
  --poses "$work/flight/groundtruth/poses.tum" --poses-frame enu \
  > "$work/fuse.json" 2> "$work/fuse.log"
$python benchmarks/mapping/evaluate_map.py "$work/out" "$work/flight" --json "$work/eval.json" > /dev/null
"$build/benchmarks/mapping/mapping_refinement_eval" "$work/flight" 0 100 200 2>/dev/null > "$work/refine.txt"
ctest --test-dir "$build" -R '^mapping/real_pavement_map_test$' > "$work/real.txt" 2>&1 || true

{
  echo "# mapping — measured"
  echo
  echo "Produced by \`scripts/benchmark_mapping.sh $*\` on $(date -u '+%Y-%m-%d %H:%M UTC'),"
  echo "commit $(git rev-parse --short=12 HEAD), $(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)),"
  echo "load average at the end: $(cut -d' ' -f1-3 /proc/loadavg) (timings are only indicative above 2)."
  echo
  echo "## Synthetic flight, ground-truth poses (fusion alone)"
  echo
  echo "Flight: \`pavemap synth --preset demo --duration-s $duration --texture-dir ../shared/data/textures\`;"
  echo "fused with \`pavemap fuse OUT --poses groundtruth/poses.tum --poses-frame enu\` (keyframes every 0.3 m), default options."
  echo
  echo '```'
  cat "$work/eval.json"
  echo '```'
  echo
  echo "Fusion summary (\`pavemap fuse\` stdout):"
  echo
  echo '```'
  cat "$work/fuse.json"
  grep -E "Maximum resident|Elapsed" "$work/fuse.log" || true
  echo '```'
  echo
  echo "## SGBM disparity vs truth, and the photometric refinement (mapping.refinement)"
  echo
  echo '```'
  cat "$work/refine.txt"
  echo '```'
  echo
  echo "## Real pavement pair (model1/L1): mapping/real_pavement_map_test"
  echo
  echo '```'
  grep -E "Test #|tests passed" "$work/real.txt" || true
  echo '```'
} > results/mapping.md
echo "wrote results/mapping.md"
