#!/usr/bin/env bash
# Regenerates docs/results/rules.md and docs/results/rules_fig4_10.png (issue 4: thesis Fig. 4.10,
# time for 10,000 random single-cell integrals against requested precision per rule): builds
# bench/rules_bench, runs it on one thread (numbers per core), writes the JSON beside the report
# and plots with matplotlib.
#   scripts/results/rules.sh                   build dir build/
#   BUILD_DIR=build-x MIN_TIME=0.5 scripts/results/rules.sh
set -euo pipefail
# shellcheck source=scripts/results/common.sh
source "$(dirname "$0")/common.sh"
min_time="${MIN_TIME:-0.2}"
out=docs/results
mkdir -p "$out/rules"

need_matplotlib

build_targets rules_bench

json="$out/rules/rules_bench.json"
OMP_NUM_THREADS=1 "$build_dir/bin/rules_bench" --benchmark_min_time="$min_time" \
  --benchmark_out="$json.tmp" --benchmark_out_format=json >/dev/null
mv "$json.tmp" "$json"
/usr/bin/python3 scripts/results/rules_report.py "$json" "$out"
echo "wrote $out/rules.md and $out/rules_fig4_10.png"
