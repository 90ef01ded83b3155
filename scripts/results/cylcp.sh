#!/usr/bin/env bash
# Regenerates the measurements behind docs/results/cylcp.md (issue 6, certified integration on
# the native cylindrical grid): bench/cyl_bench with cylcp's Taylor-model method (pcb:0) beside
# the first-order PCB baseline (pcb:1) on the 64×128×124 shell phase at SIZE², and the
# thesis-scale 256×512×124 phase at THESIS_SIZE² (default 256; 0 skips it). Wall time on
# OMP_NUM_THREADS=2 (this machine's cores) and process CPU time, as Google Benchmark JSON in
# docs/results/cylcp/. The text of cylcp.md quotes these numbers (with the machine load);
# the baseline takes minutes (SKIP_PCB=1 leaves it out).
#   scripts/results/cylcp.sh
#   SIZE=64 THESIS_SIZE=128 BUILD_DIR=build-x scripts/results/cylcp.sh
set -euo pipefail
# shellcheck source=scripts/results/common.sh
source "$(dirname "$0")/common.sh"
size="${SIZE:-128}"
thesis_size="${THESIS_SIZE:-256}"
out=docs/results/cylcp
mkdir -p "$out"

build_targets cyl_bench

uptime | tee "$out/load.txt"
filter='BM_CylCp/pcb:0'
[ "${SKIP_PCB:-0}" = 1 ] || filter='BM_CylCp/'
OMP_NUM_THREADS=2 "$build_dir/bin/cyl_bench" --size="$size" --benchmark_filter="$filter" \
  --benchmark_out="$out/cylcp_${size}.json" --benchmark_out_format=json
if [ "$thesis_size" -gt 0 ]; then
  OMP_NUM_THREADS=2 "$build_dir/bin/cyl_bench" --thesis-size="$thesis_size" \
    --benchmark_filter='Thesis' \
    --benchmark_out="$out/cylcp_thesis_${thesis_size}.json" --benchmark_out_format=json
fi
uptime | tee -a "$out/load.txt"
echo "wrote $out/"
