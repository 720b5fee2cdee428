#!/usr/bin/env bash
# The accuracy benchmark in the paper's format (Tables I and II, on our synthetic flights):
# plain stereo VO + full BA with λ = 0 (the ORB-SLAM2-like baseline, "lambda0") against the
# defaults ("ours": the plain VO, then the full BA with the normal factor where its
# consistency test accepts it) and against the paper's method as published ("paper": the
# factor in the VO and in the full BA, no test), ATE and RDE against the ground-truth poses
# and against the noisy GPS. Writes results/accuracy.md and results/accuracy.json.
#
#   scripts/benchmark_accuracy.sh [options]
#     --build DIR        build directory holding pipelines/pavemap (default: build)
#     --work DIR         scratch directory for flights and runs (default: /tmp/pavemap_accuracy)
#     --flights DIR      use already rendered flights (one directory per flight) instead of
#                        rendering `pavemap synth --preset benchmark`
#     --duration-s S     render shorter flights (default: the preset's 60–180 s)
#     --max-frames N     render only the first N frames of each flight
#     --stages           run `pavemap vo` + `pavemap ba` instead of `pavemap reconstruct`
#                        (same VO and BA; skips the dense map, which does not change poses)
#     --vo-max-frames N  with --stages: track only the first N frames of each flight (the
#                        distance flown is then measured over the tracked span)
#     --only A,B         only the flights with these directory names
#     --threads N        threads per run (default 0 = all cores; results do not depend on it)
#     --output NAME      results/NAME.md and results/NAME.json (default: accuracy)
#     --pavemap PATH     use this pavemap binary (e.g. a frozen copy) instead of BUILD's
#     --methods A,B      run only these methods (default lambda0,paper,ours); without both
#                        lambda0 and ours the runs are made but nothing is evaluated (fill
#                        WORK/runs first); paper may be left out of the tables
#     --ours-set K=V     extra override for "ours" (repeatable), e.g. vo.normal_weight=1000
# The textures come from ../shared/data/textures when it exists (procedural otherwise).
set -euo pipefail
cd "$(dirname "$0")/.."
root="$(pwd)"

build=build
work=/tmp/pavemap_accuracy
flights=""
duration=""
max_frames=""
stages=0
vo_max_frames=""
only=""
threads=0
output=accuracy
pavemap=""
methods="lambda0,paper,ours"
ours_sets=""
while [[ $# -gt 0 ]]; do
  case "$1" in
    --build) build="$2"; shift 2 ;;
    --work) work="$2"; shift 2 ;;
    --flights) flights="$2"; shift 2 ;;
    --duration-s) duration="$2"; shift 2 ;;
    --max-frames) max_frames="$2"; shift 2 ;;
    --stages) stages=1; shift ;;
    --vo-max-frames) vo_max_frames="$2"; shift 2 ;;
    --only) only="$2"; shift 2 ;;
    --threads) threads="$2"; shift 2 ;;
    --output) output="$2"; shift 2 ;;
    --pavemap) pavemap="$2"; shift 2 ;;
    --methods) methods="$2"; shift 2 ;;
    --ours-set) ours_sets+=" --set $2"; shift 2 ;;
    -h|--help) sed -n '2,29p' "$0"; exit 0 ;;
    *) echo "benchmark_accuracy.sh: unknown option $1" >&2; exit 2 ;;
  esac
done
[[ -n "$pavemap" ]] || pavemap="$root/$build/pipelines/pavemap"
[[ -x "$pavemap" ]] || { echo "missing $pavemap (build the pavemap target)" >&2; exit 1; }
mkdir -p "$work" results
command_log="$work/commands.txt"
# Appended to, never truncated: resumed runs keep the commands that made them (deduplicated below).
touch "$command_log"
run() { echo "$*" >> "$command_log"; "$@"; }

# 1. Flights.
if [[ -z "$flights" ]]; then
  flights="$work/flights"
  synth_args=(synth --preset benchmark -o "$flights")
  [[ -d ../shared/data/textures ]] && synth_args+=(--texture-dir "$(cd ../shared/data/textures && pwd)")
  [[ -n "$duration" ]] && synth_args+=(--duration-s "$duration")
  [[ -n "$max_frames" ]] && synth_args+=(--max-frames "$max_frames")
  run nice "$pavemap" "${synth_args[@]}"
fi
mapfile -t flight_dirs < <(find "$flights" -mindepth 1 -maxdepth 1 -type d -exec test -f '{}/frames.csv' \; -print | sort)
if [[ -n "$only" ]]; then
  selected=()
  for flight in "${flight_dirs[@]}"; do
    [[ ",$only," == *",$(basename "$flight"),"* ]] && selected+=("$flight")
  done
  flight_dirs=("${selected[@]}")
