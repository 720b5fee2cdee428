#!/usr/bin/env bash
# Fresh machine to green tests: installs the Debian packages, builds, runs the whole suite.
#   scripts/test.sh              everything (the Slurm integration test too: slurm-wlm is
#                                installed with the other packages)
#   scripts/test.sh -L unit      extra arguments go to ctest (-LE slow: skip the slow ones)
# Environment: PAVEMAP_BUILD_DIR (default build/), PAVEMAP_JOBS (default: all cores).
# Non-interactive (CI runs it with CI=true and no stdin). Tests that need ../shared/data skip
# when it is absent.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build_dir="${PAVEMAP_BUILD_DIR:-$root/build}"
jobs="${PAVEMAP_JOBS:-$(nproc)}"
start=$(date +%s)
"$root/scripts/install_deps.sh" --with-slurm </dev/null
PAVEMAP_BUILD_DIR="$build_dir" PAVEMAP_JOBS="$jobs" "$root/scripts/build.sh"
built=$(date +%s)
cd "$build_dir"
status=0
ctest --output-on-failure --no-tests=error -j "$jobs" "$@" </dev/null || status=$?
end=$(date +%s)
echo "test.sh: build $((built - start)) s, tests $((end - built)) s, total $((end - start)) s"
exit "$status"
