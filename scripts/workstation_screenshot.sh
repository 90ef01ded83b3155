#!/usr/bin/env bash
# Refreshes docs/workstation.png (shown in the README): the window on the bundled sample study,
# 2x2 panels once all are final: certified cylcp (the reference) and splat above, below them
# cylcp's certified width and splat's |splat - cylcp|, as error views in grey levels; the heart
# cut open by the plane z = 0 through the probe axis (the half nearer the eye removed: the
# Cut-away tab shows); the EKG strip under the timeline. Run it when the UI changes.
#   scripts/workstation_screenshot.sh [OUT.png]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/workstation.png}"
scripts/build.sh release
xvfb-run -a -s "-screen 0 1600x1100x24" build/bin/echo4d-workstation sample_data/study \
  --methods cylcp,splat,cylcp,splat --layout 2x2 --size 256x256 --phase 3 --clip 0,0,1,0 \
  --error-view 3,4 --reference 1 --screenshot "$out"
