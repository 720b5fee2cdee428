#!/usr/bin/env bash
# Speed benchmark of `pavemap reconstruct` (issue 9) -> results/speed.md.
#   scripts/benchmark_speed.sh [WORK_DIR]        (default /tmp/pavemap-speed)
# Environment:
#   PAVEMAP_BUILD_DIR  build directory (default build/)
#   SPEED_FLIGHT       benchmark flight (default /work/flights/bench/bench_h3_v2_s12, a flight
#                      of `pavemap synth --preset benchmark`); when it does not exist, a demo
#                      flight of SPEED_DURATION_S is rendered into WORK_DIR instead (CI).
#   SPEED_DURATION_S   the first this many seconds of the flight are timed (default 60 =
#                      1800 frames at 30 fps, 824x449)
#   SPEED_LONG_FACTOR  the memory check runs a flight this many times longer (default 10;
#                      0 skips it)
#   SPEED_THREADS      --threads of reconstruct (default 0: all cores)
#   SPEED_OUTPUT       default results/speed.md
#
# The timed flight is a view of SPEED_FLIGHT: its first SPEED_DURATION_S of frames, GPS and
# ground truth, with the image directories linked (no copy). The long flight replays those
# images forward and backward (a drone flying the same road back and forth, with continuous
# motion and strictly increasing timestamps), so it costs no rendering; what it measures is
# whether memory grows with flight length.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
work="${1:-/tmp/pavemap-speed}"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
source_flight="${SPEED_FLIGHT:-/work/flights/bench/bench_h3_v2_s12}"
duration="${SPEED_DURATION_S:-60}"
factor="${SPEED_LONG_FACTOR:-10}"
threads="${SPEED_THREADS:-0}"
output="${SPEED_OUTPUT:-$root/results/speed.md}"
pavemap="$build_dir/pipelines/pavemap"
python=/usr/bin/python3
[ -x "$python" ] || python=python3
[ -x "$pavemap" ] || { echo "benchmark_speed.sh: build first ($pavemap missing)" >&2; exit 1; }
mkdir -p "$work"
cd "$root"  # the texture directory below is relative to the project root

if [ -f "$source_flight/frames.csv" ]; then
  flight_label="first ${duration} s of $(basename "$source_flight") (pavemap synth --preset benchmark)"
else
  source_flight="$work/demo_${duration}s"
  flight_label="pavemap synth --preset demo --duration-s ${duration} (no benchmark flight found)"
  if [ ! -f "$source_flight/frames.csv" ]; then
    echo "== rendering a ${duration} s demo flight (no benchmark flight at ${SPEED_FLIGHT:-/work/flights/bench/bench_h3_v2_s12})"
    textures=()
    [ -d ../shared/data/textures ] && textures=(--texture-dir ../shared/data/textures)
    "$pavemap" synth --preset demo --duration-s "$duration" "${textures[@]}" -o "$source_flight"
  fi
fi

flight="$work/flight_${duration}s"
long="$work/flight_${duration}s_x${factor}"
"$python" - "$source_flight" "$flight" "$duration" "$long" "$factor" <<'PY'
import csv, os, shutil, sys
src, dst, duration, long_dst, factor = sys.argv[1], sys.argv[2], float(sys.argv[3]), sys.argv[4], int(sys.argv[5])

def link(target, name):
    if os.path.islink(name):
        os.remove(name)
    os.symlink(os.path.abspath(target), name)

def head_csv(path, out, limit_s, column="timestamp_s"):
    """Rows with timestamp < limit_s (60 s at 30 fps: 1800 frames)."""
    with open(path) as f, open(out, "w") as o:
        header = f.readline()
        o.write(header)
        index = header.strip().split(",").index(column)
        for line in f:
            if line.strip() and float(line.split(",")[index]) < limit_s - 1e-6:
                o.write(line)

def head_tum(path, out, limit_s):
    with open(path) as f, open(out, "w") as o:
        for line in f:
            if line.startswith("#") or not line.strip() or float(line.split()[0]) < limit_s - 1e-6:
                o.write(line)

# The timed flight: the first `duration` seconds.
os.makedirs(dst, exist_ok=True)
shutil.copy(os.path.join(src, "calibration.json"), dst)
for sub in ("left", "right"):
    link(os.path.join(src, sub), os.path.join(dst, sub))
head_csv(os.path.join(src, "frames.csv"), os.path.join(dst, "frames.csv"), duration)
if os.path.exists(os.path.join(src, "gps.csv")):
    head_csv(os.path.join(src, "gps.csv"), os.path.join(dst, "gps.csv"), duration)
gt = os.path.join(src, "groundtruth")
if os.path.isdir(gt):
    os.makedirs(os.path.join(dst, "groundtruth"), exist_ok=True)
    head_tum(os.path.join(gt, "poses.tum"), os.path.join(dst, "groundtruth", "poses.tum"), duration)
    for name in ("origin.json",):
        if os.path.exists(os.path.join(gt, name)):
            shutil.copy(os.path.join(gt, name), os.path.join(dst, "groundtruth", name))

