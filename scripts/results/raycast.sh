#!/usr/bin/env bash
# Regenerates docs/results/raycast.md and docs/results/raycast/*.png|json (issue 4's ray-casting
# evidence: thesis Fig. 4.13, convergence orders, speed against error incl. VTK's
# vtkFixedPointVolumeRayCastMapper): builds bench/raycast_bench, runs its modes (the VTK ones
# under xvfb-run, VTK renders through X11), records the machine, and writes the report and
# plots with matplotlib.
#   scripts/results/raycast.sh                       build dir build/, 256³ at 512×512
#   BUILD_DIR=build-x SPEED_N=128 SPEED_W=256 scripts/results/raycast.sh
set -euo pipefail
# shellcheck source=scripts/results/common.sh
source "$(dirname "$0")/common.sh"
speed_n="${SPEED_N:-256}"
speed_w="${SPEED_W:-512}"
out=docs/results
data="$out/raycast"
mkdir -p "$data"

need_matplotlib

build_targets raycast_bench
bench="$build_dir/bin/raycast_bench"

load_before="$(cut -d' ' -f1-3 /proc/loadavg)"
"$bench" fig4_13 "$data"
"$bench" convergence "$data"
xvfb-run -a "$bench" vtk_check "$data"
xvfb-run -a "$bench" speed "$data" "$speed_n" "$speed_w" shaded
xvfb-run -a "$bench" speed "$data" "$speed_n" "$speed_w" albedo
# The albedo verdict's pairs again, VTK and pc_cutoff alternating in one process (5 rounds,
# medians): best-of-two times of separate runs on this shared machine can tie by noise alone.
rm -f "$data/pc_vs_vtk.jsonl"
xvfb-run -a "$bench" pc_vs_vtk "$data" "$speed_n" "$speed_w" albedo 5
# The cp/pc target ratio again, on one thread (with two, this shared machine's other jobs make
# the threads wait unevenly) and three times per variant: the report quotes the medians.
rm -f "$data/cp_ratio.jsonl"
for run in 1 2 3; do
  for variant in shaded albedo; do
    OMP_NUM_THREADS=1 "$bench" cp_ratio "$data" "$speed_n" "$speed_w" "$variant" >/dev/null
  done
done
# And on all threads, as the speed table runs, for the spread of that table's single ratio.
for run in 1 2 3; do
  for variant in shaded albedo; do
    "$bench" cp_ratio "$data" "$speed_n" "$speed_w" "$variant" >/dev/null
  done
done
load_after="$(cut -d' ' -f1-3 /proc/loadavg)"

cpu="$(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
mhz="$(grep -m1 'cpu MHz' /proc/cpuinfo | cut -d: -f2- | sed 's/^ *//')"
/usr/bin/python3 - "$data/machine.json" "$(nproc)" "$cpu" "$mhz" "$load_before" "$load_after" <<'PY'
import json, os, sys
path, nproc, cpu, mhz, before, after = sys.argv[1:]
tmp = path + ".tmp"
with open(tmp, "w") as f:
    json.dump({"nproc": int(nproc), "cpu": cpu, "mhz": mhz, "load_before": before,
               "load_after": after}, f, indent=2)
os.replace(tmp, path)
PY
/usr/bin/python3 scripts/results/raycast_report.py "$data" "$out/raycast.md"
echo "wrote $out/raycast.md and $data/"
