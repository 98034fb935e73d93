#!/usr/bin/env bash
# The checking build: every target compiled by clang with AddressSanitizer and
# UndefinedBehaviorSanitizer (any finding is fatal) into ./build-asan, the unit
# tests run there once, then each libFuzzer target (tests/fuzz) for a bounded
# time from its seed corpus. Run after scripts/setup.sh (which installs clang
# and libFuzzer).
#
#   bash scripts/sanitize.sh                 # build + unit tests + 30 s per fuzz target
#   SFM_FUZZ_SECONDS=300 bash scripts/sanitize.sh fuzz    # only the fuzzers, longer
#   bash scripts/sanitize.sh build|test|fuzz # one stage
set -euo pipefail
cd "$(dirname "$0")/.."
stage=${1:-all}
fuzz_seconds=${SFM_FUZZ_SECONDS:-30}
B=build-asan
# LeakSanitizer stays on (LibTorch's and OpenCV's process-lifetime registries
# are reachable at exit, so not reported). Halting on the first report keeps
# the output to the one that matters.
export ASAN_OPTIONS=${ASAN_OPTIONS:-halt_on_error=1:detect_stack_use_after_return=0:strict_string_checks=1}
export UBSAN_OPTIONS=${UBSAN_OPTIONS:-print_stacktrace=1:halt_on_error=1}
# Leaks inside third-party libraries (each explained in the file).
export LSAN_OPTIONS=${LSAN_OPTIONS:-suppressions=$PWD/tests/sanitizer/lsan.supp:print_suppressions=0}

t0=$(date +%s)
if [[ $stage == all || $stage == build ]]; then
  cmake -S . -B "$B" -G Ninja -DCMAKE_BUILD_TYPE=Sanitize \
    -DCMAKE_C_COMPILER=clang -DCMAKE_CXX_COMPILER=clang++ \
    -DCMAKE_CXX_FLAGS_SANITIZE="-O1 -gline-tables-only" \
    -DSFM_SANITIZE=address,undefined -DSFM_FUZZ=ON >/dev/null
  cmake --build "$B" -j "$(nproc)"
  echo "sanitize: build took $(( $(date +%s) - t0 )) s"
fi

t1=$(date +%s)
if [[ $stage == all || $stage == test ]]; then
  # Every test but nine long runs that only repeat, for minutes under the
  # sanitizers, code the rest already exercises: the two demos end to end
  # (the second's three short demos took 878 s here), the demo's world with
  # standing cars and its runs as two ranks (932 s and 963 s here, against a
  # 1200 s limit; the ranks' start is `launch`'s, sanitized in Distributed),
  # the demo killed under its other rank (its tiny demo is past the test's
  # wait for the first steps under the sanitizers), the demo's learning
  # check, the 250-step learning check, the GPU script's two tiny CPU runs
  # (298 s) and the install + consumer build (whose project is not built
  # with the sanitizers).
  ctest --test-dir "$B" --output-on-failure -j "$(nproc)" --timeout 1200 \
    -E '^(DemoCli\.ShortDemoRunsEndToEndAndReusesItsData|DemoCli\.EachRunTrainsOnSnippetsOfItsOwnLengthPreparedOnce|DemoCli\.WaitingCarsChangeTheTrainingDrivesAlone|DemoCli\.RanksSplitEachRunsBatchAndThreads|DemoCli\.ItsOtherRankEndsWithTheDemo|DemoLearning\..*|TrainCli\.PhotometricLossFallsWithinAFewHundredSteps|GpuTrainScript\..*|Install\.AConsumerProjectFindsLinksAndRuns)$'
  echo "sanitize: unit tests took $(( $(date +%s) - t1 )) s"
fi

t2=$(date +%s)
if [[ $stage == all || $stage == fuzz ]]; then
  work=$(mktemp -d)
  trap 'rm -rf "$work"' EXIT
  for exe in "$B"/tests/fuzz_*; do
    name=${exe##*/fuzz_}
    # The fuzz binaries only: not the regression test (nor CMake's files beside it).
    [[ -f $exe && -x $exe && $name != regression* ]] || continue
    # A scratch copy of the seeds: new interesting inputs go there, not into the repo.
    mkdir -p "$work/$name"
    cp tests/fuzz/corpus/"$name"/* "$work/$name"/
    regressions=tests/fuzz/regressions/$name
    [[ -d $regressions ]] && cp "$regressions"/* "$work/$name"/ 2>/dev/null || true
    echo "sanitize: fuzz $name for ${fuzz_seconds} s"
    if ! (cd "$work" && "$OLDPWD/$exe" -max_total_time="$fuzz_seconds" -max_len=4096 -timeout=10 \
          -rss_limit_mb=4096 -print_final_stats=1 "$name" 2>"$work/$name.log"); then
      tail -n 60 "$work/$name.log"
      echo "sanitize: fuzz target $name failed; the input is under $work (crash-*), kept: copy it to $regressions/" >&2
      trap - EXIT
      exit 1
    fi
    grep -E '^stat::number_of_executed_units|^Done' "$work/$name.log" | tr '\n' ' '; echo
  done
  echo "sanitize: fuzzing took $(( $(date +%s) - t2 )) s"
fi
echo "sanitize: finished in $(( $(date +%s) - t0 )) s"
