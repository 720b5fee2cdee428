#!/usr/bin/env bash
# Configures and builds pavemap (Release) into build/ (or $PAVEMAP_BUILD_DIR).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
jobs="${PAVEMAP_JOBS:-$(nproc)}"
cmake -S "$root" -B "$build_dir" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build_dir" -j "$jobs"
