#!/usr/bin/env bash
# VO accuracy on synthetic flights: for every flight directory under ROOT (each with
# groundtruth/poses.tum), runs `pavemap vo` with λ = 0 (plain stereo VO) and with the default
# λ, scores both trajectories against the ground truth with `pavemap evaluate` (SE(3)
# alignment, horizontal ATE as in the paper, vertical beside it) and writes results/vo.md.
#
#   benchmarks/vo/vo_accuracy.sh PAVEMAP_BINARY ROOT WORK_DIR [extra pavemap vo args...]
set -euo pipefail
pavemap=$1
root=$2
work=$3
shift 3
mkdir -p "$work"
# One flight at a time, its two variants side by side.
for flight in "$root"/*/; do
  flight=${flight%/}
  name=$(basename "$flight")
  [[ -f "$flight/groundtruth/poses.tum" ]] || continue
  mkdir -p "$work/$name"
  for variant in lambda0 default; do
    out="$work/$name/$variant"
    args=(--set vo.normal_weight=0)
    [[ $variant == default ]] && args=()
    if [[ ! -f "$out/vo_report.json" ]]; then
      "$pavemap" vo "$flight" -o "$out" "${args[@]}" "$@" > "$out.log" 2>&1 &
    fi
  done
  wait
  for variant in lambda0 default; do
    out="$work/$name/$variant"
    "$pavemap" evaluate --estimate "vo=$out/trajectory.tum" \
      --reference "$flight/groundtruth/poses.tum" -o "$out/eval" --no-plots > "$out/eval.log" 2>&1
  done
done
python3 "$(dirname "$0")/vo_accuracy_table.py" "$root" "$work" "$@"
