#!/usr/bin/env bash
# Regenerates configs/default.json from the options structs' in-class defaults (run after
# adding or changing an option; pipelines/pipeline_config_test fails until you do).
#   scripts/update_default_config.sh        builds pavemap into build/ (or $PAVEMAP_BUILD_DIR)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
cmake -S "$root" -B "$build_dir" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build_dir" --target pavemap -j "${PAVEMAP_JOBS:-$(nproc)}"
"$build_dir/pipelines/pavemap" config --dump-defaults -o "$root/configs/default.json"
echo "wrote $root/configs/default.json"
