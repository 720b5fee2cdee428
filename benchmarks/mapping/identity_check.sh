#!/bin/bash
# Byte identity of the map stage's outputs between two binaries, for 1 and 2 OpenCV threads.
#   benchmarks/mapping/identity_check.sh BIN_A BIN_B WORK_DIR NAME=FLIGHT:FUSE_ARGS [NAME=...]
# For each case and each thread count in $THREADS (default "1 2"; OPENCV_FOR_THREADS_NUM, so 1
# also means no stereo workers) runs `BIN fuse WORK/NAME/{a,b}_tT --flight FLIGHT FUSE_ARGS`
# with both binaries and compares map.ply, damage.csv and damage.geojson (when written) with
# cmp. FUSE_ARGS are the fuse options, with ',' for spaces, e.g.
#   s15=/tmp/map_final_s14/bench_h7_v2.5_s15/flight:--map,R/map_ba.bin,--enu-from-world,R/truth_from_world.json
# Prints one line per case and thread count; exits non-zero when anything differs.
set -euo pipefail
bin_a="$1"
bin_b="$2"
work="$3"
shift 3
threads="${THREADS:-1 2}"
status=0
for spec in "$@"; do
  name="${spec%%=*}"
  rest="${spec#*=}"
  flight="${rest%%:*}"
  IFS=',' read -r -a args <<< "${rest#*:}"
  for t in $threads; do
    for side in a b; do
      bin="$bin_a"
      [ "$side" = b ] && bin="$bin_b"
      out="$work/$name/${side}_t$t"
      rm -rf "$out"; mkdir -p "$work/$name"
      OPENCV_FOR_THREADS_NUM="$t" "$bin" fuse "$out" --flight "$flight" "${args[@]}" \
        > "$out.json" 2> "$out.log" || { tail -3 "$out.log" >&2; exit 1; }
    done
    result="identical"
    for file in map.ply damage.csv damage.geojson; do
      a="$work/$name/a_t$t/$file" b="$work/$name/b_t$t/$file"
      [ -e "$a" ] || [ -e "$b" ] || continue
      if ! cmp -s "$a" "$b"; then
        result="DIFFERENT ($file)"
        status=1
      fi
    done
    candidates=$(($(wc -l < "$work/$name/a_t$t/damage.csv") - 1))
    echo "$name threads $t: map.ply $(stat -c %s "$work/$name/a_t$t/map.ply") bytes, $candidates candidates: $result"
  done
done
exit $status
