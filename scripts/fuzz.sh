#!/usr/bin/env bash
# Fuzzes echo4d's loaders and JSON Lines commands with libFuzzer (docs/fuzzing.md).
#   scripts/fuzz.sh [SECONDS] [TARGET...]   run each target (default: all) for SECONDS (default
#                                           60), two at a time on a 2-core machine
#   scripts/fuzz.sh --ci [TARGET...]        the reproducible run scripts/test.sh (hence CI) makes:
#                                           a fixed number of inputs per target from a fixed
#                                           random seed and the committed corpus only, so a run
#                                           that passes here passes on a clean clone
#   scripts/fuzz.sh --seeds                 regenerate the seed corpora tests/data/fuzz/*/seed-*
#                                           (with the Release build's make_fuzz_seeds)
# Builds the `fuzz` preset (clang, ASan + UBSan, build-fuzz/). Each target starts from its
# committed corpus tests/data/fuzz/TARGET/ plus what earlier runs on this machine found
# (build-fuzz/corpus/TARGET/). Exit status 1 if any target found a crash, a hang (an input over
# ECHO4D_FUZZ_TIMEOUT seconds, default 20) or a memory bomb (over 2 GiB resident); the input is
# saved under build-fuzz/artifacts/TARGET/ and the message says how to keep it as a regression
# input.
set -euo pipefail
cd "$(dirname "$0")/.."

targets_all=(nrrd_fields nrrd_coverage vti manifest probe ekg study integrate ray)

if [ "${1:-}" = "--seeds" ]; then
  scripts/build.sh release >/dev/null
  rm -rf tests/data/fuzz.new
  build/bin/make_fuzz_seeds tests/data/fuzz.new
  for t in "${targets_all[@]}"; do
    mkdir -p "tests/data/fuzz/$t"
    rm -f "tests/data/fuzz/$t"/seed-*
    mv "tests/data/fuzz.new/$t"/seed-* "tests/data/fuzz/$t/"
  done
  rm -rf tests/data/fuzz.new
  echo "fuzz.sh: seeds written under tests/data/fuzz/ (commit them)"
  exit 0
fi

# The --ci run: inputs per target, about 20 s each on an idle 2-core machine. Fixed counts and
# one random seed (not a time limit) make the run the same on every machine: a time-limited run
# explores differently each time, and one that happened to find something in CI blocked a
# landing with an input nobody could replay (the artifact stayed in CI's clone).
declare -A ci_runs=([nrrd_fields]=60000 [nrrd_coverage]=60000 [vti]=15000 [manifest]=60000
  [probe]=80000 [ekg]=80000 [study]=80000 [integrate]=300 [ray]=1800)
ci=0
if [ "${1:-}" = "--ci" ]; then
  ci=1
  shift
  seconds=0
else
  seconds="${1:-60}"
  shift || true
fi
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=("${targets_all[@]}")
case "$seconds" in '' | *[!0-9]*) echo "fuzz.sh: SECONDS must be a whole number, got '$seconds'" >&2; exit 2 ;; esac
for t in "${targets[@]}"; do
  [[ " ${targets_all[*]} " == *" $t "* ]] || { echo "fuzz.sh: unknown target '$t' (${targets_all[*]})" >&2; exit 2; }
done

scripts/build.sh fuzz
timeout_s="${ECHO4D_FUZZ_TIMEOUT:-20}"
# A volume a fuzzed header claims within the default budget (half the physical memory) would be
# a legitimate allocation yet trip libFuzzer's 2 GiB RSS limit: fuzz with a 256 MiB budget.
export ECHO4D_VOLUME_BUDGET="${ECHO4D_VOLUME_BUDGET:-268435456}"
export ECHO4D_NO_PROGRESS=1
export ASAN_OPTIONS="detect_leaks=0:abort_on_error=1${ASAN_OPTIONS:+:$ASAN_OPTIONS}"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1${UBSAN_OPTIONS:+:$UBSAN_OPTIONS}"

run_target() {
  local t="$1" corpus="build-fuzz/corpus/$1" artifacts="build-fuzz/artifacts/$1/" budget
  if [ "$ci" = 1 ]; then
    # Nothing from earlier runs on this machine: the committed corpus alone.
    corpus="build-fuzz/ci-corpus/$t"
    rm -rf "$corpus"
    budget=(-runs="${ci_runs[$t]}" -seed=1)
  else
    budget=(-max_total_time="$seconds")
  fi
  mkdir -p "$corpus" "$artifacts"
  local started=$SECONDS
  # The working corpus first (new inputs are written there), the committed one read-only after.
  if build-fuzz/bin/fuzz_"$t" "${budget[@]}" -timeout="$timeout_s" \
      -rss_limit_mb=2048 -print_final_stats=1 -artifact_prefix="$artifacts" \
      "$corpus" "tests/data/fuzz/$t" >"build-fuzz/fuzz_$t.log" 2>&1; then
    echo "fuzz.sh: $t: $(grep -m1 -o 'stat::number_of_executed_units: *[0-9]*' "build-fuzz/fuzz_$t.log" | grep -o '[0-9]*$') inputs in $((SECONDS - started)) s, nothing found"
  else
    echo "fuzz.sh: $t FOUND A PROBLEM (log: build-fuzz/fuzz_$t.log):" >&2
    grep -E "ERROR|SUMMARY|fuzz $t|Test unit written" "build-fuzz/fuzz_$t.log" | head -8 >&2
    echo "  replay: build-fuzz/bin/fuzz_$t ${artifacts}FILE; keep it: cp ${artifacts}FILE tests/data/fuzz/$t/regression-NAME (fuzz_corpus.$t replays it in CTest)" >&2
    # The input itself, so that a run on another machine (CI's clone is gone afterwards) can be
    # replayed: base64 -d the line into a file.
    local found
    found=$(grep -a -o "Test unit written to [^ ]*" "build-fuzz/fuzz_$t.log" | head -1 | sed 's/Test unit written to //')
    if [ -n "$found" ] && [ -f "$found" ] && [ "$(stat -c %s "$found")" -le 65536 ]; then
      echo "  the input, base64: $(base64 -w0 "$found")" >&2
    fi
    return 1
  fi
}

failed=0
running=0
for t in "${targets[@]}"; do
  run_target "$t" &
  running=$((running + 1))
  if [ "$running" -ge "$(nproc)" ]; then
    wait -n || failed=1
    running=$((running - 1))
  fi
done
while [ "$running" -gt 0 ]; do
  wait -n || failed=1
  running=$((running - 1))
done
exit "$failed"
