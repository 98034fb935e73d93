#!/usr/bin/env bash
# Assembles docs/BAD_INPUT.md from the rows the bad-input tests write:
#   SFM_BAD_INPUT_TABLE=/tmp/bad ctest --test-dir build -R BadInput
#   bash scripts/bad_input_table.sh /tmp/bad > docs/BAD_INPUT.md
set -euo pipefail
dir=${1:?usage: bad_input_table.sh DIR}
cat <<'HEAD'
# Bad input: every case tried and the message it gets

Each row is a test through the command line (`tests/tools/bad_input_test.cc`,
`ctest -R BadInput`): one file of a small valid world is spoilt, the command is
run, and it must exit with code 1 and a one-line `error: ...` that names the
file (or the config key) and what was expected; never a crash, an abort or an
uncaught exception. The messages below are the ones the tests got
(`<dir>` is the test's scratch folder).

| reader | case | command | message |
|---|---|---|---|
HEAD
for g in images calibration oxts_lidar poses_times cam_split configs checkpoints_models arrays_mat_video; do
  cat "$dir/$g.md"
done
