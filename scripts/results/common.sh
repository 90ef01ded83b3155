# Sourced by the scripts/results/*.sh that run the echo4d binary: one place for the build choice,
# the scratch folder and the machine line every results file records.
#   BUILD_DIR=DIR   use an existing build as it is; otherwise build/ is (re)built first.
# Sets build_dir, echo4d (the binary) and work (a temporary folder removed on exit).
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
build_dir="${BUILD_DIR:-build}"
[ -n "${BUILD_DIR:-}" ] || scripts/build.sh release >/dev/null
echo4d="$build_dir/bin/echo4d"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# "Machine: ..., load average ..." for the header of a results file.
machine_line() {
  echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'),"
  echo "load average $(cut -d' ' -f1-3 /proc/loadavg) (a shared machine: wall-clock times are noisy)."
}
