#!/usr/bin/env bash
# Renders the planar twins of the benchmark flights (results/accuracy_planar.md): the seed,
# height, speed, camera tilt (and for s16 the motion blur) of each benchmark flight over a
# road that is one plane (`scene.vertical_profile_scale 0`, `cross_slope 0`, `grade 0`), the
# ground-normal factor's assumption. s11 is 60 s like its twin, the others 40 s (rendering
# time). Photo textures from ../shared/data/textures.
#
#   benchmarks/accuracy/planar_twins/render.sh PAVEMAP OUTPUT_ROOT
# then: scripts/benchmark_accuracy.sh --flights OUTPUT_ROOT --stages --output accuracy_planar
set -euo pipefail
pavemap="$1"
root="$2"
here="$(cd "$(dirname "$0")" && pwd)"
textures="$(cd "$here/../../../../shared/data/textures" && pwd)"
mkdir -p "$root"
for config in "$here"/planar_s*.json; do
  name="$(basename "$config" .json)"
  nice "$pavemap" synth --preset demo --config "$config" --texture-dir "$textures" -o "$root/$name"
done
