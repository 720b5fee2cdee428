#!/bin/bash
# A map-stage setting against the defaults, on the maps of an earlier
# scripts/benchmark_mapping.sh run: re-runs only `pavemap fuse` (ground-truth poses and the
# same VO + BA keyframes, no new VO or BA) with `--set` words, scores it with the same scorers
# and prints one row per flight and pose source beside the earlier run's (motion stereo on).
#   benchmarks/mapping/compare_setting.sh BASE_WORK_DIR NEW_WORK_DIR K=V [K=V ...]
# Env: PAVEMAP (binary; default build-mapping's), COMPARE_FLIGHTS (names under BASE_WORK_DIR;
# default all), COMPARE_GT_ONLY=1 (ground-truth poses only). Long CPU job: run it under nice.
set -euo pipefail
root="$(cd "$(dirname "$0")/../.." && pwd)"
base="$1"; new="$2"; shift 2
pavemap="${PAVEMAP:-$root/build-mapping/pipelines/pavemap}"
python=/usr/bin/python3
sets=()
for kv in "$@"; do sets+=(--set "$kv"); done
flights=(${COMPARE_FLIGHTS:-$(cd "$base" && ls -d bench_* 2>/dev/null)})
runs=(gt)
[ "${COMPARE_GT_ONLY:-0}" = 1 ] || runs+=(vo_ba)
mkdir -p "$new"
cd "$root"
echo "base $base, new $new, binary $("$pavemap" --version), sets: $*, load at start $(cut -d' ' -f1-3 /proc/loadavg)" \
  > "$new/setting.txt"
for name in "${flights[@]}"; do
  view="$base/$name/flight"
  for run in "${runs[@]}"; do
    out="$new/$name/${run}_on"
    rm -rf "$out"; mkdir -p "$out"
    if [ "$run" = gt ]; then
      poses=(--poses "$view/groundtruth/poses.tum" --poses-frame enu)
    else
      poses=(--map "$base/$name/rec/map_ba.bin" --enu-from-world "$base/$name/rec/truth_from_world.json")
    fi
    /usr/bin/time -f "%e %U %S" -o "$out.time" "$pavemap" fuse "$out" --flight "$view" "${poses[@]}" \
      --set motion_stereo.enabled=true "${sets[@]}" > "$out.json" 2> "$out.log"
    $python benchmarks/mapping/evaluate_map.py "$out" "$view" --json "$out/eval.json" > /dev/null
    $python tests/mapping/score_damage.py "$out" "$view" --table --json "$out/damage_score.json" \
      > "$out/damage_table.txt"
    echo "$name $run done ($(cut -d' ' -f1-3 /proc/loadavg))" >&2
  done
done
echo "load at end $(cut -d' ' -f1-3 /proc/loadavg)" >> "$new/setting.txt"

$python - "$base" "$new" "${runs[*]}" "${flights[@]}" <<'EOF'
import json, os, sys
base, new, runs, flights = sys.argv[1], sys.argv[2], sys.argv[3].split(), sys.argv[4:]
def load(p):
    with open(p) as f:
        return json.load(f)
def row(out):
    e, d = load(f"{out}/eval.json"), load(f"{out}/damage_score.json")
    r = load(f"{out}/fuse_report.json")
    deep = [p for p in d["potholes"] if p["in_map"] and p["true_depth_m"] > 0.03]
    det = [p for p in deep if p["detected"]]
    derr = max((abs(p["depth_error_m"]) for p in det), default=None)
    s = r["summary"]
    return (f"{100 * e['cloud_to_surface']['rms_m']:.2f} | {100 * d['cloud_to_surface_local_5m']['rms_m']:.2f} | "
            f"{100 * e['completeness_2cm']:.1f} % | {len(det)}/{len(deep)} | "
            f"{'—' if derr is None else f'{100 * derr:.2f}'} | {d['false_candidates']} ({d['false_per_100m2']:.2f}) | "
            f"{s['stereo_ms_per_keyframe']:.0f} ({r['motion_stereo']['ms_per_keyframe']:.0f})"), (len(det), len(deep), d["false_candidates"], d["mapped_road_area_m2"])
print("| flight | poses | run | RMS cm | local RMS cm | completeness 2 cm | potholes > 3 cm detected | largest depth error cm | false (/100 m²) | stereo ms/KF (motion) |")
print("|---|---|---|---|---|---|---|---|---|---|")
totals = {}
for name in flights:
    for run in runs:
        label = "ground truth" if run == "gt" else "VO + BA"
        for which, root in (("before", base), ("setting", new)):
            text, t = row(f"{root}/{name}/{run}_on")
            print(f"| {name} | {label} | {which} | {text} |")
            a = totals.setdefault((label, which), [0, 0, 0, 0.0])
            for i in range(4):
                a[i] += t[i]
print()
for (label, which), (det, deep, false, area) in totals.items():
    print(f"- {label}, {which}: potholes > 3 cm detected {det}/{deep}, {false} false on {area:.0f} m² "
          f"= {100 * false / area if area else 0:.2f} per 100 m²")
EOF