# The long flight for the memory check: the timed flight's images forward and backward.
if factor > 0:
    rows = list(csv.DictReader(open(os.path.join(dst, "frames.csv"))))
    os.makedirs(long_dst, exist_ok=True)
    shutil.copy(os.path.join(dst, "calibration.json"), long_dst)
    for sub in ("left", "right"):
        link(os.path.join(src, sub), os.path.join(long_dst, sub))
    dt = float(rows[1]["timestamp_s"]) - float(rows[0]["timestamp_s"])
    with open(os.path.join(long_dst, "frames.csv"), "w") as out:
        out.write("timestamp_s,left,right\n")
        i = 0
        for lap in range(factor):
            for r in (rows if lap % 2 == 0 else rows[::-1]):
                out.write("%.6f,%s,%s\n" % (i * dt, r["left"], r["right"]))
                i += 1
PY

load() { cut -d' ' -f1-3 /proc/loadavg; }
run() {  # run NAME FLIGHT
  local out="$work/out_$1"
  load >"$work/$1.load_before"
  echo "== reconstruct $1 (load average before: $(load))"
  /usr/bin/time -v "$pavemap" reconstruct "$2" -o "$out" --force --threads "$threads" \
    >"$work/$1.log" 2>"$work/$1.time" || { tail -5 "$work/$1.log" "$work/$1.time"; exit 1; }
  load >"$work/$1.load_after"
}
run benchmark "$flight"
rm -f "$work/long.time"
[ "$factor" -gt 0 ] && run long "$long"

commit="$(git -C "$root" rev-parse --short=12 HEAD 2>/dev/null || echo unknown)"
dirty=""
git -C "$root" diff --quiet HEAD 2>/dev/null || dirty=" (working tree has uncommitted changes)"
"$python" - "$work" "$output" "$commit$dirty" "$flight_label" "$factor" <<'PY'
import datetime, json, os, re, sys
work, output, commit, flight_label, factor = sys.argv[1:6]
factor = int(factor)

def read(path):
    return open(path).read().strip() if os.path.exists(path) else "?"

def peak_mib(path):
    m = re.search(r"Maximum resident set size \(kbytes\): (\d+)", read(path))
    return int(m.group(1)) / 1024 if m else float("nan")

def cpu_percent(path):
    m = re.search(r"Percent of CPU this job got: (\d+)%", read(path))
    return m.group(1) + "%" if m else "?"

def cpu_seconds(path):
    text = read(path)
    user = re.search(r"User time \(seconds\): ([\d.]+)", text)
    system = re.search(r"System time \(seconds\): ([\d.]+)", text)
    return float(user.group(1)) + float(system.group(1)) if user and system else float("nan")

bench = json.load(open(os.path.join(work, "out_benchmark", "report.json")))
cpu = "?"
for line in open("/proc/cpuinfo"):
    if line.startswith("model name"):
        cpu = line.split(":", 1)[1].strip()
        break
n = bench["num_frames"]
st = {k: v["summary"] for k, v in bench["stages"].items()}
vo = st.get("vo", {})
load_before = read(os.path.join(work, "benchmark.load_before"))
load_after = read(os.path.join(work, "benchmark.load_after"))

L = []
L.append("# Speed of `pavemap reconstruct`\n")
L.append("Produced by `scripts/benchmark_speed.sh` (do not edit by hand).\n")
L.append("| | |\n|---|---|")
L.append("| date (UTC) | %s |" % datetime.datetime.utcnow().strftime("%Y-%m-%d %H:%M"))
L.append("| commit | %s |" % commit)
L.append("| CPU | %s |" % cpu)
L.append("| cores (nproc) | %d |" % os.cpu_count())
L.append("| load average (1, 5, 15 min) before / after the timed run | %s / %s |" % (load_before, load_after))
L.append("| flight | %s: %d frames |" % (flight_label, n))
L.append("| command | `pavemap reconstruct FLIGHT -o OUT --force --threads %s` (reported threads: %s) |"
         % (os.environ.get("SPEED_THREADS", "0"), bench.get("threads")))
L.append("")
try:
    busy = float(load_before.split()[0]) > os.cpu_count()
except ValueError:
    busy = True
if busy:
    L.append("**The load average before the run was above the core count: other processes shared the "
             "cores, so these timings are inflated and are not the tool's speed.**\n")

L.append("## Per-frame modules (ms per frame; the paper's Table III layout, extended)\n")
L.append("| Module | Mean (ms) | Median (ms) | P95 (ms) | frames |\n|---|---|---|---|---|")
for name, key in (("Ground normal (per measured frame: keyframes without the VO factor)", "ground_normal"),
                  ("Features (FAST/ORB + stereo matching)", "features"),
                  ("Tracking (matching + pose optimisation)", "tracking"),
                  ("Local mapping (keyframes, local BA)", "local_mapping")):
    s = vo.get(key)
    if s and s.get("count"):
        L.append("| %s | %.1f | %.1f | %.1f | %d |" % (name, s["mean_ms"], s["median_ms"], s["p95_ms"], s["count"]))
