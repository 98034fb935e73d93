#!/bin/bash
# The GPU recipe (issue: evidence at length): build, synthesise a large world
# with every core, train configs/gpu.yaml (full-width networks, 128 x 416,
# 3-frame, batch 4; then batch 16 at twice the rate) within a time budget,
# score each on the demo's held-out drive and sequence, and print the
# learning curves.
#
#   bash scripts/gpu_train.sh [--device cuda|cpu] [--minutes M] [--drives N] [--out DIR]
#                             [--sfmlearner BINARY] [--tiny]
#
# --minutes is the training time of both runs together (default 6, so that
# with the build and the world the script ends within 10 minutes on a GPU).
# --device cuda builds build-gpu/ against the CUDA LibTorch that the
# machine's PyTorch ships (as scripts/gpu_check.sh does); the rest of the
# stack (OpenCV, yaml-cpp, spdlog, CLI11, Eigen, nlohmann-json) must be
# found by CMake there (SFM_DEPS_PREFIX adds a prefix to search, e.g. Debian
# packages unpacked with dpkg -x). --device cpu uses build/ (or
# --sfmlearner). --tiny: a world and sizes small enough for the test suite.
set -euo pipefail
device=cuda minutes=6 drives=20 out=gpu_out bin="" tiny=0
while [ $# -gt 0 ]; do
  case "$1" in
    --device) device=$2; shift 2 ;;
    --minutes) minutes=$2; shift 2 ;;
    --drives) drives=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    --sfmlearner) bin=$2; shift 2 ;;
    --tiny) tiny=1; shift ;;
    *) echo "gpu_train.sh: unknown argument '$1' (see the header of $0)" >&2; exit 2 ;;
  esac
done
case "$device" in cuda|cpu) ;; *) echo "gpu_train.sh: --device must be cuda or cpu, got '$device'" >&2; exit 2 ;; esac
cores=$(nproc)
t_start=$(date +%s)

if [ -z "$bin" ]; then
  if [ "$device" = cuda ]; then
    py=${PYTHON:-python3}
    prefix=$("$py" -c 'import torch; print(torch.utils.cmake_prefix_path)')
    "$py" -c 'import torch; assert torch.cuda.is_available(), "no CUDA device"; print("torch", torch.__version__,
      "cuda", torch.version.cuda, "device", torch.cuda.get_device_name(0))'
    cmake -S . -B build-gpu -G Ninja -DCMAKE_BUILD_TYPE=Release \
      -DCMAKE_PREFIX_PATH="$prefix${SFM_DEPS_PREFIX:+;$SFM_DEPS_PREFIX}" -DSFM_BUILD_TESTS=OFF
    cmake --build build-gpu -j "$cores" --target sfmlearner_cli
    bin=build-gpu/tools/sfmlearner
  else
    [ -x build/tools/sfmlearner ] || { cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release &&
                                        cmake --build build -j "$cores" --target sfmlearner_cli; }
    bin=build/tools/sfmlearner
  fi
fi
echo "build and set-up: $(( $(date +%s) - t_start )) s"

world=(--train-drives "$drives")
sizes=()
if [ "$tiny" = 1 ]; then
  world=(--train-drives 1 --frames 24 --test-frames 24 --odometry-frames 24 --image-width 208 --image-height 64)
  sizes=(--set data.height=32 --set data.width=104 --set model.width_mult=0.125 --set data.num_workers=0
         --set train.log_every=5 --set train.checkpoint_every=10 --set eval.every=10 --set train.steps=20)
fi
# Half the budget each; the held-out curve every 250 steps (every 10 with --tiny).
budget=$(awk -v m="$minutes" 'BEGIN { printf "%.3f", m * 30 }')
run() {  # NAME BATCH LR
  "$bin" --threads "$cores" demo --config configs/gpu.yaml --pose-config none --out "$out" "${world[@]}" \
    --set train.device="$device" --set train.max_seconds="$budget" --set optim.batch_size="$2" --set optim.lr="$3" \
    "${sizes[@]}"
  rm -rf "${out:?}/run_$1"
  cp -r "$out/run" "$out/run_$1"
  cp "$out/results.md" "$out/run_$1/results.md"
}
run b4 4 2e-4
run b16 16 4e-4
for r in b4 b16; do
  echo "== $r: held-out curve ($out/run_$r/heldout.csv: step, abs_rel, ..., ate, ...)"
  awk -F, '{ printf "%8s %10s %8s %10s %12s\n", $1, $2, $6, $9, $12 }' "$out/run_$r/heldout.csv"
done
echo "baselines: $(cat "$out/run_b16/heldout_baselines.json" | tr -d '\n ')"
echo "gpu_train.sh: $(( $(date +%s) - t_start )) s in all on $device"
