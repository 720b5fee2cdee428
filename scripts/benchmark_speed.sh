#!/usr/bin/env bash
# Speed benchmark of `pavemap reconstruct` -> results/speed.md.
#   scripts/benchmark_speed.sh [WORK_DIR]        (default /tmp/pavemap-speed)
# Environment: PAVEMAP_BUILD_DIR (default build/), SPEED_DURATION_S (benchmark flight length,
# default 20 s = 600 frames at 30 fps, 824x449), SPEED_LONG_FACTOR (default 10: the long
# flight for the memory check is this many times the benchmark length), SPEED_THREADS
# (default: all cores), SPEED_OUTPUT (default results/speed.md).
#
# The long flight replays the benchmark flight's images forward and backward (a drone flying
# the same road back and forth, with continuous motion and strictly increasing timestamps), so
# it costs no extra rendering; what it measures is whether memory grows with flight length.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-/tmp/pavemap-speed}"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
duration="${SPEED_DURATION_S:-20}"
factor="${SPEED_LONG_FACTOR:-10}"
threads="${SPEED_THREADS:-0}"
output="${SPEED_OUTPUT:-$root/results/speed.md}"
pavemap="$build_dir/pipelines/pavemap"
[ -x "$pavemap" ] || { echo "benchmark_speed.sh: build first ($pavemap missing)" >&2; exit 1; }
mkdir -p "$work"

flight="$work/flight_${duration}s"
if [ ! -f "$flight/frames.csv" ]; then
  echo "== rendering the ${duration} s benchmark flight"
  "$pavemap" synth --preset demo --duration-s "$duration" -o "$flight"
fi
long="$work/flight_${duration}s_x${factor}"
if [ ! -f "$long/frames.csv" ]; then
  echo "== writing the x${factor} flight (replays $flight)"
  python3 - "$flight" "$long" "$factor" <<'PY'
import csv, os, shutil, sys
src, dst, factor = sys.argv[1], sys.argv[2], int(sys.argv[3])
os.makedirs(dst, exist_ok=True)
shutil.copy(os.path.join(src, "calibration.json"), dst)
for sub in ("left", "right"):
    link = os.path.join(dst, sub)
    if not os.path.exists(link):
        os.symlink(os.path.join(src, sub), link)
rows = list(csv.DictReader(open(os.path.join(src, "frames.csv"))))
dt = float(rows[1]["timestamp_s"]) - float(rows[0]["timestamp_s"])
with open(os.path.join(dst, "frames.csv"), "w") as out:
    out.write("timestamp_s,left,right\n")
    i = 0
    for lap in range(factor):
        seq = rows if lap % 2 == 0 else rows[::-1]
        for r in seq:
            out.write("%.6f,%s,%s\n" % (i * dt, r["left"], r["right"]))
            i += 1
PY
fi

run() {  # run NAME FLIGHT
  local out="$work/out_$1"
  echo "== reconstruct $1 ($(uptime | sed 's/.*load average: //') load before)"
  /usr/bin/time -v "$pavemap" reconstruct "$2" -o "$out" --force --threads "$threads" \
    >"$work/$1.log" 2>"$work/$1.time" || { tail -5 "$work/$1.log" "$work/$1.time"; exit 1; }
  uptime | sed 's/.*load average: //' >"$work/$1.load_after"
}
load_before="$(uptime | sed 's/.*load average: //')"
run benchmark "$flight"
run long "$long"

commit="$(git -C "$root" rev-parse --short=12 HEAD 2>/dev/null || echo unknown)"
python3 - "$work" "$output" "$commit" "$load_before" "$duration" "$factor" <<'PY'
import json, os, re, subprocess, sys, datetime
work, output, commit, load_before, duration, factor = sys.argv[1:7]
def peak_kb(path):
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", open(path).read())
    return int(m.group(1)) if m else 0
def cpu_percent(path):
    m = re.search(r"Percent of CPU this job got: (\d+)%", open(path).read())
    return m.group(1) if m else "?"
