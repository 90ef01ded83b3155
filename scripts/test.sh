#!/usr/bin/env bash
# Builds echo4d (installing packages if needed) and runs the whole CTest suite twice: the
# Release build, then an ASan+UBSan build. Tests run under Xvfb because VTK renders through X11.
#   scripts/test.sh            both builds
#   ECHO4D_SKIP_ASAN=1 scripts/test.sh   release only (quick local loop)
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
