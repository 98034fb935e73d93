#!/usr/bin/env bash
# The synthetic world's baselines without training anything: synthesises the
# demo's training drives and a held-out drive (the demo's sizes and seeds by
# default), then scores the mean-depth map of the training drives and a
# constant depth on the held-out drive with eval-depth (Eigen protocol).
#
#   scripts/world_baselines.sh OUT [TEST_SEED] [TRAIN_DRIVES]
#
# Prints eval-depth's table: "ours" is the constant depth, "train set mean" the
# mean-depth baseline. Needs a built tree (build/tools/sfmlearner) and
# /usr/bin/python3 with numpy (for the constant prediction).
set -euo pipefail
cd "$(dirname "$0")/.."
B=build/tools/sfmlearner
out=${1:?usage: world_baselines.sh OUT [TEST_SEED] [TRAIN_DRIVES]}
test_seed=${2:-1000}
drives=${3:-5}
rm -rf "$out"
mkdir -p "$out"
for d in $(seq 1 "$drives"); do
  $B synth --out "$out/w" --trajectory drive --speed 1.5 --frames 150 --width 624 --height 188 --seed "$d" \
    --moving-cars 3 --cameras 2 --drive "$d" > /dev/null
  for f in $(seq 0 5 149); do printf "2011_09_26/2011_09_26_drive_%04d_sync/image_02/data/%010d.png\n" "$d" "$f"; done
done > "$out/train.txt"
$B synth --out "$out/w" --trajectory drive --speed 1.5 --frames 150 --width 624 --height 188 --seed "$test_seed" \
  --moving-cars 3 --cameras 2 --drive 90 > /dev/null
for f in $(seq 2 5 147); do printf "2011_09_26/2011_09_26_drive_0090_sync/image_02/data/%010d.png\n" "$f"; done > "$out/test.txt"
/usr/bin/python3 -c "import numpy as np; n = sum(1 for _ in open('$out/test.txt')); np.save('$out/constant.npy', np.full((n, 64, 208), 10.0, np.float32))"
$B eval-depth --kitti-dir "$out/w" --test-files "$out/test.txt" --train-files "$out/train.txt" \
  --predictions "$out/constant.npy" --name "constant depth" 2>&1 | tail -4