bench = json.load(open(os.path.join(work, "out_benchmark", "report.json")))
long = json.load(open(os.path.join(work, "out_long", "report.json")))
cpu = "?"
for line in open("/proc/cpuinfo"):
    if line.startswith("model name"):
        cpu = line.split(":", 1)[1].strip(); break
nproc = os.cpu_count()
n = bench["num_frames"]
st = {k: v["summary"] for k, v in bench["stages"].items()}
rows = []
def per_frame(name, stats):
    if stats and stats.get("count"):
        rows.append((name, stats["mean_ms"], stats["median_ms"], stats["p95_ms"], stats["count"]))
vo = st.get("vo", {})
per_frame("Ground normal (per frame, stereo fast path)", vo.get("ground_normal"))
per_frame("Features (FAST/ORB + stereo matching)", vo.get("features"))
per_frame("Tracking (matching + pose optimisation)", vo.get("tracking"))
per_frame("Local mapping (keyframes, local BA)", vo.get("local_mapping"))
lines = []
lines.append("# Speed of `pavemap reconstruct`\n")
lines.append("Produced by `scripts/benchmark_speed.sh` (do not edit by hand).\n")
lines.append("| | |\n|---|---|")
lines.append("| date (UTC) | %s |" % datetime.datetime.utcnow().strftime("%Y-%m-%d %H:%M"))
lines.append("| commit | %s |" % commit)
lines.append("| CPU | %s |" % cpu)
lines.append("| cores (nproc) | %d |" % nproc)
lines.append("| load average before / after benchmark run | %s / %s |" % (load_before, open(os.path.join(work, "benchmark.load_after")).read().strip()))
lines.append("| flight | synthetic demo flight, %s s, %d frames, %sx%s |" % (duration, n, "824", "449"))
lines.append("| command | `pavemap reconstruct FLIGHT -o OUT --force --threads %s` |" % bench.get("threads"))
lines.append("")
lines.append("**The machine is shared: with a load average above the core count these timings are "
             "inflated by the other processes and are not the tool's speed.**\n")
lines.append("## Per-frame modules (ms per frame, Table III layout extended)\n")
lines.append("| Module | Mean (ms) | Median (ms) | P95 (ms) | frames |\n|---|---|---|---|---|")
for name, mean, med, p95, count in rows:
    lines.append("| %s | %.1f | %.1f | %.1f | %d |" % (name, mean, med, p95, count))
lines.append("")
lines.append("## Stages (wall time, ms per frame of the flight)\n")
lines.append("| Stage | wall (s) | ms/frame |\n|---|---|---|")
for k, v in st.items():
    lines.append("| %s | %.2f | %.1f |" % (k, v.get("wall_s", 0), v.get("ms_per_frame", 0)))
if "map" in st:
    m = st["map"]
    lines.append("\nMap stage: %s keyframes, %s ms/keyframe dense stereo, %s ms/keyframe fusion." % (
        m.get("num_keyframes", "?"), round(m.get("stereo_ms_per_keyframe", 0), 1), round(m.get("fusion_ms_per_keyframe", 0), 1)))
lines.append("")
lines.append("## Whole pipeline\n")
lines.append("| flight | frames | wall (s) | frames/s | peak RSS (MiB) | CPU |\n|---|---|---|---|---|---|")
lines.append("| benchmark | %d | %.1f | %.1f | %.0f | %s%% |" % (n, bench["wall_s"], bench["frames_per_s"], peak_kb(os.path.join(work, "benchmark.time")) / 1024, cpu_percent(os.path.join(work, "benchmark.time"))))
lines.append("| x%s (memory check) | %d | %.1f | %.1f | %.0f | %s%% |" % (factor, long["num_frames"], long["wall_s"], long["frames_per_s"], peak_kb(os.path.join(work, "long.time")) / 1024, cpu_percent(os.path.join(work, "long.time"))))
lines.append("")
lines.append("Targets (issue 9): whole pipeline >= 30 frames/s, tracking median <= 15 ms/frame, peak "
             "memory of the x10 flight <= 2 GB (2048 MiB).")
open(output, "w").write("\n".join(lines) + "\n")
print("\n".join(lines))
PY
