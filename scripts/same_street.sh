#!/usr/bin/env bash
# Is the synthetic world as learnable as a street? The real-drive protocol on
# either world: train on the snippets (of configs/demo.yaml's length) of frames 0..99 of one drive
# (the synthetic world's held-out drive, seed 1000, or the real KITTI drive
# 0013 in ../shared/data), score its frames 100, 105, ..., 140 every 250 steps
# against the mean-depth map of frames 0, 5, ..., 95 (Eigen protocol).
#
#   scripts/same_street.sh OUT STEPS synth|real [train --set overrides...]
#
# The recipe is configs/demo.yaml (64 x 208) unless the overrides say
# otherwise; prints the learning curve (OUT/run/heldout.csv) and the
# mean-depth baseline. Needs a built tree (build/tools/sfmlearner).
set -euo pipefail
cd "$(dirname "$0")/.."
B=${SFM_BIN:-build/tools/sfmlearner}
out=${1:?usage: same_street.sh OUT STEPS synth|real [--set key=value ...]}
steps=${2:?steps}
world=${3:?synth or real}
shift 3
case "$world" in synth|real) ;; *) echo "same_street.sh: the world is synth or real, not '$world'" >&2; exit 1 ;; esac
if [ -e "$out" ]; then echo "same_street.sh: $out exists; give a new folder (one run per folder)" >&2; exit 1; fi
mkdir -p "$out"
case "$world" in
  synth)
    root=$out/world; drive=2011_09_26_drive_0090_sync; static=(--detect-static oxts)
    $B synth --layout kitti_raw --trajectory drive --speed 1.5 --frames 150 --seed 1000 --drive 90 \
      --moving-cars 3 --width 624 --height 188 --cameras 2 --out "$root" > "$out/synth.log" 2>&1 ;;
  real)
    root=../shared/data/kitti_raw; drive=2011_09_26_drive_0013_sync; static=()
    [ -d "$root/2011_09_26/$drive" ] || { echo "same_street.sh: $root/2011_09_26/$drive not found" >&2; exit 1; } ;;
esac
demo_data_key() { awk -v key="$1:" '/^data:/{d=1} d && $1 == key {print $2; exit}' configs/demo.yaml; }
height=$(demo_data_key height) width=$(demo_data_key width) seq_length=$(demo_data_key seq_length)
for a in "$@"; do  # a size given as an override prepares the snippets at that size
  case "$a" in data.height=*) height=${a#*=} ;; data.width=*) width=${a#*=} ;; data.seq_length=*) seq_length=${a#*=} ;; esac
done
$B prepare --input "$root" --output "$out/prep" --seq-length "$seq_length" --cameras 2 --height "$height" --width "$width" \
  "${static[@]}" > "$out/prep.log" 2>&1
for f in train val; do awk -v last=$((99 - (seq_length - 1) / 2)) '$2 + 0 <= last' "$out/prep/$f.txt" > "$out/t" && mv "$out/t" "$out/prep/$f.txt"; done
seq 100 5 140 | xargs -I{} printf "2011_09_26/$drive/image_02/data/%010d.png\n" {} > "$out/test.txt"
seq 0 5 95 | xargs -I{} printf "2011_09_26/$drive/image_02/data/%010d.png\n" {} > "$out/train.txt"
sets=()
for a in "$@"; do sets+=(--set "$a"); done
$B train --config configs/demo.yaml --set data.root="$out/prep" --set train.out_dir="$out/run" \
  --set train.steps="$steps" --set eval.every=250 --set eval.kitti_dir="$root" --set eval.test_files="$out/test.txt" \
  --set eval.train_files="$out/train.txt" "${sets[@]}" > "$out/train.log" 2>&1
echo "$(wc -l < "$out/prep/train.txt") training snippets; $(grep -m1 -o 'mean depth [0-9.]* / [0-9.]*' "$out/train.log") (abs_rel / a1)"
cat "$out/run/heldout.csv"
