#!/usr/bin/env bash
# Per-stage peak memory of the pipeline (issue 9: memory must not grow with flight length).
#   scripts/benchmark_memory.sh LABEL WORK_DIR FLIGHT [FLIGHT...]
# Runs `pavemap vo`, `pavemap ba` and `pavemap fuse` on each flight under /usr/bin/time -v and
# prints one markdown table row per flight and stage: label, flight, frames, stage, peak RSS
# (MiB), wall time, load average before/after. Environment:
#   PAVEMAP_BIN   the binary (default build/pipelines/pavemap)
#   MEMORY_STAGES the stages to run (default "vo ba fuse"; ba/fuse reuse WORK_DIR's vo output),
#                 or "reconstruct": one `pavemap reconstruct --threads 2` per flight, its RSS
#                 sampled every 5 s (VmRSS/VmHWM of /proc/PID/status, into WORK_DIR/NAME/
#                 reconstruct.rss) and split by the stage start/end lines of its log: one row
#                 per stage with the process's peak at the stage's end (the high-water mark
#                 never falls, so a stage's own peak shows as a rise; its largest sampled RSS
#                 is printed beside), then the whole run's peak.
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
stage_peaks() {  # stage_peaks RSS_FILE LOG_FILE: "stage hwm_mib max_rss_mib" per stage
  /usr/bin/python3 - "$1" "$2" <<'PY'
import re, sys
samples = []  # (seconds of day, hwm kB, rss kB)
for line in open(sys.argv[1]):
    f = line.split()
    if len(f) >= 5:
        h, m, s = map(int, f[0].split(":"))
        samples.append((3600 * h + 60 * m + s, int(f[2]), int(f[4])))
stages = []  # (name, start, end) from glog lines "Iyyyymmdd hh:mm:ss.us ... stage NAME: running|done"
start = {}
for line in open(sys.argv[2]):
    m = re.match(r"I\d+ (\d+):(\d+):(\d+)\.\d+ .*\] stage (\w+): (running|done)", line)
    if not m:
        continue
    t = 3600 * int(m.group(1)) + 60 * int(m.group(2)) + int(m.group(3))
    if m.group(5) == "running":
        start[m.group(4)] = t
    else:
        stages.append((m.group(4), start.get(m.group(4), t), t))
for name, t0, t1 in stages:
    inside = [s for s in samples if t0 <= s[0] <= t1 + 5]
    if inside:
        print(name, round(max(s[1] for s in inside) / 1024), round(max(s[2] for s in inside) / 1024))
PY
}
for flight in "$@"; do
  name="$(basename "$flight")"
  out="$work/$name"
  mkdir -p "$out"
  frames=$(($(wc -l <"$flight/frames.csv") - 1))
  if [ "$stages" = reconstruct ]; then
    before="$(load)"
    rm -f "$out/reconstruct.rss"
    /usr/bin/time -v "$pavemap" reconstruct "$flight" -o "$out/out" --force --threads 2 \
      >"$out/reconstruct.log" 2>"$out/reconstruct.time" &
    time_pid=$!
    sleep 1
    pid="$(pgrep -P "$time_pid" | head -1 || true)"
    while kill -0 "$time_pid" 2>/dev/null; do
      [ -n "$pid" ] && [ -r "/proc/$pid/status" ] &&
        echo "$(date -u +%T) $(awk '/VmHWM|VmRSS/ {printf "%s %s ", $1, $2}' "/proc/$pid/status")" \
          >>"$out/reconstruct.rss"
      sleep 5
    done
    wait "$time_pid" || { tail -5 "$out/reconstruct.time" >&2; exit 1; }
    stage_peaks "$out/reconstruct.rss" "$out/reconstruct.time" | while read -r stage hwm rss; do
      echo "| $label | $name | $frames | reconstruct: $stage (HWM at end; max RSS in stage $rss) | $hwm | | |"
    done
    echo "| $label | $name | $frames | reconstruct | $(peak_mib "$out/reconstruct.time") | $(wall "$out/reconstruct.time") | $before / $(load) |"
    continue
  fi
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
