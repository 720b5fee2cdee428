#!/usr/bin/env bash
# Measures the synthetic flight renderer and writes results/synth.md; renders a short demo
# flight with the CLI and builds the image montage docs/images/synth_montage.png from it.
#
#   scripts/benchmark_synth.sh [BUILD_DIR]      (default: build)
#
# The machine is shared: the load average is recorded beside every figure, and the CPU time
# per frame (all threads) is reported as well, since on a loaded machine the wall-clock rate
# says little about what an idle one does.
set -euo pipefail
# Debian's python3 (with python3-matplotlib), not whatever python3 comes first in PATH.
python=${PYTHON:-/usr/bin/python3}
cd "$(dirname "$0")/.."
build=${1:-build}
bench="$build/benchmarks/synth/synth_bench"
pavemap="$build/pipelines/pavemap"
for binary in "$bench" "$pavemap"; do
  [[ -x "$binary" ]] || { echo "missing $binary: build the synth_bench and pavemap targets" >&2; exit 1; }
done
out=results/synth.md
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

load_before=$(cut -d' ' -f1-3 /proc/loadavg)
"$bench" --benchmark_filter='Flight|RayCast|BuildChunk' --benchmark_min_time=3 \
  --benchmark_format=console --benchmark_out="$tmp/bench.json" --benchmark_out_format=json \
  > "$tmp/bench.txt"
load_after=$(cut -d' ' -f1-3 /proc/loadavg)

# End to end through the CLI (rendering, PNG encoding, atomic writes, ground truth).
flight="$tmp/demo"
texture_args=()
if [[ -d ../shared/data/textures/asphalt ]]; then texture_args=(--texture-dir ../shared/data/textures); fi
start=$(date +%s.%N)
"$pavemap" synth -o "$flight" --preset demo --duration-s 5 2> "$tmp/synth.log"
end=$(date +%s.%N)
load_cli=$(cut -d' ' -f1-3 /proc/loadavg)
frames=$(($(wc -l < "$flight/frames.csv") - 1))
cli_rate=$("$python" -c "print(f'{$frames / ($end - $start):.2f}')")
render_rate=$(grep -o '([0-9.]* stereo frames/s)' "$tmp/synth.log" | tr -d '(' | cut -d' ' -f1)

photo_flight="$tmp/photo"
if [[ ${#texture_args[@]} -gt 0 ]]; then
  "$pavemap" synth -o "$photo_flight" --preset demo --duration-s 2 --seed 2 "${texture_args[@]}" \
    2> /dev/null
fi

# Montage: procedural frames 0, 75, 150 (left), a right image, a true disparity map and,
# when the shared textures exist, a photo-textured frame.
mkdir -p docs/images
"$python" - "$flight" "$photo_flight" docs/images/synth_montage.png <<'EOF'
import os, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import matplotlib.image as mpimg
flight, photo, out = sys.argv[1:4]
panels = [(f"{flight}/left/000000.png", "left 0 (procedural)", "gray"),
          (f"{flight}/left/000075.png", "left 75", "gray"),
          (f"{flight}/right/000075.png", "right 75", "gray"),
          (f"{flight}/left/000150.png", "left 150", "gray"),
          (f"{flight}/groundtruth/disparity/000150.png", "true disparity 150 (px)", "viridis")]
if os.path.exists(f"{photo}/left/000030.png"):
    panels.append((f"{photo}/left/000030.png", "left 30 (photo texture)", "gray"))
cols = 2
rows = (len(panels) + cols - 1) // cols
fig, axes = plt.subplots(rows, cols, figsize=(12, 3.4 * rows))
for ax in axes.ravel():
    ax.axis("off")
for ax, (path, title, cmap) in zip(axes.ravel(), panels):
    image = mpimg.imread(path)
    if "disparity" in path:
        image = image * 65535.0 / 256.0  # matplotlib scales 16-bit PNGs to [0, 1]
        shown = ax.imshow(image, cmap=cmap, vmin=max(0.1, image[image > 0].min()), vmax=image.max())
        fig.colorbar(shown, ax=ax, fraction=0.03)
    else:
        ax.imshow(image, cmap=cmap, vmin=0, vmax=1)
    ax.set_title(title, fontsize=10)
fig.suptitle("pavemap synth, preset demo: 824x449 D435i rig at ~3 m above the road", fontsize=11)
fig.tight_layout()
fig.savefig(out, dpi=80)
EOF

cpu_model=$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //')
{
  echo "# Synthetic flight renderer: speed"
  echo
  echo "Produced by \`scripts/benchmark_synth.sh $build\` (do not edit by hand)."
  echo
  echo "- date: $(date -u '+%Y-%m-%d %H:%M UTC')"
  echo "- commit: $(git rev-parse --short=12 HEAD)$(git diff --quiet -- src/synth || echo ' (src/synth modified)')"
  echo "- machine: $(nproc) cores, $cpu_model"
  echo "- load average (1/5/15 min) before / after the benchmark: $load_before / $load_after;"
  echo "  after the CLI run: $load_cli"
  echo
  echo "Target (issue 3): >= 10 stereo frames/s at 824x449 on this 2-core machine."
  echo
  echo "## Google Benchmark (\`$bench --benchmark_filter='Flight|RayCast|BuildChunk' --benchmark_min_time=3\`)"
  echo
  echo "BM_FlightFrames: consecutive frames of a flight with all camera effects and the true"
  echo "disparity (chunk building amortised as in a real run; no PNG encoding)."
  echo "cpu_ms_per_frame is the CPU time of all threads per stereo frame; on an idle 2-core"
  echo "machine the rate is bounded by 2000 / cpu_ms_per_frame frames/s."
  echo
  echo '```'
  sed -n '/^Benchmark/,$p' "$tmp/bench.txt" | grep -v '^-*$'
  echo '```'
  echo
  "$python" - "$tmp/bench.json" <<'EOF'
import json, sys
data = json.load(open(sys.argv[1]))
print("| benchmark | wall ms/frame | measured frames/s | CPU ms/frame (all threads) | idle 2-core bound frames/s |")
print("|---|---|---|---|---|")
for b in data["benchmarks"]:
    if "FlightFrames" not in b["name"]:
        continue
    cpu = b["cpu_ms_per_frame"]
    print(f"| {b['name'].replace('BM_FlightFrames/', '').replace('/real_time', '')} | {b['real_time']:.0f} | "
          f"{b['stereo_frames_per_s']:.2f} | {cpu:.0f} | {2000.0 / cpu:.1f} |")
EOF
  echo
  echo "## End to end (\`$pavemap synth -o DIR --preset demo --duration-s 5\`)"
  echo
  echo "- $frames frames; rendering alone $render_rate stereo frames/s; whole command"
  echo "  (rendering + PNG encoding + fsync'ed atomic writes + ground truth) $cli_rate frames/s."
  echo
  echo "Montage of the same flight: docs/images/synth_montage.png."
} > "$out"
echo "wrote $out and docs/images/synth_montage.png"
