#!/usr/bin/env bash
# On a fresh machine: installs the Debian packages if missing, builds (Release, build/), then
#   - with a display (DISPLAY or WAYLAND_DISPLAY set): opens the workstation window on the bundled
#     sample study (build/bin/echo4d-workstation; further arguments go to it);
#   - without one, or with --demo: runs the headless main job, `echo4d demo` on the sample study,
#     writing into out/demo/ (further arguments go to it).
# It says which it did.
set -euo pipefail
cd "$(dirname "$0")/.."
demo=0
if [ "${1:-}" = "--demo" ]; then
  demo=1
  shift
fi
scripts/build.sh release
if [ $demo -eq 0 ] && { [ -n "${DISPLAY:-}" ] || [ -n "${WAYLAND_DISPLAY:-}" ]; }; then
  echo "run.sh: a display is available: opening the workstation on sample_data/study" \
       "(scripts/run.sh --demo runs the headless demo instead)" >&2
  exec build/bin/echo4d-workstation "$@"
fi
if [ $demo -eq 0 ]; then
  echo "run.sh: no display (DISPLAY and WAYLAND_DISPLAY unset): running the headless demo" >&2
else
  echo "run.sh: --demo: running the headless demo" >&2
fi
exec build/bin/echo4d demo --study sample_data/study --out out/demo "$@"
