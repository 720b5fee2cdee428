#!/bin/bash
# Peak memory of the map stage alone (issue 9: memory must not grow with flight length).
#   benchmarks/mapping/fuse_memory.sh LABEL WORK_DIR NAME=FLIGHT:SPARSE_MAP [NAME=FLIGHT:SPARSE_MAP ...]
# For each flight: `pavemap fuse WORK_DIR/NAME --flight FLIGHT --map SPARSE_MAP $FUSE_ARGS` (SPARSE_MAP
# "gt": `--poses FLIGHT/groundtruth/poses.tum --poses-frame enu` instead, keyframes every 0.3 m) under
# /usr/bin/time -v, its VmRSS/VmHWM sampled every second (WORK_DIR/NAME.rss: time, seconds
# since start, HWM kB, RSS kB), and one markdown row: label, flight, keyframes, peak RSS (MiB),
# the largest RSS in each quarter of the run (MiB: growth over the run shows as a rising
# sequence), wall, CPU, load before / after. Env: PAVEMAP_BIN (default build-mapping's binary),
# FUSE_ARGS (extra fuse options, e.g. "--set motion_stereo.enabled=false"), OPENCV_FOR_THREADS_NUM
# (OpenCV's thread count, as for any OpenCV program; 1 = no stereo workers).
# Peak RSS does not depend on the machine's load; wall times do (the load is printed).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
label="$1"
work="$2"
shift 2
pavemap="${PAVEMAP_BIN:-$root/build-mapping/pipelines/pavemap}"
read -r -a extra <<< "${FUSE_ARGS:-}"
mkdir -p "$work"
load() { cut -d' ' -f1-3 /proc/loadavg; }
for spec in "$@"; do
  name="${spec%%=*}"
  rest="${spec#*=}"
  flight="${rest%%:*}"
  map="${rest#*:}"
  out="$work/$name"
  rm -rf "$out" "$out.rss"
  before="$(load)"
  start=$(date +%s)
  poses=(--map "$map")
  [ "$map" = gt ] && poses=(--poses "$flight/groundtruth/poses.tum" --poses-frame enu)
  /usr/bin/time -v "$pavemap" fuse "$out" --flight "$flight" "${poses[@]}" "${extra[@]}" \
    > "$out.json" 2> "$out.log" &
  time_pid=$!
  pid=""
  while kill -0 "$time_pid" 2>/dev/null; do
    [ -z "$pid" ] && pid="$(pgrep -P "$time_pid" | head -1 || true)"
    if [ -n "$pid" ] && [ -r "/proc/$pid/status" ]; then
      echo "$(date -u +%T) $(( $(date +%s) - start )) $(awk '/VmHWM|VmRSS/ {printf "%s ", $2}' "/proc/$pid/status" 2>/dev/null)" \
        >> "$out.rss" || true
    fi
    sleep 1
  done
  wait "$time_pid" || { tail -5 "$out.log" >&2; exit 1; }
  /usr/bin/python3 - "$label" "$name" "$out" "$before" "$(load)" <<'PY'
import json, re, sys
label, name, out, before, after = sys.argv[1:]
text = open(out + ".log").read()
peak = int(re.search(r"Maximum resident set size \(kbytes\): (\d+)", text).group(1)) / 1024
wall = re.search(r"Elapsed \(wall clock\) time \(h:mm:ss or m:ss\): (\S+)", text).group(1)
cpu = float(re.search(r"User time \(seconds\): (\S+)", text).group(1)) + \
      float(re.search(r"System time \(seconds\): (\S+)", text).group(1))
rss = []
for line in open(out + ".rss"):
    f = line.split()
    if len(f) >= 4:
        rss.append(int(f[3]) / 1024)
quarters = []
for q in range(4):
    part = rss[len(rss) * q // 4: max(len(rss) * (q + 1) // 4, len(rss) * q // 4 + 1)]
    quarters.append("%.0f" % max(part) if part else "-")
report = json.load(open(out + "/fuse_report.json"))
print("| %s | %s | %d | %.0f | %s | %s | %.1f | %s / %s |"
      % (label, name, report["summary"]["num_keyframes"], peak, " / ".join(quarters), wall, cpu,
         before, after))
PY
done
