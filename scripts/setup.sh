#!/usr/bin/env bash
# Installs what is missing (Debian 12 packages, as root), then configures and
# builds sfmlearner into ./build. A second run installs nothing and rebuilds
# only what changed.
#
#   bash scripts/setup.sh            # install + build
#   SFM_BUILD_TYPE=Debug bash scripts/setup.sh
set -euo pipefail
cd "$(dirname "$0")/.."

PACKAGES=(
  cmake ninja-build g++ pkg-config git
  libtorch-dev            # LibTorch 1.13 (CPU); a CUDA libtorch works via CMAKE_PREFIX_PATH
  libopenblas0-pthread    # fast BLAS for LibTorch (the reference BLAS is very slow)
  libopencv-dev           # images, video, optical flow, drawing
  libeigen3-dev           # small fixed-size geometry (calibration, poses)
  libyaml-cpp-dev         # configs
  libspdlog-dev libfmt-dev
  time                    # /usr/bin/time -v for the memory figures in BENCHMARKS.md
  libcli11-dev            # the command line: subcommands and --help without hand-written parsing
  nlohmann-json3-dev      # Cityscapes camera JSON, results.json
  libgtest-dev            # the test suite
  libmatio-dev            # Make3D .mat files
  libgloo-dev             # c10d ProcessGroupGloo headers (data-parallel training)
  python3-torch python3-numpy  # cross-check tests only (TorchScript parity); never used at run time
  clang libclang-rt-14-dev     # the checking build only (scripts/sanitize.sh): ASan, UBSan, libFuzzer
)

missing=()
for p in "${PACKAGES[@]}"; do
  if ! dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed"; then
    missing+=("$p")
  fi
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  if [[ $(id -u) -ne 0 ]]; then
    echo "setup: run as root (or install the packages above with sudo apt-get install)" >&2
    exit 1
  fi
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -q
  apt-get install -y -q --no-install-recommends "${missing[@]}"
else
  echo "setup: all ${#PACKAGES[@]} packages present"
fi

build_type=${SFM_BUILD_TYPE:-Release}
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE="$build_type" ${SFM_CMAKE_ARGS:-}
cmake --build build -j "$(nproc)"
