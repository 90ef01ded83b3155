#!/usr/bin/env bash
# Regenerates docs/results/rules.md and docs/results/rules_fig4_10.png (issue 4: thesis Fig. 4.10,
# time for 10,000 random single-cell integrals against requested precision per rule): builds
# bench/rules_bench, runs it on one thread (numbers per core), writes the JSON beside the report
# and plots with matplotlib.
#   scripts/results/rules.sh                   build dir build/
#   BUILD_DIR=build-x MIN_TIME=0.5 scripts/results/rules.sh
#   BASELINE=HEAD REPEATS=5 scripts/results/rules.sh
# BASELINE (a git revision) adds a same-run comparison: bench/rules_bench is compiled twice with
# the same compiler line, against that revision's render/ (read with `git archive`, the working
# tree untouched) and against the working tree's, and auto at 8 and 40 bits runs alternately
# REPEATS times in each; the report quotes medians and their ratio (a loaded machine moves single
# runs by ±15 %, both sides alike).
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
side=()
if [ -n "${BASELINE:-}" ]; then
  sources=(rules segment trilinear_line series_double polynomial interval util/error)
  for tree in baseline current; do
    mkdir -p "$work/$tree"
    if [ "$tree" = baseline ]; then
      git archive "$BASELINE" render | tar -x -C "$work/$tree"
    else
      cp -r render "$work/$tree/"
    fi
    files=()
    for f in "${sources[@]}"; do files+=("$work/$tree/render/$f.cpp"); done
    # The Release line (CMake -O3 -DNDEBUG, cmake/Echo4dOptions.cmake: no contraction, no fast math).
    g++ -O3 -DNDEBUG -ffp-contract=off -fno-fast-math -std=c++20 -I"$work/$tree" \
      -isystem /usr/include/eigen3 bench/rules_bench.cpp \
      "${files[@]}" -lbenchmark -lpthread -o "$work/$tree/rules_bench"
  done
  mkdir -p "$work/side"
  echo "$BASELINE ($(git rev-parse --short "$BASELINE"))" >"$work/side/baseline"
  for i in $(seq "${REPEATS:-5}"); do
    for tree in baseline current; do
      OMP_NUM_THREADS=1 "$work/$tree/rules_bench" --benchmark_filter='Fig4_10/auto/bits:(8|40)/' \
        --benchmark_format=json >"$work/side/$tree.$i.json" 2>/dev/null
    done
  done
  side=("$work/side")
fi
/usr/bin/python3 scripts/results/rules_report.py "$json" "$out" "${side[@]}"
echo "wrote $out/rules.md and $out/rules_fig4_10.png"
