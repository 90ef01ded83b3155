#!/usr/bin/env bash
# Regenerates docs/results/aeb.md and its PNGs (issue 5: thesis Figs. 5.24–5.26 on the three
# synthetic scenes): builds bench/aeb_bench, runs it on one thread (so Google Benchmark's CPU time
# is the CPU time of the whole image), then plots with matplotlib.
#   scripts/results/aeb.sh                 128×128 images, build dir build/
#   SIZE=64 BUILD_DIR=build-x scripts/results/aeb.sh
set -euo pipefail
# shellcheck source=scripts/results/common.sh
source "$(dirname "$0")/common.sh"
size="${SIZE:-128}"
out=docs/results
mkdir -p "$out/aeb"

need_matplotlib

build_targets aeb_bench

json="$out/aeb/aeb_bench.json"
OMP_NUM_THREADS=1 "$build_dir/bin/aeb_bench" --size="$size" --figures="$out/aeb" \
  --benchmark_out="$json.tmp" --benchmark_out_format=json >/dev/null
mv "$json.tmp" "$json"
/usr/bin/python3 scripts/results/aeb_report.py "$json" "$out" "$size"
echo "wrote $out/aeb.md"
