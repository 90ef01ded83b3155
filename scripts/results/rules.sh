#!/usr/bin/env bash
# Regenerates docs/results/rules.md and docs/results/rules_fig4_10.png (issue 4: thesis Fig. 4.10,
# time for 10,000 random single-cell integrals against requested precision per rule): builds
# bench/rules_bench, runs it on one thread (numbers per core), writes the JSON beside the report
# and plots with matplotlib.
#   scripts/results/rules.sh                   build dir build/
#   BUILD_DIR=build-x MIN_TIME=0.5 scripts/results/rules.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
build_dir="${BUILD_DIR:-build}"
min_time="${MIN_TIME:-0.2}"
out=docs/results
mkdir -p "$out/rules"

if ! /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  echo "rules.sh: installing python3-matplotlib" >&2
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends \
    python3-matplotlib >/dev/null
fi

if [ ! -d "$build_dir" ]; then
  cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
cmake --build "$build_dir" -j "$(nproc)" --target rules_bench >/dev/null

json="$out/rules/rules_bench.json"
OMP_NUM_THREADS=1 "$build_dir/bin/rules_bench" --benchmark_min_time="$min_time" \
  --benchmark_out="$json.tmp" --benchmark_out_format=json >/dev/null
mv "$json.tmp" "$json"
/usr/bin/python3 scripts/results/rules_report.py "$json" "$out"
echo "wrote $out/rules.md and $out/rules_fig4_10.png"
