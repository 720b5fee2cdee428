#!/bin/bash
# Times `pavemap fuse` of a reconstruct output (default: the speed benchmark's 60 s flight and
# its BA output) and prints CPU, wall, load and the fuse report's per-keyframe figures.
#   benchmarks/mapping/time_fuse.sh WORK_DIR [pavemap fuse options, e.g. --set motion_stereo.enabled=false]
# Env: PAVEMAP (binary; default build-mapping's), FUSE_FLIGHT, FUSE_OUT (reconstruct output
# with ba/map_ba.bin and enu_from_world.json), REF (a map.ply to compare with byte for byte),
# FUSE_RT=1: run under real-time priority (`chrt -f 1`, root only) so that wall times on a
# loaded shared machine are those of an idle one (the kernel's RT throttling still leaves 5 %
# of the CPU to the other processes; keep such runs short).
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
work="$1"; shift
pavemap="${PAVEMAP:-$root/build-mapping/pipelines/pavemap}"
flight="${FUSE_FLIGHT:-/tmp/pavemap-speed-final/flight_60s}"
out="${FUSE_OUT:-/tmp/pavemap-speed-final/out_benchmark}"
rm -rf "$work"; mkdir -p "$work"
before="$(cut -d' ' -f1-3 /proc/loadavg)"
prefix=()
[ "${FUSE_RT:-0}" = 1 ] && prefix=(chrt -f 1)
/usr/bin/time -f "%e %U %S %R" -o "$work/time" "${prefix[@]}" "$pavemap" fuse "$work" --flight "$flight" \
  --map "$out/ba/map_ba.bin" --enu-from-world "$out/enu_from_world.json" "$@" > "$work/log" 2>&1
after="$(cut -d' ' -f1-3 /proc/loadavg)"
read -r wall user sys faults < "$work/time"
/usr/bin/python3 - "$work" "$wall" "$user" "$sys" "$faults" "$before" "$after" <<'PY'
import json, sys
work, wall, user, sys_s, faults, before, after = sys.argv[1:]
r = json.load(open(work + "/fuse_report.json"))
s, f, m = r["summary"], r["fusion"], r.get("motion_stereo", {})
n = max(1, s["num_keyframes"])
print("%s: %d keyframes, CPU %.2f s (user %s + sys %s) = %.1f ms/keyframe, wall %s s, minor faults %s, "
      "load %s / %s; stereo %.1f ms/kf (motion %.1f), integrate %.1f, finish tiles %.1f ms/kf (thread "
      "time); %d points, %d damage candidates"
      % (work, n, float(user) + float(sys_s), user, sys_s, 1e3 * (float(user) + float(sys_s)) / n, wall,
         faults, before, after, s["stereo_ms_per_keyframe"], m.get("ms_per_keyframe", 0.0),
         f["integrate_ms"] / n, f["finish_tiles_ms"] / n, s["num_points"], s["num_damage_candidates"]))
PY
if [ -n "${REF:-}" ]; then
  cmp -s "$work/map.ply" "$REF" && echo "map.ply byte-identical to $REF" || echo "map.ply differs from $REF"
fi
