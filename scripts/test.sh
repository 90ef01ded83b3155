#!/usr/bin/env bash
# Builds echo4d with scripts/build.sh (its presets turn -Werror on; Debian packages installed if
# missing) and runs CTest under Xvfb (VTK renders through X11): every test on the Release build,
# then, on an ASan+UBSan build, every test but those labelled `slow` (tests/CMakeLists.txt names
# them; CI runs them in the Release pass).
#   scripts/test.sh                      both builds
# Then the reproducible fuzzing run of every fuzz target (`scripts/fuzz.sh --ci`,
# docs/fuzzing.md): a fixed number of inputs from a fixed seed, the same on every machine.
#   ECHO4D_SKIP_ASAN=1 scripts/test.sh   release only (quick local loop)
#   ECHO4D_SKIP_FUZZ=1 scripts/test.sh   without the fuzzing run
set -euo pipefail
cd "$(dirname "$0")/.."

scripts/build.sh release
echo "== ctest (release)"
xvfb-run -a ctest --preset release -j "$(nproc)"

if [ "${ECHO4D_SKIP_ASAN:-0}" != "1" ]; then
  scripts/build.sh asan
  echo "== ctest (ASan + UBSan)"
  # Leak detection is off: Qt and VTK keep one-time singletons alive at exit, which LSan reports.
  ASAN_OPTIONS=detect_leaks=0:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
    xvfb-run -a ctest --preset asan -j "$(nproc)" -LE slow
fi

if [ "${ECHO4D_SKIP_FUZZ:-0}" != "1" ]; then
  echo "== fuzz (libFuzzer, fixed inputs per target)"
  scripts/fuzz.sh --ci
fi
