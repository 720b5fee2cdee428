#!/usr/bin/env bash
# The whole tool in one go: installs the Debian packages (skipped when present), builds, renders
# the synthetic demo flight, reconstructs it, prints the ATE/RDE table and where the map is.
#   scripts/demo.sh [WORK_DIR]          (default /tmp/pavemap-demo)
# Environment: PAVEMAP_BUILD_DIR (default build/), DEMO_DURATION_S (default 10 s of flight),
# DEMO_SKIP_INSTALL=1 to skip scripts/install_deps.sh.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-/tmp/pavemap-demo}"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
duration="${DEMO_DURATION_S:-10}"

if [ "${DEMO_SKIP_INSTALL:-0}" != 1 ]; then "$root/scripts/install_deps.sh"; fi
# Always (re)build: incremental when up to date, and never a stale binary.
PAVEMAP_BUILD_DIR="$build_dir" "$root/scripts/build.sh"
pavemap="$build_dir/pipelines/pavemap"

start=$(date +%s)
mkdir -p "$work"
flight="$work/flight"
if [ ! -f "$flight/frames.csv" ]; then
  echo "== rendering a ${duration} s synthetic demo flight into $flight"
  textures=()
  if [ -d "$root/../shared/data/textures/asphalt" ]; then
    textures=(--texture-dir "$root/../shared/data/textures")
  fi
  "$pavemap" synth --preset demo --duration-s "$duration" "${textures[@]}" -o "$flight"
fi
echo "== reconstructing (stages are cached: a rerun is instant)"
"$pavemap" reconstruct "$flight" -o "$work/out"

echo
echo "== ATE / RDE against the flight's GPS ($work/out/eval/tables.md)"
cat "$work/out/eval/tables.md"
if [ -f "$work/out/eval_groundtruth/tables.md" ]; then
  echo
  echo "== against the synthetic ground truth ($work/out/eval_groundtruth/tables.md)"
  cat "$work/out/eval_groundtruth/tables.md"
fi
echo
python3 - "$work/out/report.json" <<'PY'
import json, sys
r = json.load(open(sys.argv[1]))
print("frames %d, %.1f s wall, %.1f frames/s, peak RSS %.0f MiB" % (
    r["num_frames"], r["wall_s"], r["frames_per_s"], r["peak_rss_mib"]))
for name, stage in r["stages"].items():
    s = stage["summary"]
    print("  %-6s %s %8.1f ms/frame" % (name, "ran    " if stage["ran"] else "cached ", s.get("ms_per_frame", 0.0)))
PY
echo
echo "PLY map: $work/out/map.ply"
echo "trajectory: $work/out/trajectory_enu.tum (ENU), report: $work/out/report.json"
echo "demo finished in $(( $(date +%s) - start )) s"
