// Certified cylindrical rendering: cylaeb (AEB on the cylindrical grid,
// recon/cylindrical/cyl_aeb.h) against cylcp (recon/cylindrical/cyl_raycast.h) at half a grey
// level, side by side on the shell scene of bench/cyl_scene.h (64 × 128 × 124 grid), and both on a
// thesis-scale 256 × 512 × 124 grid. Half a grey level: δ = 0.5/255 of a certified lower bound of
// the brightest pixel (cyl_relative_tolerance), the same δ for both methods.
//
// Counters: unmet pixels, quadratures (integrate_cyl_piece calls) per pixel, widest interval in
// grey levels, hierarchy bytes per voxel; BM_CylCp* also `disjoint_from_cylaeb`, the pixels whose
// cylcp and cylaeb intervals do not intersect (both enclose the same value: must be 0).
//
// Extra flags (before Google Benchmark's own): --size=N (image N×N, default 128), --thesis
// (adds the thesis-scale grid at --thesis-size, default 256), --no-cylcp (skip cylcp),
// --implicit-levels=N (the hierarchy's unstored depths, default 3: memory against speed). Time:
// wall time on all cores (OMP_NUM_THREADS to change).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <cstring>
#include <memory>
#include <string>

#include "bench/cyl_scene.h"
#include "recon/cylindrical/cyl_aeb.h"
#include "recon/cylindrical/cyl_hierarchy.h"

namespace {

using namespace echo4d;

int g_size = 128;
int g_thesis_size = 256;
int g_implicit_levels = recon::CylHierarchy::Options{}.implicit_levels;

struct Setup {
  std::unique_ptr<bench::CylScene> scene;
  std::unique_ptr<recon::CylHierarchy> hierarchy;
  double build_seconds = 0;
  double grey = 0;  // intensity of one grey level
  render::Image cylaeb;
};

Setup& setup(int nr, int ny, int size) {
  static std::unique_ptr<Setup> small, thesis;
  std::unique_ptr<Setup>& s = nr > 64 ? thesis : small;
  if (!s) {
    s = std::make_unique<Setup>();
    s->scene = bench::make_shell_scene(nr, ny, 124);
    const auto start = std::chrono::steady_clock::now();
    recon::CylHierarchy::Options options;
    options.implicit_levels = g_implicit_levels;
    s->hierarchy = std::make_unique<recon::CylHierarchy>(s->scene->mapped, options);
    s->build_seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    s->grey = recon::cyl_relative_tolerance(*s->scene->field, *s->hierarchy, s->scene->camera, size,
                                            size, 1.0) /
              255;
  }
  return *s;
}

void run_cylaeb(benchmark::State& state, int nr, int ny, int size) {
  Setup& s = setup(nr, ny, size);
  const recon::CylAebOptions options{0.5 * s.grey};
  render::RenderStats stats;
  for (auto _ : state) {
    s.cylaeb = recon::render_cylaeb(*s.scene->field, *s.hierarchy, s.scene->camera, size, size,
                                    options, &stats);
    benchmark::DoNotOptimize(s.cylaeb);
  }
  const double voxels = static_cast<double>(s.scene->mapped.grid().sample_count());
  state.counters["tolerance"] = options.tolerance;
  state.counters["unmet_pixels"] = static_cast<double>(stats.unmet_pixels);
  state.counters["quadratures_per_pixel"] = static_cast<double>(stats.quadratures) / (size * size);
  state.counters["refinements_per_pixel"] = static_cast<double>(stats.refinements) / (size * size);
  state.counters["widest_error_grey"] = stats.widest_error / s.grey;
  state.counters["hierarchy_bytes_per_voxel"] =
      static_cast<double>(s.hierarchy->memory_bytes()) / voxels;
  state.counters["hierarchy_build_s"] = s.build_seconds;
}

void BM_CylAeb(benchmark::State& state) {
  run_cylaeb(state, 64, 128, g_size);
}

void BM_CylAebThesis(benchmark::State& state) {
  run_cylaeb(state, 256, 512, g_thesis_size);
}

void run_cylcp(benchmark::State& state, int nr, int ny, int size) {
  Setup& s = setup(nr, ny, size);
  const recon::CylCpOptions options{0.5 * s.grey};
  render::RenderStats stats;
  render::Image image;
  for (auto _ : state) {
    image = recon::render_cylcp(*s.scene->field, s.scene->camera, size, size, options, &stats);
    benchmark::DoNotOptimize(image);
  }
  state.counters["tolerance"] = options.tolerance;
  state.counters["unmet_pixels"] = static_cast<double>(stats.unmet_pixels);
  state.counters["widest_error_grey"] = stats.widest_error / s.grey;
  state.counters["quadratures_per_pixel"] = static_cast<double>(stats.quadratures) / (size * size);
  if (s.cylaeb.pixel_count() == image.pixel_count()) {
    const auto &alo = s.cylaeb.layer("lower"), &ahi = s.cylaeb.layer("upper");
    const auto &clo = image.layer("lower"), &chi = image.layer("upper");
    long disjoint = 0;
    for (std::size_t n = 0; n < alo.size(); ++n) disjoint += (alo[n] > chi[n] || clo[n] > ahi[n]);
    state.counters["disjoint_from_cylaeb"] = static_cast<double>(disjoint);
  }
}

void BM_CylCp(benchmark::State& state) {
  run_cylcp(state, 64, 128, g_size);
}

void BM_CylCpThesis(benchmark::State& state) {
  run_cylcp(state, 256, 512, g_thesis_size);
}

}  // namespace

int main(int argc, char** argv) {
  int kept = 1;
  bool thesis = false, cylcp = true;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--size=", 7) == 0) {
      g_size = std::max(1, std::atoi(argv[i] + 7));
    } else if (std::strncmp(argv[i], "--thesis-size=", 14) == 0) {
      g_thesis_size = std::max(1, std::atoi(argv[i] + 14));
    } else if (std::strncmp(argv[i], "--implicit-levels=", 18) == 0) {
      g_implicit_levels = std::max(0, std::atoi(argv[i] + 18));
    } else if (std::strcmp(argv[i], "--thesis") == 0) {
      thesis = true;
    } else if (std::strcmp(argv[i], "--no-cylcp") == 0) {
      cylcp = false;
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  // cylaeb first: cylcp compares its image against cylaeb's.
  benchmark::RegisterBenchmark("BM_CylAeb", BM_CylAeb)
      ->Unit(benchmark::kMillisecond)
      ->Iterations(1)
      ->UseRealTime();
  if (cylcp)
    benchmark::RegisterBenchmark("BM_CylCp", BM_CylCp)
        ->Unit(benchmark::kMillisecond)
        ->Iterations(1)
        ->UseRealTime();
  if (thesis)
    benchmark::RegisterBenchmark("BM_CylAebThesis", BM_CylAebThesis)
        ->Unit(benchmark::kMillisecond)
        ->Iterations(1)
        ->UseRealTime();
  if (thesis && cylcp)
    benchmark::RegisterBenchmark("BM_CylCpThesis", BM_CylCpThesis)
        ->Unit(benchmark::kMillisecond)
        ->Iterations(1)
        ->UseRealTime();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
