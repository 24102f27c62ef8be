#!/usr/bin/env bash
# The sanitizer and fuzzing check of issue 12 (docs/fuzzing.md). Exits non-zero on any finding.
#  1. build-sanitize/: clang, -DVPRFILTER_SANITIZE=address,undefined -DVPRFILTER_FUZZ=ON, the
#     whole test suite under AddressSanitizer + UndefinedBehaviorSanitizer (+ LeakSanitizer);
#  2. every fuzz target for --fuzz-seconds (default 60) from its corpora, with libFuzzer's
#     malloc limit (a single allocation over 1 GiB is a finding: sizes are checked first);
#  3. build-tsan/: -DVPRFILTER_SANITIZE=thread, the concurrency tests (ctest -L concurrency).
#
#   scripts/check_sanitizers.sh [--fuzz-seconds N] [--only build|tests|fuzz|tsan]... [--jobs N]
#
# Findings are left in build-sanitize/fuzz_artifacts/ (the crashing inputs) and in the logs under
# build-sanitize/sanitizer_logs/.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
fuzz_seconds=60
jobs=${VPRFILTER_JOBS:-2}
only=()
while [ $# -gt 0 ]; do
  case "$1" in
    --fuzz-seconds) fuzz_seconds="$2"; shift 2 ;;
    --jobs) jobs="$2"; shift 2 ;;
    --only) only+=("$2"); shift 2 ;;
    *) echo "check_sanitizers.sh: unknown argument '$1'" >&2; exit 2 ;;
  esac
done
want() { [ ${#only[@]} -eq 0 ] || [[ " ${only[*]} " == *" $1 "* ]]; }

"$root/scripts/setup.sh" --sanitizers
asan_build=$root/build-sanitize
tsan_build=$root/build-tsan
logs=$asan_build/sanitizer_logs
# Debian's oneDNN runs on gcc's OpenMP runtime: clang's objects use the same one (two OpenMP
# runtimes in one process would each start their own threads).
gomp=$(gcc -print-file-name=libgomp.so)
launcher=()
if command -v ccache >/dev/null; then launcher=(-DCMAKE_CXX_COMPILER_LAUNCHER=ccache); fi
configure() {  # <build dir> <sanitizers> [extra cmake args]
  local dir=$1 sanitizers=$2
  shift 2
  CC=clang CXX=clang++ cmake "${launcher[@]+"${launcher[@]}"}" -S "$root" -B "$dir" -DCMAKE_BUILD_TYPE=RelWithDebInfo \
    -DVPRFILTER_SANITIZE="$sanitizers" -DVPRFILTER_BUILD_BENCH=OFF \
    -DOpenMP_C_FLAGS=-fopenmp=libgomp -DOpenMP_CXX_FLAGS=-fopenmp=libgomp \
    -DOpenMP_C_LIB_NAMES=gomp -DOpenMP_CXX_LIB_NAMES=gomp -DOpenMP_gomp_LIBRARY="$gomp" \
    "$@" >/dev/null
}

export ASAN_OPTIONS="halt_on_error=1:abort_on_error=1:detect_leaks=1:strict_string_checks=1:detect_stack_use_after_return=1"
export UBSAN_OPTIONS="halt_on_error=1:print_stacktrace=1"
export LSAN_OPTIONS="suppressions=$root/tests/sanitizers/lsan.supp:print_suppressions=0"
export ASAN_SYMBOLIZER_PATH=${ASAN_SYMBOLIZER_PATH:-$(command -v llvm-symbolizer || true)}

if want build || want tests || want fuzz; then
  configure "$asan_build" address,undefined -DVPRFILTER_FUZZ=ON
  if want build || want tests; then
    cmake --build "$asan_build" -j "$jobs"
  else  # fuzzing alone needs only the fuzz targets
    cmake --build "$asan_build" -j "$jobs" --target fuzz_make_seeds \
      $(sed -n 's/^\([a-z_]*\) .*/fuzz_\1/p' "$asan_build/fuzz_corpora.txt")
  fi
fi
mkdir -p "$logs"

if want tests; then
  echo "check_sanitizers: the test suite under address,undefined"
  # (pipefail: a pipeline fails when ctest does)
  if ! ctest --test-dir "$asan_build" -j "$jobs" --output-on-failure -E '^MpiCli\.' 2>&1 |
      tee "$logs/ctest.log"; then
    echo "check_sanitizers: tests failed (see $logs/ctest.log)" >&2
    exit 1
  fi
  # Open MPI's plugins keep state they never free and are unloaded at exit, so LeakSanitizer can
  # neither name nor suppress those allocations: the MPI tests run with every other check on.
  if ! ASAN_OPTIONS=${ASAN_OPTIONS/detect_leaks=1/detect_leaks=0} \
      ctest --test-dir "$asan_build" -j "$jobs" --output-on-failure -R '^MpiCli\.' 2>&1 |
      tee "$logs/ctest_mpi.log"; then
    echo "check_sanitizers: MPI tests failed (see $logs/ctest_mpi.log)" >&2
    exit 1
  fi
fi

if want fuzz; then
  "$asan_build/tests/fuzz/fuzz_make_seeds" "$asan_build/fuzz_seeds" $(cut -d' ' -f1 "$asan_build/fuzz_corpora.txt")
  mkdir -p "$asan_build/fuzz_artifacts"
  status=0
  while read -r name corpora; do
    work=$asan_build/fuzz_corpus/$name  # grows with what the fuzzer finds; kept between runs
    mkdir -p "$work"
    echo "check_sanitizers: fuzz_$name for ${fuzz_seconds} s"
    # One thread of OpenMP: the inputs are tiny, and a fuzzer's single process is what libFuzzer
    # measures coverage in.
    if ! OMP_NUM_THREADS=1 "$asan_build/tests/fuzz/fuzz_$name" -max_total_time="$fuzz_seconds" \
        -malloc_limit_mb=1024 -rss_limit_mb=3072 -timeout=30 -print_final_stats=1 \
        -artifact_prefix="$asan_build/fuzz_artifacts/$name-" "$work" $corpora \
        >"$logs/fuzz_$name.log" 2>&1; then
      echo "check_sanitizers: fuzz_$name found something (see $logs/fuzz_$name.log)" >&2
      tail -40 "$logs/fuzz_$name.log" >&2
      status=1
    fi
    grep -h "stat::number_of_executed_units\|stat::peak_rss_mb" "$logs/fuzz_$name.log" | sed "s/^/  /" || true
  done <"$asan_build/fuzz_corpora.txt"
  [ $status -eq 0 ] || exit 1
fi

if want tsan; then
  configure "$tsan_build" thread
  # Only what the concurrency tests need: a whole second suite would not fit the time.
  cmake --build "$tsan_build" -j "$jobs" --target concurrency_test
  export TSAN_OPTIONS="halt_on_error=1:second_deadlock_stack=1:suppressions=$root/tests/sanitizers/tsan.supp"
  if ! ctest --test-dir "$tsan_build" -L concurrency --output-on-failure -j 1 2>&1 |
      tee "$logs/tsan.log"; then
    echo "check_sanitizers: ThreadSanitizer tests failed (see $logs/tsan.log)" >&2
    exit 1
  fi
fi
echo "check_sanitizers: no finding"
