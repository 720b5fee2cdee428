#!/usr/bin/env bash
# Why the ground-normal factor does (not) pay off: per flight, from ground truth, the model
# error of one world normal (true local road normal vs the best single n_w, vs the n_w the VO
# holds after its first Δ keyframes ≈ 3 s, vs a ±5 s sliding mean), the measurement error of
# the VO's n_k (bias, robust σ) and the λ = 0 VO's own tilt drift. Writes results/NAME.md.
#
#   scripts/benchmark_normals.sh --output NAME FLIGHT[:VO_DIR[:TRAJECTORY]] ...
# VO_DIR holds a map.bin (n_k of its frames, e.g. a `pavemap vo --set vo.normal_weight=0` run);
# TRAJECTORY a trajectory.tum whose roll/pitch drift is measured.
set -euo pipefail
cd "$(dirname "$0")/.."
output=accuracy_normals
if [[ "${1:-}" == "--output" ]]; then output="$2"; shift 2; fi
work="$(mktemp -d)"
specs=()
for spec in "$@"; do
  IFS=: read -r flight vo trajectory <<< "$spec"
  args=("$flight")
  [[ -n "${vo:-}" ]] && args+=("$vo")
  [[ -n "${trajectory:-}" ]] && args+=(--trajectory "$trajectory")
  name="$(basename "$flight")"
  echo "scripts/ground_normal_analysis.py ${args[*]} --every 10" >> "$work/commands.txt"
  /usr/bin/python3 scripts/ground_normal_analysis.py "${args[@]}" --every 10 --json "$work/$name.json" > /dev/null
  specs+=("$work/$name.json")
done
/usr/bin/python3 - "$output" "$work/commands.txt" "${specs[@]}" <<'PY'
import datetime, json, subprocess, sys
output, commands, files = sys.argv[1], sys.argv[2], sys.argv[3:]
rows = [json.load(open(f)) for f in files]
commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True).stdout.strip()
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
out = ["# Ground-normal factor: model error, measurement error, VO tilt drift", "",
       "Produced by `scripts/benchmark_normals.sh` (commands below); do not edit by hand.", "",
       f"- date (UTC) {datetime.datetime.utcnow():%Y-%m-%d %H:%M}, commit {commit}; {nproc} cores, {cpu}; "
       f"load {' '.join(open('/proc/loadavg').read().split()[:3])} (no timings here)",
       "- true local road normal of a frame: least-squares plane (trimmed) through the ground-truth "
       "surface points (groundtruth/surface.ply, 5 cm grid) that the left camera sees; every 10th frame",
       "- n_w models: *best single* = the mean of all true normals; *init* = the mean over the first 3 s "
       "(what the VO holds after Δ = 10 keyframes); *sliding* = the mean over ±5 s",
       "- n_k: the VO's per-frame normal (stereo fast path of `reconstruct`, map.bin) against the true one "
       "in the camera frame; b0 ≈ camera x (roll for a nadir camera), b1 = n × b0",
       "- VO tilt: the angle between the true and the estimated 'up' in each camera frame, estimate rotated "
       "onto ENU by its first frame (drift since the start)", "",
       "| flight | model: best single n_w RMS / max (°) | init n_w RMS / max (°) | sliding ±5 s RMS (°) | true normal change over 1 s RMS (°) | n_k bias b0, b1 (°) | n_k robust σ b0, b1 (°) | n_k error median / p95 (°) | λ=0 VO tilt drift RMS / max (°) |",
       "|---|---|---|---|---|---|---|---|---|"]
for r in rows:
    m = r["model"]
    cells = [r["flight"], f"{m['best_single_nw_deg']['rms']:.2f} / {m['best_single_nw_deg']['max']:.2f}",
             f"{m['init_nw_deg']['rms']:.2f} / {m['init_nw_deg']['max']:.2f}",
             f"{m['sliding_pm5s_deg']['rms']:.2f}", f"{m['change_over_1s_deg']['rms']:.2f}"]
    meas = r.get("measurement")
    if meas:
        cells += [" , ".join(f"{v:+.3f}" for v in meas["bias_deg_b0_b1"]),
                  " , ".join(f"{v:.3f}" for v in meas["robust_sigma_deg_b0_b1"]),
                  f"{meas['angle_deg']['median']:.3f} / {meas['angle_deg']['p95']:.3f} (n={meas['samples']})"]
    else:
        cells += ["–", "–", "–"]
    tilt = r.get("vo_tilt")
    cells.append(f"{tilt['from_first_frame']['rms_deg']:.3f} / {tilt['from_first_frame']['max_deg']:.3f}" if tilt else "–")
    out.append("| " + " | ".join(cells) + " |")
out += ["", "## Commands", "", "```"] + [l.rstrip() for l in open(commands)] + ["```", ""]
open(f"results/{output}.md", "w").write("\n".join(out))
print("\n".join(out))
PY
