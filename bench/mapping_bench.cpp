// Issue 15: re-mapping a thesis-scale phase after a classification change. Times recon::map_echo
// (speckle filter, Levoy opacity, Phong emission) per preset and recon::mip_volume (the MIP's
// speckle-reduced echo) on one phase of 256 radii × 481 depths × 124 half-planes (the sorted
// thesis-scale study's grid: dr = dy = 0.225 mm, so the default 2 passes at 0.9 mm become 32
// passes along r and along y). Counters: samples, lit_share (samples with σ > 0), and
// output_hash, a 32-bit FNV-1a hash of every bit of the result (both fields and the coverage) so
// that two builds can be checked to give the same volume (scripts/results/mapping.sh).
//
// The phase is synthetic unless --study=DIR names a sorted study (its phase 0 is used, e.g. from
// `echo4d phantom --size 512 --angles 62 --phases 1` and `echo4d sort`): a thick ellipsoidal
// shell of echo, times independent speckle per sample, inside a fan-shaped sector (outside it
// the samples are not data: about a third, as in the sorted phantom).
// Time is wall time (OMP_NUM_THREADS=2 on this machine); one iteration per run.
//   mapping_bench [--study=DIR] [Google Benchmark flags]
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>

#include "acquisition/study.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/mapping/echo_mapping.h"

namespace {

using namespace echo4d;

std::string g_study;

// A uniform number in [0, 1) from a sample index (splitmix64): the speckle, the same on every
// run and for every thread count.
double speckle_noise(std::uint64_t n) {
  std::uint64_t z = n + 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  z ^= z >> 31;
  return static_cast<double>(z >> 11) * 0x1.0p-53;
}

grid::CylindricalVolume synthetic_phase() {
  grid::CylindricalGrid g;
  g.nr = 256;
  g.ny = 481;
  g.nphi = 124;
  g.dr = 0.225;
  g.y0 = 1.8;
  g.dy = 0.225;
  g.phi0 = 0;
  grid::CylindricalVolume echo(g, {"intensity"});
#pragma omp parallel for schedule(static)
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        const std::size_t n = g.index(i, j, k);
        // The shell: semi-axes 24, 38, 20 mm around (2, 55, −1), wall sd 2.5 mm.
        const Eigen::Vector3d q((p.x() - 2) / 24, (p.y() - 55) / 38, (p.z() + 1) / 20);
        const double distance_mm = (q.norm() - 1) * 24;
        const double wall = std::exp(-0.5 * (distance_mm / 2.5) * (distance_mm / 2.5));
        const double speckle = 0.5 + speckle_noise(n);
        echo.field(0)[n] = static_cast<float>(std::clamp((0.08 + 0.55 * wall) * speckle, 0.0, 1.0));
        // The probe's fan: data within r <= 6 mm + 0.6·depth.
        echo.coverage()[n] = g.r(i) <= 6 + 0.6 * (g.y(j) - g.y0) ? grid::kMeasured : grid::kNotData;
      }
  echo.unify_axis();
  return echo;
}

const grid::CylindricalVolume& phase() {
  static const grid::CylindricalVolume* volume = [] {
    if (g_study.empty()) return new grid::CylindricalVolume(synthetic_phase());
    const acquisition::Study study = acquisition::read_study(g_study);
    return new grid::CylindricalVolume(acquisition::load_phase(study, 0).volume);
  }();
  return *volume;
}

// FNV-1a over the bytes of every field and of the coverage.
std::uint32_t output_hash(const grid::CylindricalVolume& v) {
  std::uint32_t h = 2166136261u;
  auto add = [&](const void* data, std::size_t bytes) {
    const auto* b = static_cast<const unsigned char*>(data);
    for (std::size_t n = 0; n < bytes; ++n) h = (h ^ b[n]) * 16777619u;
  };
  for (int f = 0; f < v.field_count(); ++f) add(v.field(f).data(), v.field(f).size_bytes());
  add(v.coverage().data(), v.coverage().size_bytes());
  return h;
}

void report(benchmark::State& state, const grid::CylindricalVolume& out) {
  const auto sigma = out.field(0);
  const auto lit = std::count_if(sigma.begin(), sigma.end(), [](float s) { return s > 0; });
  state.counters["samples"] = static_cast<double>(sigma.size());
  state.counters["lit_share"] = static_cast<double>(lit) / static_cast<double>(sigma.size());
  state.counters["output_hash"] = static_cast<double>(output_hash(out));
}

void BM_MapEcho(benchmark::State& state) {
  const grid::CylindricalVolume& echo = phase();
  const std::string& name =
      recon::EchoMapping::preset_names()[static_cast<std::size_t>(state.range(0))];
  const recon::EchoMapping mapping = recon::EchoMapping::preset(name);
  state.SetLabel(name);
  std::unique_ptr<grid::CylindricalVolume> out;
  for (auto _ : state) {
    out = std::make_unique<grid::CylindricalVolume>(recon::map_echo(echo, mapping));
    benchmark::DoNotOptimize(out->field(0).data());
  }
  report(state, *out);
}
BENCHMARK(BM_MapEcho)
    ->ArgName("preset")
    ->Arg(0)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->UseRealTime();

void BM_MipVolume(benchmark::State& state) {
  const grid::CylindricalVolume& echo = phase();
  std::unique_ptr<grid::CylindricalVolume> out;
  for (auto _ : state) {
    out = std::make_unique<grid::CylindricalVolume>(recon::mip_volume(echo, recon::EchoMapping{}));
    benchmark::DoNotOptimize(out->field(0).data());
  }
  report(state, *out);
}
BENCHMARK(BM_MipVolume)->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--study=", 8) == 0)
      g_study = argv[i] + 8;
    else
      argv[kept++] = argv[i];
  }
  argc = kept;
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  phase();  // built (or loaded) before the first timing
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
