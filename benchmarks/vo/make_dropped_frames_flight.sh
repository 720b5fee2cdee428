#!/usr/bin/env bash
# Makes a copy of a flight directory (images linked, not copied) whose frame list drops
# frames: every 29th frame, and a run of 6 consecutive frames from the middle, so the VO sees
# timestamp jumps of 2 and 7 frame periods. Ground truth is linked unchanged.
#
#   benchmarks/vo/make_dropped_frames_flight.sh SOURCE_FLIGHT OUTPUT_FLIGHT
set -euo pipefail
src=$(cd "$1" && pwd)
dst=$2
mkdir -p "$dst"
for item in calibration.json gps.csv left right groundtruth; do
  [[ -e "$src/$item" ]] && ln -sfn "$src/$item" "$dst/$item"
done
total=$(($(wc -l < "$src/frames.csv") - 1))
middle=$((total / 2))
awk -F, -v middle="$middle" 'NR == 1 { print; next }
  { i = NR - 2; if (i > 0 && i % 29 == 0) next; if (i >= middle && i < middle + 6) next; print }' \
  "$src/frames.csv" > "$dst/frames.csv"
echo "$dst: $(($(wc -l < "$dst/frames.csv") - 1)) of $total frames kept"
