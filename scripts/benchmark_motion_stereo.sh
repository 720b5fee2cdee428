#!/usr/bin/env bash
# Motion-stereo settings on benchmark flights with ground-truth poses (fusion alone): each
# variant is `pavemap fuse OUT --flight F --poses F/groundtruth/poses.tum --poses-frame enu
# --set ...`, scored by benchmarks/mapping/evaluate_map.py and tests/mapping/score_damage.py,
# CPU from /usr/bin/time. Writes results/mapping_motion_stereo.md (MOTION_RESULTS: another file).
#
# Usage: scripts/benchmark_motion_stereo.sh BUILD_DIR SECONDS FLIGHT_DIR...
#   MOTION_VARIANTS: ';'-separated variants, each a space-separated list of --set overrides
#   (default: rig only, the default, downsample 2, conflict rig/motion, ratio 0.1/0.25).
# Long CPU job: one at a time.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
build="$1"
seconds="$2"
shift 2
flights=("$@")
pavemap="$build/pipelines/pavemap"
python=/usr/bin/python3
work="${MOTION_WORK_DIR:-$(mktemp -d /tmp/pavemap_motion_bench.XXXXXX)}"
variants="${MOTION_VARIANTS:-motion_stereo.enabled=false;motion_stereo.enabled=true;motion_stereo.downsample=2;motion_stereo.conflict=rig;motion_stereo.conflict=motion;motion_stereo.target_baseline_ratio=0.1;motion_stereo.target_baseline_ratio=0.25}"
# shellcheck source=lib/flight_view.sh
. "$root/scripts/lib/flight_view.sh"
cd "$root"
start_load="$(cut -d' ' -f1-3 /proc/loadavg)"
IFS=';' read -r -a variant_list <<< "$variants"

for flight in "${flights[@]}"; do
  name="$(basename "$flight")"
  view="$work/$name/flight"
  make_flight_view "$flight" "$view" "$seconds"
  for i in "${!variant_list[@]}"; do
    out="$work/$name/v$i"
    sets=()
    for s in ${variant_list[$i]}; do sets+=(--set "$s"); done
    echo "== $name: ${variant_list[$i]}" >&2
    /usr/bin/time -v "$pavemap" fuse "$out" --flight "$view" --poses "$view/groundtruth/poses.tum" \
      --poses-frame enu "${sets[@]}" > /dev/null 2> "$out.log"
    $python benchmarks/mapping/evaluate_map.py "$out" "$view" --json "$out/eval.json" > /dev/null
    $python tests/mapping/score_damage.py "$out" "$view" --json "$out/damage_score.json" > /dev/null
  done
done

table="$($python - "$work" "$variants" "${flights[@]}" <<'EOF'
import json, os, re, sys
work, variants, flights = sys.argv[1], sys.argv[2].split(";"), sys.argv[3:]
def load(p):
    with open(p) as f:
        return json.load(f)
print("| flight | variant | keyframes | RMS cm | local RMS cm | p95 cm | completeness | potholes >3 cm detected (enclosed) | depth err cm | false | motion-stereo pixels agree / conflict / motion only / rig only | mean baseline m | CPU ms/KF |")
print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
for flight in flights:
    name = os.path.basename(flight.rstrip("/"))
    for i, variant in enumerate(variants):
        out = f"{work}/{name}/v{i}"
        e, d, r = load(f"{out}/eval.json"), load(f"{out}/damage_score.json"), load(f"{out}/fuse_report.json")
        log = open(f"{out}.log").read()
        cpu = sum(float(re.search(rf"{k} time \(seconds\): ([\d.]+)", log).group(1)) for k in ("User", "System"))
        kf = r["summary"]["num_keyframes"]
        c = e["cloud_to_surface"]
        deep = [p for p in d["potholes"] if p["in_map"] and p["true_depth_m"] > 0.03 and p["enclosed"]]
        det = [p for p in deep if p["detected"]]
        derr = ", ".join(f"{100 * p['depth_error_m']:+.2f}" for p in det) or "—"
        m = r.get("motion_stereo", {})
        total = sum(m.get(k, 0) for k in ("pixels_agree", "pixels_conflict", "pixels_motion_only", "pixels_rig_only")) or 1
        shares = " / ".join(f"{100 * m.get(k, 0) / total:.1f}" for k in ("pixels_agree", "pixels_conflict", "pixels_motion_only", "pixels_rig_only"))
        print(f"| {name} | `{variant}` | {kf} | {100 * c['rms_m']:.2f} | {100 * d['cloud_to_surface_local_5m']['rms_m']:.2f} | "
              f"{100 * c['p95_abs_m']:.2f} | {100 * e['completeness_2cm']:.1f} % | {len(det)}/{len(deep)} | {derr} | "
              f"{d['false_candidates']} | {shares if m.get('keyframes') else '—'} | {m.get('mean_baseline_m', 0):.2f} | {1000 * cpu / max(kf, 1):.0f} |")
EOF
)"
{
  echo "# mapping — motion-stereo settings (ground-truth poses)"
  echo
  echo "Produced by \`scripts/benchmark_motion_stereo.sh $build $seconds ${flights[*]}\` on $(date -u '+%Y-%m-%d %H:%M UTC'),"
  echo "binary \`$("$pavemap" --version)\` (HEAD at the end: $(git rev-parse --short=12 HEAD)), $(nproc) cores"
  echo "($(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)), load average at the start: $start_load, at the end:"
  echo "$(cut -d' ' -f1-3 /proc/loadavg) (shared machine: CPU ms/KF is process CPU time of the whole fuse run per"
  echo "keyframe, less sensitive to the load than wall time but still inflated by it)."
  echo
  echo "First $seconds s of each flight, keyframes every 0.3 m of the true trajectory. Each row is the default"
  echo "config with the given \`--set\` overrides. Pixel shares: of all keyframe pixels with a depth from either source."
  echo
  echo "$table"
} > "${MOTION_RESULTS:-results/mapping_motion_stereo.md}"
echo "wrote ${MOTION_RESULTS:-results/mapping_motion_stereo.md} (work dir $work)" >&2
