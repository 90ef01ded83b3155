#!/usr/bin/env bash
# Regenerates docs/results/aeb.md and its PNGs (issue 5: thesis Figs. 5.24–5.26 on the three
# synthetic scenes): builds bench/aeb_bench, runs it on one thread (so Google Benchmark's CPU time
# is the CPU time of the whole image), then plots with matplotlib.
#   scripts/results/aeb.sh                 128×128 images, build dir build/
#   SIZE=64 BUILD_DIR=build-x scripts/results/aeb.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
build_dir="${BUILD_DIR:-build}"
size="${SIZE:-128}"
out=docs/results
mkdir -p "$out/aeb"

if ! /usr/bin/python3 -c "import matplotlib" 2>/dev/null; then
  echo "aeb.sh: installing python3-matplotlib" >&2
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends \
    python3-matplotlib >/dev/null
fi

if [ ! -d "$build_dir" ]; then
  cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release >/dev/null
fi
cmake --build "$build_dir" -j "$(nproc)" --target aeb_bench >/dev/null

json="$out/aeb/aeb_bench.json"
OMP_NUM_THREADS=1 "$build_dir/bin/aeb_bench" --size="$size" --figures="$out/aeb" \
  --benchmark_out="$json.tmp" --benchmark_out_format=json >/dev/null
mv "$json.tmp" "$json"
/usr/bin/python3 scripts/results/aeb_report.py "$json" "$out" "$size"
echo "wrote $out/aeb.md"
