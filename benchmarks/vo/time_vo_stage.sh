#!/bin/bash
# Times the vo stage (`pavemap vo FLIGHT -o OUT`) of one or more pavemap binaries, one after the
# other, and prints per binary: the load average before/after, wall, user + sys CPU, both per
# frame, peak RSS, and the per-thread means from vo_report.json (the front end's CPU on the
# prefetch threads, tracking and mapping CPU on the tracking thread). With two binaries it also
# says whether trajectory.tum, keyframes.tum and map.bin are byte-identical to the first's.
#
#   benchmarks/vo/time_vo_stage.sh [--frames N] [--work DIR] FLIGHT BINARY...
#
# VO_RT=1 runs each binary under real-time priority (`chrt -f 1`, root only; its threads
# inherit it), so that on a machine loaded by other jobs the wall time is close to an idle
# machine's (the other jobs wait meanwhile; the kernel still leaves them 5 % of each second).
#
# Example (results/vo_speed.md, session 4):
#   benchmarks/vo/time_vo_stage.sh /tmp/pavemap-speed-final/flight_60s /tmp/before/pavemap build-vo/pipelines/pavemap
set -euo pipefail

frames=0
work=$(mktemp -d /tmp/time_vo_stage.XXXXXX)
while [[ $# -gt 0 ]]; do
  case "$1" in
    --frames) frames=$2; shift 2 ;;
    --work) work=$2; shift 2 ;;
    *) break ;;
  esac
done
if [[ $# -lt 2 ]]; then
  echo "usage: $0 [--frames N] [--work DIR] FLIGHT BINARY..." >&2
  exit 2
fi
flight=$1
shift
mkdir -p "$work"
echo "flight $flight, frames ${frames/#0/all}, real-time priority ${VO_RT:-0}, $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(date -u '+%Y-%m-%d %H:%M UTC')"
first=""
index=0
for binary in "$@"; do
  index=$((index + 1))
  out="$work/run$index"
  rm -rf "$out"
  load_before=$(cut -d' ' -f1-3 /proc/loadavg)
  prefix=()
  [[ "${VO_RT:-0}" = 1 ]] && prefix=(chrt -f 1)
  "${prefix[@]}" /usr/bin/time -f "%e %U %S %M" -o "$out.time" "$binary" vo "$flight" -o "$out" --max-frames "$frames" \
    >"$out.log" 2>&1
  load_after=$(cut -d' ' -f1-3 /proc/loadavg)
  python3 - "$binary" "$out" "$load_before" "$load_after" <<'PY'
import json, statistics, sys
binary, out, before, after = sys.argv[1:]
wall, user, system, rss_kb = open(out + ".time").read().split()
frames = json.load(open(out + "/vo_report.json"))["report"]["frames"]
mean = lambda key: statistics.mean(f.get(key, 0.0) for f in frames)
cpu = float(user) + float(system)
n = len(frames)
print(f"{binary}: load {before} / {after}; wall {float(wall):.2f} s ({1000 * float(wall) / n:.1f} ms/frame), "
      f"user + sys {user} + {system} = {cpu:.2f} s ({1000 * cpu / n:.1f} ms/frame), peak RSS {int(rss_kb) // 1024} MiB; "
      f"per frame: features {mean('features_cpu_ms'):.2f} ms CPU, tracking {mean('tracking_cpu_ms'):.2f}, "
      f"mapping {mean('mapping_cpu_ms'):.2f} ({n} frames)")
PY
  if [[ -z "$first" ]]; then
    first=$out
  else
    same=yes
    for file in trajectory.tum keyframes.tum map.bin; do
      cmp -s "$first/$file" "$out/$file" || same="no ($file differs)"
    done
    echo "  byte-identical to the first binary's trajectory.tum, keyframes.tum, map.bin: $same"
  fi
done
