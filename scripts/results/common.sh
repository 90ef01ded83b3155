# Sourced by every scripts/results/*.sh: one place for the build choice, the scratch folder, the
# plotting dependency and the machine line each results file records. Leaves the working
# directory at the repository root and sets build_dir (BUILD_DIR, default build) and work (a
# temporary folder removed on exit).
cd "$(dirname "${BASH_SOURCE[0]}")/../.."
build_dir="${BUILD_DIR:-build}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

# "Machine: ..., load average ..." for the header of a results file.
machine_line() {
  echo "Machine: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'),"
  echo "load average $(cut -d' ' -f1-3 /proc/loadavg) (a shared machine: wall-clock times are noisy)."
}

# The report scripts plot with Debian's matplotlib, which belongs to /usr/bin/python3.
need_matplotlib() {
  /usr/bin/python3 -c "import matplotlib" 2>/dev/null && return 0
  echo "$(basename "$0"): installing python3-matplotlib" >&2
  local sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends \
    python3-matplotlib >/dev/null
}

# Builds the given targets (benchmarks) in build_dir, configuring a Release build if missing.
build_targets() {
  [ -d "$build_dir" ] || cmake -S . -B "$build_dir" -DCMAKE_BUILD_TYPE=Release >/dev/null
  cmake --build "$build_dir" -j "$(nproc)" --target "$@" >/dev/null
}

# The echo4d binary: BUILD_DIR given, that build as it is; otherwise build/ is (re)built first
# (scripts/build.sh also installs missing packages). Sets echo4d.
use_echo4d() {
  [ -n "${BUILD_DIR:-}" ] || scripts/build.sh release >/dev/null
  echo4d="$build_dir/bin/echo4d"
}
