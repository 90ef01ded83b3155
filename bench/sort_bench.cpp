// Sorting the thesis-scale study (method notes §7: 62 angles x 15 phases of 512 x 512 8-bit
// slices, 930 frames, 232 MB of samples) into a study folder: wall time and peak resident memory.
//
// The raw study is generated once, by the echo4d binary beside this benchmark (so the phantom's
// memory never counts against the sort), into $ECHO4D_BENCH_DIR (default /tmp/echo4d_bench) and
// reused while its manifest is there. Peak RSS is the kernel's high-water mark (VmHWM), reset
// before each run through /proc/self/clear_refs.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <stdexcept>
#include <string>

#include "acquisition/sorter.h"

namespace {

namespace fs = std::filesystem;

fs::path bench_dir() {
  const char* env = std::getenv("ECHO4D_BENCH_DIR");
  return env ? fs::path(env) : fs::path("/tmp/echo4d_bench");
}

const fs::path& thesis_study() {
  static const fs::path raw = [] {
    const fs::path dir = bench_dir() / "thesis_raw";
    if (!fs::exists(dir / "manifest.csv")) {
      fs::create_directories(bench_dir());
      const fs::path echo4d = fs::read_symlink("/proc/self/exe").parent_path() / "echo4d";
      // Appends, not a chained operator+: GCC 12 reports a false -Wrestrict for the chain.
      std::string command = "'";
      command += echo4d.string();
      command += "' phantom --out '";
      command += dir.string();
      command += "' --size 512 --angles 62 --phases 15 --force";
      if (std::system(command.c_str()) != 0)
        throw std::runtime_error("could not generate the thesis-scale study: " + command);
    }
    return dir;
  }();
  return raw;
}

long status_kib(const char* key) {
  std::ifstream in("/proc/self/status");
  for (std::string line; std::getline(in, line);)
    if (line.rfind(key, 0) == 0) return std::stol(line.substr(std::string(key).size()));
  return -1;
}

void reset_peak_rss() {
  std::ofstream("/proc/self/clear_refs") << "5";
}

void BM_SortThesisStudy(benchmark::State& state) {
  const fs::path raw = thesis_study();
  echo4d::acquisition::SortRequest req;
  req.manifest = raw / "manifest.csv";
  req.probe = raw / "probe.json";
  req.threaded = state.range(0) != 0;
  const fs::path out = bench_dir() / "thesis_sorted";
  long peak_kib = 0;
  for (auto _ : state) {
    reset_peak_rss();
    const auto record = echo4d::acquisition::sort_study(req, out);
    benchmark::DoNotOptimize(record.qc.frames_used);
    peak_kib = std::max(peak_kib, status_kib("VmHWM:"));
    state.counters["frames"] = record.qc.frames_used;
    state.counters["volume_MB"] =
        static_cast<double>(record.grid.sample_count()) * (sizeof(float) + 1) / 1e6;
  }
  state.counters["peak_RSS_MB"] = static_cast<double>(peak_kib) / 1024.0;
  state.SetLabel(req.threaded ? "OpenMP, all cores" : "one thread");
}

BENCHMARK(BM_SortThesisStudy)
    ->ArgName("threaded")
    ->Arg(1)
    ->Arg(0)
    ->Iterations(1)
    ->Repetitions(3)
    ->Unit(benchmark::kSecond)
    ->UseRealTime();

}  // namespace

BENCHMARK_MAIN();
