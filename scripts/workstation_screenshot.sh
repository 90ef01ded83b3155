#!/usr/bin/env bash
# Refreshes docs/workstation.png (shown in the README): the window on the bundled sample study
# with two panels, certified cylcp beside splat, once both are final, the heart cut open by the
# plane z = 0 through the probe axis (the half nearer the eye removed: the Cut-away tab shows).
# Run it when the UI changes.
#   scripts/workstation_screenshot.sh [OUT.png]
set -euo pipefail
cd "$(dirname "$0")/.."
out="${1:-docs/workstation.png}"
scripts/build.sh release
xvfb-run -a -s "-screen 0 1600x1000x24" build/bin/echo4d-workstation sample_data/study \
  --methods cylcp,splat --size 384x384 --phase 3 --clip 0,0,1,0 --screenshot "$out"
