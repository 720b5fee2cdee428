#!/usr/bin/env bash
# How the feature budget (pyramid levels, features per frame) moves the VO + BA keyframes'
# error (results/vo_features.md). For every benchmark flight under ROOT, two 30 s stretches
# (0-30 s and 30-60 s, as the mapping benchmark), and every setting: `pavemap vo` + `pavemap
# ba`, the keyframes aligned to the truth by tests/mapping/align_to_truth.py, their 3-D,
# vertical and horizontal RMS and Sim(3) scale error (benchmarks/vo/keyframe_errors.py) and
# the vo stage's own wall time (its report's `summary.seconds`). A setting's `--set`s go to
# both stages (vo.* keys change the VO, ba.* keys the BA). One line of JSON per run in
# WORK_DIR/runs.jsonl.
#
#   benchmarks/vo/feature_budget.sh PAVEMAP ROOT WORK_DIR NAME="--set k=v ..." [NAME=...]
# e.g. benchmarks/vo/feature_budget.sh build-lead/pipelines/pavemap /work/flights/bench60 \
#        /tmp/fb "L4x1200=--set vo.features.num_levels=4" "L2x1200=--set vo.features.num_levels=2"
# Long CPU job (about 1 min per stretch and setting on 2 cores): run it under nice.
set -euo pipefail
pavemap="$1"
root="$2"
work="$3"
shift 3
here="$(cd "$(dirname "$0")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
python=/usr/bin/python3
# shellcheck source=../../scripts/lib/flight_view.sh
. "$repo/scripts/lib/flight_view.sh"
mkdir -p "$work"
echo '{"latitude_deg": 0, "longitude_deg": 0, "altitude_m": 0}' > "$work/origin.json"
for flight in "$root"/*/; do
  flight="${flight%/}"
  [ -f "$flight/groundtruth/poses.tum" ] || continue
  for start in 0 30; do
    stretch="$(basename "$flight")_${start}s"
    view="$work/views/$stretch"
    [ -f "$view/frames.csv" ] || make_flight_view "$flight" "$view" 30 "$start"
    for setting in "$@"; do
      name="${setting%%=*}"
      read -r -a sets <<< "${setting#*=}"
      out="$work/runs/$stretch/$name"
      mkdir -p "$out"
      echo "== $stretch $name" >&2
      "$pavemap" vo "$view" -o "$out" "${sets[@]}" > /dev/null 2> "$out/vo.log"
      vo_s=$($python -c 'import json, sys; print(json.load(open(sys.argv[1]))["summary"]["seconds"])' \
        "$out/vo_report.json")
      "$pavemap" ba "$out" "${sets[@]}" > /dev/null 2> "$out/ba.log"
      $python "$repo/tests/mapping/align_to_truth.py" "$out/keyframes.tum" \
        "$view/groundtruth/poses.tum" "$work/origin.json" "$out/alignment.json" > /dev/null
      errors=$($python "$here/keyframe_errors.py" "$out/keyframes.tum" \
        "$view/groundtruth/poses.tum" "$out/alignment.json")
      echo "{\"stretch\": \"$stretch\", \"setting\": \"$name\", \"vo_wall_s\": $vo_s, \"errors\": $errors}" \
        >> "$work/runs.jsonl"
    done
  done
done
echo "wrote $work/runs.jsonl" >&2
