#!/usr/bin/env bash
# Measures the dense map and its damage candidates (issue 7) on benchmark flights and writes
# results/mapping.md. For each flight (its first SECONDS seconds) and each motion-stereo
# setting of $MAPPING_MOTION ("on off" by default: `--set motion_stereo.enabled=true|false`):
#  1. fusion alone: `pavemap fuse` with the ground-truth poses (keyframes every 0.3 m);
#  2. what users get: `pavemap vo` + `pavemap ba`, then `pavemap fuse` on the BA keyframes;
#     the map is put in the truth's ENU frame by an SE(3) fit of the BA keyframes to the true
#     poses (tests/mapping/align_to_truth.py) instead of the GPS fit `reconstruct` uses, whose
#     ~1 m GPS error would hide the map's own shape errors (the map differs from the
#     GPS-aligned one of `reconstruct` by that rigid motion only);
#  3. scores: benchmarks/mapping/evaluate_map.py (cloud-to-surface, completeness, density)
#     and tests/mapping/score_damage.py (potholes, false candidates with their causes).
# Then the real-pavement single-pair test.
#
# Usage: scripts/benchmark_mapping.sh [BUILD_DIR] [SECONDS] [FLIGHT_DIR...]
#   default flights: the h2.5, h3, h4, h5.5 and h7 flights of $MAPPING_BENCH_DIR
#   (/work/flights/bench). MAPPING_GT_ONLY=1: ground-truth poses only (no VO + BA).
# Long CPU job: run it under nice; one at a time. MAPPING_RESCORE=1 with MAPPING_WORK_DIR of an
# earlier run only re-scores its maps and rewrites results/mapping.md (2: only rewrites the tables);
# MAPPING_NOTE: a paragraph printed under the header. MAPPING_SETS: extra `--set K=V` words
# for every `pavemap fuse` (space-separated, e.g. "mapping.surface.smoothing_radius_m=0.04").
# MAPPING_RESULTS: another
# output file (e.g. results/mapping_high.md for a second set of flights). MAPPING_START_S: the
# segment starts there instead of at 0 s (frames with START <= t < START + SECONDS), to check a
# setting on stretches of road it was not chosen on. MAPPING_VO_FROM: the work dir of an earlier
# run of the same binary and segment; its VO + BA outputs are reused (only fuse options differ).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="${1:-$root/build-mapping}"
seconds="${2:-30}"
start_s="${MAPPING_START_S:-0}"
shift $(( $# > 2 ? 2 : $# ))
bench="${MAPPING_BENCH_DIR:-/work/flights/bench}"
motion_settings=(${MAPPING_MOTION:-on off})
gt_only="${MAPPING_GT_ONLY:-0}"
extra_sets=()
for kv in ${MAPPING_SETS:-}; do extra_sets+=(--set "$kv"); done
if [ $# -gt 0 ]; then
  flights=("$@")
else
  flights=("$bench/bench_h2.5_v1.5_s11" "$bench/bench_h3_v2_s12" "$bench/bench_h4_v3_outliers_s13"
           "$bench/bench_h5.5_v3.5_s14" "$bench/bench_h7_v2.5_s15")
fi
work="${MAPPING_WORK_DIR:-$(mktemp -d /tmp/pavemap_mapping_bench.XXXXXX)}"
mkdir -p "$work"
pavemap="$build/pipelines/pavemap"
python=/usr/bin/python3
cd "$root"
start_load="$(cut -d' ' -f1-3 /proc/loadavg)"

# shellcheck source=lib/flight_view.sh
. "$root/scripts/lib/flight_view.sh"
make_view() { make_flight_view "$1" "$2" "$seconds" "$start_s"; }

score() {
  local out="$1" view="$2"
  $python benchmarks/mapping/evaluate_map.py "$out" "$view" --json "$out/eval.json" > /dev/null
  $python tests/mapping/score_damage.py "$out" "$view" --table --json "$out/damage_score.json" \
    > "$out/damage_table.txt"
}

for flight in "${flights[@]}"; do
  name="$(basename "$flight")"
  echo "== $name" >&2
  view="$work/$name/flight"
  # MAPPING_RESCORE=2: only rebuild the tables from the existing scores.
  [ "${MAPPING_RESCORE:-0}" = 2 ] && continue
  if [ "${MAPPING_RESCORE:-0}" = 1 ]; then
    for m in "${motion_settings[@]}"; do
      score "$work/$name/gt_$m" "$view"
      [ "$gt_only" = 1 ] || score "$work/$name/vo_ba_$m" "$view"
    done
    continue
  fi
  make_view "$flight" "$view"
  # 1. ground-truth poses
  for m in "${motion_settings[@]}"; do
    enabled=$([ "$m" = on ] && echo true || echo false)
    gt="$work/$name/gt_$m"
    /usr/bin/time -v "$pavemap" fuse "$gt" --flight "$view" --poses "$view/groundtruth/poses.tum" \
      --poses-frame enu --set "motion_stereo.enabled=$enabled" "${extra_sets[@]}" \
      > "$work/$name/gt_${m}_fuse.json" 2> "$work/$name/gt_${m}_fuse.log"
    score "$gt" "$view"
  done
  [ "$gt_only" = 1 ] && continue
  # 2. VO + full BA poses
  rec="$work/$name/rec"
  if [ -n "${MAPPING_VO_FROM:-}" ]; then
    # The VO + BA of an earlier run (same binary and segment): only the fuse options differ.
    rm -rf "$rec" && cp -r "$MAPPING_VO_FROM/$name/rec" "$rec"
  else
    "$pavemap" vo "$view" -o "$rec" > /dev/null 2> "$work/$name/vo.log"
    "$pavemap" ba "$rec" > /dev/null 2> "$work/$name/ba.log"
  fi
  $python tests/mapping/align_to_truth.py "$rec/keyframes.tum" "$view/groundtruth/poses.tum" \
    "$view/groundtruth/origin.json" "$rec/truth_from_world.json" > "$work/$name/align.json"
  for m in "${motion_settings[@]}"; do
    enabled=$([ "$m" = on ] && echo true || echo false)
    vb="$work/$name/vo_ba_$m"
    /usr/bin/time -v "$pavemap" fuse "$vb" --flight "$view" --map "$rec/map_ba.bin" \
      --enu-from-world "$rec/truth_from_world.json" --set "motion_stereo.enabled=$enabled" "${extra_sets[@]}" \
      > "$work/$name/vo_ba_${m}_fuse.json" 2> "$work/$name/vo_ba_${m}_fuse.log"
    score "$vb" "$view"
  done
done
if [ "${MAPPING_RESCORE:-0}" = 0 ] || [ ! -f "$work/real.txt" ]; then
  if [ -f "$build/CTestTestfile.cmake" ]; then
    ctest --test-dir "$build" -R '^mapping/real_pavement_map_test$' > "$work/real.txt" 2>&1 || true
  else
    # A directory holding only pipelines/pavemap (a frozen binary) has no tests to run.
    echo "Test #: not run, $build is not a build directory with tests" > "$work/real.txt"
  fi
fi

MAPPING_MOTION="${motion_settings[*]}" MAPPING_GT_ONLY="$gt_only" \
$python - "$work" "$seconds" "${flights[@]}" > "$work/tables.md" <<'EOF'
import json, os, re, sys
work, seconds, flights = sys.argv[1], sys.argv[2], sys.argv[3:]
motion_settings = os.environ["MAPPING_MOTION"].split()
gt_only = os.environ["MAPPING_GT_ONLY"] == "1"
def load(p):
    with open(p) as f:
        return json.load(f)
def rss(log):
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", open(log).read())
    return int(m.group(1)) / 1024.0 if m else float("nan")
print("| flight | poses | motion stereo | keyframes | path m | KF ATE cm | RMS cm | mean abs cm | p95 cm | bias cm | local RMS cm | completeness | points/m² | potholes >3 cm detected (enclosed / in map) | depth err cm (max abs) | area err | candidates | false | false /100 m² | stereo ms/KF (motion) | fusion ms/KF | peak MiB |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
details = []
totals = {}
for flight in flights:
    name = os.path.basename(flight.rstrip("/"))
    align = None if gt_only else load(f"{work}/{name}/align.json")
    runs = [("ground truth", "gt")] + ([] if gt_only else [("VO + BA", "vo_ba")])
    for (label, base), m in [(r, m) for r in runs for m in motion_settings]:
        sub, log = f"{base}_{m}", f"{base}_{m}_fuse.log"
        out = f"{work}/{name}/{sub}"
        e, d, f = load(f"{out}/eval.json"), load(f"{out}/damage_score.json"), load(f"{work}/{name}/{sub}_fuse.json")
        report = load(f"{out}/fuse_report.json")
        motion_ms = report.get("motion_stereo", {}).get("ms_per_keyframe", 0.0)
        label = f"{label}, motion stereo {m}"
        c = e["cloud_to_surface"]
        deep = [p for p in d["potholes"] if p["in_map"] and p["true_depth_m"] > 0.03]
        enclosed = [p for p in deep if p["enclosed"]]
        det = [p for p in deep if p["detected"]]
        det_enclosed = [p for p in enclosed if p["detected"]]
        totals.setdefault(label, [0, 0, 0, 0, 0, 0.0])
        t = totals[label]
        t[0] += len(det_enclosed); t[1] += len(enclosed); t[2] += len(det); t[3] += len(deep)
        t[4] += d["false_candidates"]; t[5] += d["mapped_road_area_m2"]
        derr = max((abs(p["depth_error_m"]) for p in det), default=None)
        aerr = ", ".join(f"{100 * p['area_error_rel']:+.0f} %" for p in det) or "—"
        ate = f"{100 * align['ate_rms_m']:.1f}" if base != "gt" else "0"
        path = f"{align['path_length_m']:.0f}" if align else "—"
        print(f"| {name} | {label.split(',')[0]} | {m} | {f['num_keyframes']} | {path} | {ate} | "
              f"{100 * c['rms_m']:.2f} | {100 * c['mean_abs_m']:.2f} | {100 * c['p95_abs_m']:.2f} | "
              f"{100 * c['bias_m']:+.2f} | {100 * d['cloud_to_surface_local_5m']['rms_m']:.2f} | {100 * e['completeness_2cm']:.1f} % | {e['density_points_per_m2']:.0f} | "
              f"{len(det_enclosed)}/{len(enclosed)} / {len(det)}/{len(deep)} | {'—' if derr is None else f'{100 * derr:.2f}'} | {aerr} | "
              f"{d['num_candidates']} | {d['false_candidates']} | {d['false_per_100m2']:.2f} | "
              f"{f['stereo_ms_per_keyframe']:.0f} ({motion_ms:.0f}) | "
              f"{f['fusion_ms_per_keyframe']:.0f} | {rss(f'{work}/{name}/{log}'):.0f} |")
        rows = [f"{name}, {label}: mapped road {d['mapped_road_area_m2']:.1f} m², false by cause {d['false_by_cause']}"]
        for p in d["potholes"]:
            if not p["in_map"]:
                continue
            s = (f"  pothole {p['id']}: true depth {100 * p['true_depth_m']:.1f} cm, area {p['true_area_m2']:.3f} m²"
                 f"{'' if p['enclosed'] else ' (cut by the map edge)'}")
            if p["detected"]:
                s += (f" -> detected, depth {100 * p['depth_m']:.1f} cm ({100 * p['depth_error_m']:+.1f}), "
                      f"area {p['area_m2']:.3f} m² ({100 * p['area_error_rel']:+.0f} %)")
            else:
                s += " -> not detected"
            rows.append(s)
        details.append("\n".join(rows))
print()
for label, t in totals.items():
    print(f"- **{label}, all flights**: potholes > 3 cm detected {t[0]}/{t[1]} enclosed in the map "
          f"({t[2]}/{t[3]} with the centre in the map); {t[4]} false candidates on {t[5]:.0f} m² = "
          f"{100 * t[4] / t[5] if t[5] else 0:.2f} per 100 m².")
print()
print("Per flight and pose source (potholes inside the map):")
print()
print("```")
print("\n".join(details))
print("```")
EOF

{
  echo "# mapping — measured"
  echo
  prefix=""
  [ "$start_s" = 0 ] || prefix="MAPPING_START_S=$start_s "
  echo "Produced by \`${prefix}scripts/benchmark_mapping.sh $build $seconds\` on $(date -u '+%Y-%m-%d %H:%M UTC'),"
  echo "binary \`$("$pavemap" --version)\` (built $(date -u -r "$pavemap" '+%H:%M UTC'); HEAD at the end: $(git rev-parse --short=12 HEAD)),"
  echo "$(nproc) cores ($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)),"
  echo "load average at the start: $start_load, at the end: $(cut -d' ' -f1-3 /proc/loadavg)"
  echo "(the machine is shared: timings are only indicative above 2)."
  echo
  [ -n "${MAPPING_NOTE:-}" ] && { echo "$MAPPING_NOTE"; echo; }
  if [ "$start_s" = 0 ]; then
    echo "Flights: the first $seconds s of each (frames with t < $seconds s), run under nice:"
  else
    echo "Flights: $seconds s of each from $start_s s (frames with $start_s s <= t < $start_s + $seconds s), run under nice:"
  fi
  for flight in "${flights[@]}"; do
    echo "- \`$flight\` ($(($(wc -l < "$work/$(basename "$flight")/flight/frames.csv") - 1)) frames)"
  done
  echo
  echo "Poses: *ground truth* = \`pavemap fuse OUT --flight F --poses F/groundtruth/poses.tum --poses-frame enu\`"
  echo "(keyframes every 0.3 m: fusion alone); *VO + BA* = \`pavemap vo F -o R\`, \`pavemap ba R\`,"
  echo "\`pavemap fuse OUT --flight F --map R/map_ba.bin --enu-from-world R/truth_from_world.json\` (the BA"
  echo "keyframes, SE(3)-aligned to the truth by tests/mapping/align_to_truth.py; KF ATE = their residual)."
  echo "Default options throughout except \`--set motion_stereo.enabled=true|false\` (the *motion stereo* column;"
  [ ${#extra_sets[@]} -gt 0 ] && echo "and, for every fuse, \`${extra_sets[*]}\`;"
  echo "stereo ms/KF includes the motion stereo's own ms in brackets). Scores: \`benchmarks/mapping/evaluate_map.py OUT F\` (cloud-to-surface"
  echo "vertical distance, completeness within 2 cm, points per m² of mapped road) and"
  echo "\`tests/mapping/score_damage.py OUT F\` (a candidate is on a pothole when its centre is in the"
  echo "ellipse grown by 10 cm or its polygon overlaps it; on a crack when a crack passes within 2 cm of"
  echo "its polygon; false otherwise; potholes counted when deeper than 3 cm and inside the map)."
  echo "Local RMS: cloud-to-surface after removing each 5 m x 5 m block's median error (the VO/BA"
  echo "trajectory's slow vertical drift moves whole stretches of the map, not heights above the road)."
  echo
  cat "$work/tables.md"
  echo
  echo "## Real pavement pair (model1/L1): mapping/real_pavement_map_test"
  echo
  echo '```'
  grep -E "Test #|tests passed" "$work/real.txt" || true
  echo '```'
} > "${MAPPING_RESULTS:-results/mapping.md}"
echo "wrote ${MAPPING_RESULTS:-results/mapping.md} (work dir $work)" >&2
