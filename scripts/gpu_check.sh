#!/bin/bash
# The GPU check (issue: speed): build the core libraries (geometry, models,
# losses: LibTorch only) against the CUDA libtorch that the machine's PyTorch
# ships, run their tests, and time the Python reference step there.
#
#   bash scripts/gpu_check.sh [BUILD_DIR]        (run from the repository root)
#
# Nothing is downloaded; it needs cmake, a C++17 compiler, PyTorch with CUDA,
# and GoogleTest for the tests (skipped with a message where it is absent).
set -euo pipefail
build=${1:-build-gpu}
py=${PYTHON:-python3}
prefix=$("$py" -c 'import torch; print(torch.utils.cmake_prefix_path)')
"$py" -c 'import torch; print("torch", torch.__version__, "cuda", torch.version.cuda, "device",
  torch.cuda.get_device_name(0) if torch.cuda.is_available() else "none")'
tests=ON
if ! ls /usr/lib/*/libgtest.a /usr/lib/libgtest.a /usr/local/lib/libgtest.a >/dev/null 2>&1; then
  echo "GoogleTest not found: building the libraries only"
  tests=OFF
fi
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" \
  -DSFM_BUILD_APP=OFF -DSFM_BUILD_TESTS=$tests
cmake --build "$build" -j "$(nproc)"
if [ "$tests" = ON ]; then
  ctest --test-dir "$build" --output-on-failure -j "$(nproc)"
fi
if [ -f ../shared/bench/reference_step.py ]; then
  "$py" ../shared/bench/reference_step.py --steps 5 --threads "$(nproc)"
fi