L.append("")
L.append("Inside the vo stage these run partly side by side (prefetch threads), so their sum is "
         "more than the stage's wall time per frame below.\n")

L.append("## Stages (wall time over the whole flight, ms per frame of the flight)\n")
L.append("| Stage | wall (s) | ms/frame |\n|---|---|---|")
for k, v in st.items():
    L.append("| %s | %.2f | %.2f |" % (k, v.get("wall_s", 0), v.get("ms_per_frame", 0)))
total_stage = sum(v.get("wall_s", 0) for v in st.values())
L.append("| (outside the stages: reading the frame list, fingerprint, report) | %.2f | %.2f |"
         % (bench["wall_s"] - total_stage, 1e3 * (bench["wall_s"] - total_stage) / max(1, n)))
if "map" in st:
    m = st["map"]
    L.append("\nMap stage: %s keyframes (one per %.1f frames), %.1f ms/keyframe dense stereo (on the "
             "stereo thread), %.1f ms/keyframe fusion (integration + tile finishing, partly on the tile "
             "thread); the two overlap." % (m.get("num_keyframes", "?"), n / max(1, m.get("num_keyframes", 1)),
                                           m.get("stereo_ms_per_keyframe", 0), m.get("fusion_ms_per_keyframe", 0)))
    fuse_path = os.path.join(work, "out_benchmark", "fuse_report.json")
    if os.path.exists(fuse_path):
        fr = json.load(open(fuse_path))
        ms, fu = fr.get("motion_stereo", {}), fr.get("fusion", {})
        nk = max(1, fr.get("summary", {}).get("num_keyframes", 1))
        L.append("Of the dense stereo, motion stereo took %.1f ms/keyframe (%s of %d keyframes); of the "
                 "fusion, integration %.1f and tile finishing %.1f ms/keyframe (thread time, summed)."
                 % (ms.get("ms_per_keyframe", 0), ms.get("keyframes", 0), nk,
                    fu.get("integrate_ms", 0) / nk, fu.get("finish_tiles_ms", 0) / nk))
if "plots" in st and "plot_wall_s" in st["plots"]:
    L.append("Plots: the Python process took %.2f s beside the map stage; the table's plots row is "
             "the wait after it." % st["plots"]["plot_wall_s"])
L.append("")

L.append("## Whole pipeline\n")
L.append("| flight | frames | wall (s) | frames/s | CPU time (s) | CPU | peak RSS (MiB) | load before |\n|---|---|---|---|---|---|---|---|")
def row(name, report, tag):
    t = os.path.join(work, tag + ".time")
    L.append("| %s | %d | %.1f | %.1f | %.1f | %s | %.0f | %s |" % (
        name, report["num_frames"], report["wall_s"], report["frames_per_s"], cpu_seconds(t), cpu_percent(t),
        peak_mib(t), read(os.path.join(work, tag + ".load_before")).split()[0]))
row("benchmark", bench, "benchmark")
if factor > 0 and os.path.exists(os.path.join(work, "out_long", "report.json")):
    row("x%d (memory check: the same images forward and backward)" % factor,
        json.load(open(os.path.join(work, "out_long", "report.json"))), "long")
L.append("")

tracking = vo.get("tracking", {})
fps = bench["frames_per_s"]
peak_long = peak_mib(os.path.join(work, "long.time")) if factor > 0 else float("nan")
L.append("## Targets (issue 9)\n")
L.append("| target | measured | met |\n|---|---|---|")
L.append("| whole pipeline >= 30 frames/s | %.1f frames/s | %s |" % (fps, "yes" if fps >= 30 else "no"))
if tracking.get("count"):
    L.append("| tracking <= 15 ms/frame median | %.1f ms | %s |" % (tracking["median_ms"], "yes" if tracking["median_ms"] <= 15 else "no"))
if factor > 1:
    # The issue's check is a flight ten times the benchmark length; a shorter check only
    # projects it, from the growth between the two runs (linear in the number of frames).
    peak_bench = peak_mib(os.path.join(work, "benchmark.time"))
    growth_per_frame = (peak_long - peak_bench) / ((factor - 1) * bench["num_frames"])
    projected_x10 = peak_bench + growth_per_frame * 9 * bench["num_frames"]
    if factor >= 10:
        verdict = "yes" if peak_long <= 2048 else "no"
    else:
        verdict = "not shown (x%d run); projected x10 %.0f MiB: %s" % (
            factor, projected_x10, "would pass" if projected_x10 <= 2048 else "would fail")
    L.append("| peak memory of the x10 flight <= 2 GB (2048 MiB) | x%d flight %.0f MiB (benchmark flight: %.0f MiB) | %s |" % (
        factor, peak_long, peak_bench, verdict))
    L.append("| peak memory does not grow with flight length | %.1f MiB per 1000 frames | %s |" % (
        1000 * growth_per_frame, "yes" if peak_long <= 1.1 * peak_bench else "no"))
open(output, "w").write("\n".join(L) + "\n")
print("\n".join(L))
PY
