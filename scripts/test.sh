#!/usr/bin/env bash
# Fresh machine to green tests: installs the Debian packages, builds, runs the whole suite.
#   scripts/test.sh            everything (the Slurm integration test too, when slurm-wlm is
#                              installed)
#   scripts/test.sh -L unit    extra arguments go to ctest
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/install_deps.sh" --with-slurm
"$root/scripts/build.sh"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
cd "$build_dir"
ctest --output-on-failure --timeout 1200 "$@"
