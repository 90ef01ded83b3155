#!/usr/bin/env bash
# On a fresh machine: installs the Debian packages if missing, builds (Release, build/), and runs
# the main job on the bundled sample study: `echo4d demo`, writing into out/demo/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/build.sh release
build/bin/echo4d demo --study sample_data/study --out out/demo "$@"
