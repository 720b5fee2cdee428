#!/usr/bin/env bash
# Installs exactly the Debian 12 packages pavemap needs. Idempotent: packages that are
# already installed are skipped, and apt is not touched at all when nothing is missing.
# Works as root, or through sudo otherwise.
set -euo pipefail

PACKAGES=(
  g++ cmake make pkg-config git
  libopencv-dev libopencv-contrib-dev
  libeigen3-dev
  libceres-dev libgoogle-glog-dev libgflags-dev
  libpcl-dev
  libgeographiclib-dev
  nlohmann-json3-dev
  libcli11-dev
  libgtest-dev libgmock-dev libbenchmark-dev
  python3 python3-matplotlib python3-numpy
  # Optional at build time (src/io/CMakeLists.txt): faster PNG decoding of the flights' frames;
  # libtiff-dev (via libopencv-dev) pulls it in anyway, named here so the fast path is certain.
  libdeflate-dev
)
# Optional extras, asked for with --with-slurm (the Slurm executor's integration test).
SLURM_PACKAGES=(slurm-wlm munge)

want=("${PACKAGES[@]}")
for arg in "$@"; do
  case "$arg" in
    --with-slurm) want+=("${SLURM_PACKAGES[@]}") ;;
    *) echo "install_deps.sh: unknown option '$arg' (expected --with-slurm)" >&2; exit 2 ;;
  esac
done

missing=()
for pkg in "${want[@]}"; do
  # No pipe into grep -q: under pipefail an early-exiting grep can fail the pipeline.
  status="$(dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null || true)"
  if [ "$status" != "install ok installed" ]; then
    missing+=("$pkg")
  fi
done
if [ ${#missing[@]} -eq 0 ]; then
  echo "install_deps.sh: all ${#want[@]} packages already installed"
  exit 0
fi

if [ "$(id -u)" -eq 0 ]; then
  SUDO=()
elif command -v sudo >/dev/null 2>&1; then
  SUDO=(sudo)
else
  echo "install_deps.sh: need root or sudo to install: ${missing[*]}" >&2
  exit 1
fi

echo "install_deps.sh: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${SUDO[@]}" apt-get update -qq || echo "install_deps.sh: warning: apt-get update failed; trying the cached package lists" >&2
for pkg in "${missing[@]}"; do
  if ! apt-cache show "$pkg" >/dev/null 2>&1; then
    echo "install_deps.sh: package '$pkg' cannot be found in the configured Debian repositories" >&2
    exit 1
  fi
done
if ! "${SUDO[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"; then
  echo "install_deps.sh: apt-get install failed for: ${missing[*]}" >&2
  exit 1
fi
echo "install_deps.sh: done"
