#!/usr/bin/env bash
# Per-stage peak memory of the pipeline (issue 9: memory must not grow with flight length).
#   scripts/benchmark_memory.sh LABEL WORK_DIR FLIGHT [FLIGHT...]
# Runs `pavemap vo`, `pavemap ba` and `pavemap fuse` on each flight under /usr/bin/time -v and
# prints one markdown table row per flight and stage: label, flight, frames, stage, peak RSS
# (MiB), wall time, load average before/after. Environment:
#   PAVEMAP_BIN   the binary (default build/pipelines/pavemap)
#   MEMORY_STAGES the stages to run (default "vo ba fuse"; ba/fuse reuse WORK_DIR's vo output)
# Flights of benchmark_speed.sh: /tmp/pavemap-speed-final/flight_60s (1800 frames) and
# flight_60s_x3 (5400: the same images forward, backward, forward).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
label="$1"
work="$2"
shift 2
pavemap="${PAVEMAP_BIN:-$root/build/pipelines/pavemap}"
stages="${MEMORY_STAGES:-vo ba fuse}"
[ -x "$pavemap" ] || { echo "benchmark_memory.sh: $pavemap missing (build first)" >&2; exit 1; }
load() { cut -d' ' -f1-3 /proc/loadavg; }
peak_mib() { awk -F: '/Maximum resident/ {printf "%.0f", $2 / 1024}' "$1"; }
wall() { awk '/Elapsed \(wall clock\)/ {print $NF}' "$1"; }
for flight in "$@"; do
  name="$(basename "$flight")"
  out="$work/$name"
  mkdir -p "$out"
  frames=$(($(wc -l <"$flight/frames.csv") - 1))
  for stage in $stages; do
    case "$stage" in
      vo) cmd=("$pavemap" vo "$flight" -o "$out/vo") ;;
      ba) cmd=("$pavemap" ba "$out/vo") ;;
      fuse) cmd=("$pavemap" fuse "$out/fuse" --flight "$flight" --map "$out/vo/map_ba.bin") ;;
      *) echo "unknown stage $stage" >&2; exit 1 ;;
    esac
    before="$(load)"
    /usr/bin/time -v "${cmd[@]}" >"$out/$stage.log" 2>"$out/$stage.time" ||
      { tail -5 "$out/$stage.log" "$out/$stage.time" >&2; exit 1; }
    echo "| $label | $name | $frames | $stage | $(peak_mib "$out/$stage.time") | $(wall "$out/$stage.time") | $before / $(load) |"
  done
done