fi
[[ ${#flight_dirs[@]} -gt 0 ]] || { echo "no flights under $flights" >&2; exit 1; }
if [[ -n "$vo_max_frames" && $stages -eq 0 ]]; then
  echo "--vo-max-frames needs --stages" >&2; exit 2
fi

# 2. Runs: the methods differ only in where the normal factor is used.
declare -A method_sets=([lambda0]="--set vo.normal_weight=0 --set ba.normal_weight=0"
                        [paper]="--set vo.normal_weight=10000 --set ba.normal_test=false"
                        [ours]="$ours_sets")
IFS=, read -r -a run_methods <<< "$methods"
for flight in "${flight_dirs[@]}"; do
  name="$(basename "$flight")"
  for method in "${run_methods[@]}"; do
    out="$work/runs/$name/$method"
    # shellcheck disable=SC2206
    sets=(${method_sets[$method]})
    if [[ $stages -eq 1 ]]; then
      # Resumable: a run whose BA report exists is not redone (delete WORK/runs to redo).
      if [[ ! -f "$out/vo/ba_report.json" ]]; then
        vo_args=()
        [[ -n "$vo_max_frames" ]] && vo_args+=(--max-frames "$vo_max_frames")
        run nice "$pavemap" vo "$flight" -o "$out/vo" "${vo_args[@]}" "${sets[@]}"
        run nice "$pavemap" ba "$out/vo" --threads "$threads" "${sets[@]}"
      fi
      vo_trajectory="$out/vo/trajectory_vo.tum"
      ba_trajectory="$out/vo/trajectory.tum"
    else
      run nice "$pavemap" reconstruct "$flight" -o "$out" --method "$method" --threads "$threads" "${sets[@]}"
      vo_trajectory="$out/vo/trajectory.tum"
      ba_trajectory="$out/trajectory.tum"
    fi
    ln -sf "$vo_trajectory" "$out/vo_only.tum"
    ln -sf "$ba_trajectory" "$out/full_ba.tum"
  done
  [[ ",$methods," == *",lambda0,"* && ",$methods," == *",ours,"* ]] || continue
  # 3. Evaluation of every method's two trajectories against the ground truth and the GPS.
  estimates=()
  for method in "${run_methods[@]}"; do
    estimates+=(--estimate "${method}_vo=$work/runs/$name/$method/vo_only.tum")
    estimates+=(--estimate "${method}=$work/runs/$name/$method/full_ba.tum")
  done
  # Ground-truth poses are of the left camera: no --flight, so no GPS lever arm is applied.
  run "$pavemap" evaluate --reference "$flight/groundtruth/poses.tum" \
    "${estimates[@]}" -o "$work/eval_groundtruth/$name" --name "$name" --no-plots
  if [[ -f "$flight/gps.csv" ]]; then
    run "$pavemap" evaluate --flight "$flight" "${estimates[@]}" -o "$work/eval_gps/$name" \
      --name "$name" --no-plots
  fi
done

[[ ",$methods," == *",lambda0,"* && ",$methods," == *",ours,"* ]] || exit 0
# 4. Tables in the paper's layout, the target checks, and the JSON they came from.
OURS_SETS="$ours_sets" METHODS="$methods" python3 - "$work" "$output" "$command_log" "$stages" "${flight_dirs[@]}" <<'PY'
import datetime, json, math, os, subprocess, sys

work, output, command_log, stages = sys.argv[1:5]
flights = sys.argv[5:]
labels = {"lambda0_vo": "λ=0 VO only", "lambda0": "λ=0 + full BA (baseline)",
          "paper_vo": "paper VO only", "paper": "paper + full BA",
          "ours_vo": "ours VO only", "ours": "ours + full BA"}
run = os.environ["METHODS"].split(",")
methods = [(m + suffix, labels[m + suffix]) for m in ("lambda0", "paper", "ours") if m in run
           for suffix in ("_vo", "")]

def read_tum(path):
    rows = []
    for line in open(path):
        if line.startswith("#") or not line.strip():
            continue
        rows.append([float(v) for v in line.split()])
    return rows

def path_length(poses_tum, estimate_tum):
    # Distance flown over the span the estimate covers (all of it unless --vo-max-frames).
    estimate = read_tum(estimate_tum)
    t0, t1 = estimate[0][0], estimate[-1][0]
    points = [r[1:4] for r in read_tum(poses_tum) if t0 - 1e-6 <= r[0] <= t1 + 1e-6]
    return sum(math.dist(a, b) for a, b in zip(points, points[1:]))

data = {"flights": [], "methods": [m for m, _ in methods]}
for flight in flights:
    name = os.path.basename(flight)
    entry = {"name": name, "distance_m": path_length(os.path.join(flight, "groundtruth", "poses.tum"),
                                                     os.path.join(work, "runs", name, "ours", "full_ba.tum"))}
    for reference in ("groundtruth", "gps"):
        metrics_path = os.path.join(work, "eval_" + reference, name, "metrics.json")
        if not os.path.exists(metrics_path):
            continue
        metrics = json.load(open(metrics_path))
        entry[reference] = {e["name"]: {"ate_horizontal": e["metrics"]["ate_horizontal"],
                                        "rde": e["metrics"]["rde"],
                                        "ate_vertical": e["metrics"]["ate_vertical"],
                                        "samples": e["association"]["used"]}
                            for e in metrics["estimates"]}
    for report_path in (os.path.join(work, "runs", name, "ours", "vo", "ba_report.json"),
                        os.path.join(work, "runs", name, "ours", "ba", "ba_report.json")):
        if os.path.exists(report_path):
            summary = json.load(open(report_path))["summary"]
            entry["ours_normal_test"] = {"chi2_per_dof": summary.get("normal_test", {}).get("chi2_per_dof"),
                                         "factor_used": summary.get("normal_factor_used")}
    data["flights"].append(entry)

def stat(entry, reference, method, metric, key):
    value = entry.get(reference, {}).get(method, {}).get(metric, {}).get(key)
    return value if value is not None else float("nan")

def table(reference, metric, title):
    lines = [f"**{title}** (m)", "",
             "| Flight | " + " | ".join(f"{label} Mean | Median | RMSE | SD" for _, label in methods) + " |",
             "|---|" + "---:|" * (4 * len(methods))]
    totals = {m: {k: [] for k in ("mean", "median", "rmse", "sd")} for m, _ in methods}
    for entry in data["flights"]:
        if reference not in entry:
            continue
        cells = []
        for m, _ in methods:
            for k in ("mean", "median", "rmse", "sd"):
                v = stat(entry, reference, m, metric, k)
                totals[m][k].append(v)
                cells.append(f"{v:.4f}")
        lines.append(f"| {entry['name']} | " + " | ".join(cells) + " |")
    cells = []
    for m, _ in methods:
        for k in ("mean", "median", "rmse", "sd"):
            vs = totals[m][k]
            cells.append(f"{sum(vs) / len(vs):.4f}" if vs else "–")
    lines.append("| **Total** | " + " | ".join(cells) + " |")
    lines += ["", "Total = mean of the per-flight statistics (the paper's Total row).", ""]
    return lines

def pct(value, distance):
    return 100.0 * value / distance if distance > 0 else float("nan")

checks = []
rows = []
ate = lambda e, m: stat(e, "groundtruth", m, "ate_horizontal", "rmse")
rde = lambda e, m: stat(e, "groundtruth", m, "rde", "mean")
for e in data["flights"]:
    d = e["distance_m"]
    rows.append(f"| {e['name']} | {d:.1f} | " + " | ".join(f"{pct(ate(e, m), d):.3f}" for m, _ in methods) +
                f" | {100 * (1 - ate(e, 'ours') / ate(e, 'lambda0')):+.1f} | " +
                (f"{100 * (1 - ate(e, 'paper') / ate(e, 'lambda0')):+.1f} | " if "paper" in run else "") +
                " / ".join(f"{stat(e, 'groundtruth', m, 'ate_vertical', 'rmse'):.4f}" for m, _ in methods) + " |")
flights_ok = [e for e in data["flights"] if "groundtruth" in e]
if flights_ok:
    all_within = all(pct(ate(e, "ours"), e["distance_m"]) <= 0.1 for e in flights_ok)
    reductions = [1 - ate(e, "ours") / ate(e, "lambda0") for e in flights_ok]
    mean_reduction = sum(reductions) / len(reductions)
    never_worse = all(r >= 0 for r in reductions)
    rde_lower = sum(rde(e, "ours") for e in flights_ok) < sum(rde(e, "lambda0") for e in flights_ok)
    rde_lower_each = sum(rde(e, "ours") < rde(e, "lambda0") for e in flights_ok)
    rde_equal_each = sum(rde(e, "ours") == rde(e, "lambda0") for e in flights_ok)
    ba_helps = [(e["name"], ate(e, "ours") < ate(e, "ours_vo"), ate(e, "lambda0") < ate(e, "lambda0_vo"))
                for e in flights_ok]
    checks = [
        ("ATE RMSE (ours) ≤ 0.1 % of distance on every flight", all_within,
         ", ".join(f"{pct(ate(e, 'ours'), e['distance_m']):.3f} %" for e in flights_ok)),
        ("ours ≥ 20 % lower ATE RMSE than λ = 0, averaged over flights", mean_reduction >= 0.20,
         f"mean reduction {100 * mean_reduction:+.1f} %"),
        ("ours not worse than λ = 0 on any flight", never_worse,
         ", ".join(f"{100 * r:+.1f} %" for r in reductions)),
        ("RDE lower with the normal factor (mean over flights)", rde_lower,
         f"lower on {rde_lower_each}/{len(flights_ok)} flights, equal on {rde_equal_each}"),
        ("full BA lowers ATE vs VO alone on every flight (ours)", all(b for _, b, _ in ba_helps),
         ", ".join(f"{n}: {'yes' if b else 'no'}" for n, b, _ in ba_helps)),
        ("full BA lowers ATE vs VO alone on every flight (λ = 0)", all(b for _, _, b in ba_helps),
         ", ".join(f"{n}: {'yes' if b else 'no'}" for n, _, b in ba_helps)),
    ]
    data["checks"] = [{"target": t, "met": bool(ok), "measured": s} for t, ok, s in checks]

commit = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True).stdout.strip()
dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True, text=True).stdout.strip()
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
load = open("/proc/loadavg").read().split()[:3]
data["provenance"] = {"date_utc": f"{datetime.datetime.utcnow():%Y-%m-%d %H:%M}", "commit": commit,
                      "dirty_tree": bool(dirty), "cpu": cpu, "nproc": nproc, "loadavg_end": load,
                      "mode": "vo+ba stages" if stages == "1" else "reconstruct"}
json.dump(data, open(f"results/{output}.json", "w"), indent=1)

out = [f"# Accuracy: normal factor vs λ = 0, VO alone vs full BA", "",
       f"Produced by `scripts/benchmark_accuracy.sh` (commands below; raw numbers in `results/{output}.json`); do not edit by hand.", "",
       f"- date (UTC) {data['provenance']['date_utc']}, commit {commit}{' (working tree had uncommitted changes of other modules)' if dirty else ''}",
       f"- machine: {nproc} cores, {cpu}; load average at the end {' '.join(load)} (accuracy does not depend on load)",
       f"- mode: {data['provenance']['mode']}; methods: λ = 0 for VO and BA (`--set vo.normal_weight=0 --set ba.normal_weight=0`), "
       + ("the paper's method (`--set vo.normal_weight=10000 --set ba.normal_test=false`: the factor in the VO and the full BA, no test), " if "paper" in run else "")
       + "and ours, the defaults" + (f" with `{os.environ.get('OURS_SETS', '').strip()}`" if os.environ.get('OURS_SETS', '').strip() else "") + " (the plain VO, then the full BA with the factor where its normal test accepts it)",
       f"- ATE: horizontal, after SE(3) Umeyama alignment; RDE: Δ = 20 samples (paper §IV-C); `pavemap evaluate`", ""]
if checks:
    out += ["## Targets (issue 6), against the ground truth", "", "| target | met | measured |", "|---|---|---|"]
    out += [f"| {t} | {'yes' if ok else '**no**'} | {s} |" for t, ok, s in checks]
    out += ["", "| Flight | distance (m) | " + " | ".join(f"{label} ATE RMSE (% of distance)" for _, label in methods) +
            " | ours vs λ=0 (% lower) | " + ("paper vs λ=0 (% lower) | " if "paper" in run else "") +
            "z (vertical) RMSE " + " / ".join(label for _, label in methods) + " (m) |",
            "|---|---:|" + "---:|" * (len(methods) + 2 + ("paper" in run))] + rows + [""]
tests = [(e["name"], e["ours_normal_test"]) for e in data["flights"] if "ours_normal_test" in e]
if tests:
    out += ["## The normal test of ours (BaOptions::normal_test; ba_report.json)", "",
            "| Flight | χ² / dof of the normals against the image-only BA | normal factor used |",
            "|---|---:|---|"]
    out += [f"| {n} | {t['chi2_per_dof']:.2f} | {'yes' if t['factor_used'] else 'no'} |"
            if t["chi2_per_dof"] is not None else f"| {n} | – | {'yes' if t['factor_used'] else 'no'} |"
            for n, t in tests] + [""]
out += ["## Against the ground-truth poses", ""]
out += table("groundtruth", "ate_horizontal", "ATE (horizontal)")
out += table("groundtruth", "rde", "RDE")
if any("gps" in e for e in data["flights"]):
    out += ["## Against the noisy GPS (as the paper)", ""]
    out += table("gps", "ate_horizontal", "ATE (horizontal)")
    out += table("gps", "rde", "RDE")
out += ["## Commands", "", "```"] + list(dict.fromkeys(l.rstrip() for l in open(command_log))) + ["```", ""]
open(f"results/{output}.md", "w").write("\n".join(out))
print("\n".join(out))
PY
