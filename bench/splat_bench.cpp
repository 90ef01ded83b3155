// Method 2 of issue 6: elliptical splatting of one mapped phantom phase (the bundled sample
// study, sorted into $ECHO4D_BENCH_DIR or /tmp/echo4d_bench, phase 0 through map_echo) in the
// comparison's side view (apex at the top, looking along −z at the centre, 30° perspective):
// plain and hierarchical, counters for samples, splats, splats saved by the hierarchy and
// footprint pixels composited.
//
// Extra flags (before Google Benchmark's own):
//   --size=N        image N×N (default 128)
//   --figures=DIR   after the benchmarks, write DIR/splat.png, DIR/splat_hierarchical.png,
//                   DIR/resample_pc.png (the same view by resampling + pc, for comparison; all
//                   three scaled to the pc image's brightest pixel) and DIR/splat_montage.png with
//                   |splat − pc| and |hierarchical − plain|.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <numbers>
#include <stdexcept>
#include <string>
#include <vector>

#include "acquisition/sorter.h"
#include "acquisition/study.h"
#include "recon/cyl_resample.h"
#include "recon/cyl_splat.h"
#include "recon/echo_mapping.h"
#include "recon/rect_raycast.h"
#include "render/image_io.h"
#include "render/montage.h"

namespace {

namespace fs = std::filesystem;
using namespace echo4d;

int g_size = 128;
std::string g_figures;

fs::path bench_dir() {
  const char* env = std::getenv("ECHO4D_BENCH_DIR");
  return env ? fs::path(env) : fs::path("/tmp/echo4d_bench");
}

// The bundled sample study: $ECHO4D_SAMPLE_STUDY, or sample_data/study in the first folder
// above this executable that has one (build folders live inside the source tree).
fs::path sample_study() {
  if (const char* env = std::getenv("ECHO4D_SAMPLE_STUDY")) return env;
  const fs::path exe = fs::read_symlink("/proc/self/exe");
  for (fs::path dir = exe.parent_path(); !dir.empty() && dir != dir.root_path();
       dir = dir.parent_path())
    if (fs::exists(dir / "sample_data" / "study" / "manifest.csv"))
      return dir / "sample_data" / "study";
  throw std::runtime_error("sample_data/study not found above " + exe.string() +
                           "; set ECHO4D_SAMPLE_STUDY");
}

// The sample study's phase 0, sorted once and mapped to σ, ε.
const grid::CylindricalVolume& mapped_phase() {
  static const grid::CylindricalVolume mapped = [] {
    const fs::path raw = sample_study();
    acquisition::SortRequest request;
    request.manifest = raw / "manifest.csv";
    request.probe = raw / "probe.json";
    const fs::path study_dir = bench_dir() / "sample_sorted";
    fs::create_directories(bench_dir());
    acquisition::sort_study(request, study_dir);
    const acquisition::Study study = acquisition::read_study(study_dir);
    return recon::map_echo(acquisition::load_phase(study, 0).volume, recon::EchoMapping{});
  }();
  return mapped;
}

// As app/pipeline/compare.cpp's default: a side view perpendicular to the probe axis, apex
// (depth 0) at the top, a 30° perspective holding the whole sampled cylinder.
render::Camera heart_camera(const grid::CylindricalGrid& g) {
  const double radius_mm = (g.nr - 1) * g.dr;
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-radius_mm, g.y0, -radius_mm),
                                Eigen::Vector3d(radius_mm, g.y(g.ny - 1), radius_mm));
  const Eigen::Vector3d centre = box.center();
  const double half = 15.0 * std::numbers::pi / 180.0;
  const double distance = 0.5 * box.diagonal().norm() / std::sin(half);
  return render::Camera::perspective(centre + Eigen::Vector3d(0, 0, distance), centre,
                                     Eigen::Vector3d(0, -1, 0), 30.0);
}

void BM_SplatPhantomPhase(benchmark::State& state) {
  const grid::CylindricalVolume& volume = mapped_phase();
  const render::Camera camera = heart_camera(volume.grid());
  recon::SplatOptions options;
  options.hierarchical = state.range(0) != 0;
  recon::SplatStats stats;
  for (auto _ : state) {
    const render::Image image = recon::render_splat(volume, camera, g_size, g_size, options, &stats);
    benchmark::DoNotOptimize(image.layer("estimate").data());
  }
  state.counters["samples"] = static_cast<double>(stats.samples);
  state.counters["splats"] = static_cast<double>(stats.splats);
  state.counters["saved_splats"] = static_cast<double>(stats.saved_splats);
  state.counters["pixel_updates"] = static_cast<double>(stats.pixel_updates);
  state.counters["splats_per_s"] =
      benchmark::Counter(static_cast<double>(stats.splats), benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(options.hierarchical ? "hierarchical" : "plain");
}

BENCHMARK(BM_SplatPhantomPhase)
    ->ArgName("hierarchical")
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->UseRealTime();

void write_figures() {
  const grid::CylindricalVolume& volume = mapped_phase();
  const render::Camera camera = heart_camera(volume.grid());
  recon::SplatOptions options;
  const render::Image plain = recon::render_splat(volume, camera, g_size, g_size, options);
  options.hierarchical = true;
  const render::Image merged = recon::render_splat(volume, camera, g_size, g_size, options);
  const grid::RectVolume rect = recon::resample_to_rectilinear(volume);
  const render::Image pc = recon::render_pc(rect, camera, g_size, g_size,
                                            recon::PcOptions{0.5 * rect.spacing().minCoeff()});
  const double white = render::brightest(pc);
  const fs::path dir(g_figures);
  fs::create_directories(dir);
  render::write_png(dir / "splat.png", plain, "estimate", white);
  render::write_png(dir / "splat_hierarchical.png", merged, "estimate", white);
  render::write_png(dir / "resample_pc.png", pc, "estimate", white);
  const render::Image diff = render::absolute_difference(plain, "estimate", pc, "estimate");
  const render::Image diff_h = render::absolute_difference(merged, "estimate", plain, "estimate");
  double sum_s = 0, sum_p = 0, max_d = 0;
  for (std::size_t n = 0; n < pc.pixel_count(); ++n) {
    sum_s += plain.layer("estimate")[n];
    sum_p += pc.layer("estimate")[n];
    max_d = std::max(max_d, static_cast<double>(diff.layer("difference")[n]));
  }
  std::printf("figures: brightest pc %.4g, splat %.4g; image sums splat %.6g pc %.6g; "
              "max |splat - pc| %.4g (%.1f grey levels of the pc brightest)\n",
              white, render::brightest(plain), sum_s, sum_p, max_d, 255.0 * max_d / white);
  std::vector<render::MontageTile> tiles = {
      {&pc, "estimate", white, "resample + pc", "step 0.5 spacing"},
      {&plain, "estimate", white, "splat", "plain"},
      {&merged, "estimate", white, "splat", "hierarchical"},
      {&diff, "difference", 0, "|splat - pc|", "stretched to its max"},
      {&diff_h, "difference", 0, "|hier - plain|", "stretched to its max"}};
  render::write_montage(dir / "splat_montage.png", tiles, 5, "phantom phase 0, side view");
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest;
  for (int a = 0; a < argc; ++a) {
    if (std::strncmp(argv[a], "--size=", 7) == 0) {
      g_size = std::atoi(argv[a] + 7);
    } else if (std::strncmp(argv[a], "--figures=", 10) == 0) {
      g_figures = argv[a] + 10;
    } else {
      rest.push_back(argv[a]);
    }
  }
  int rest_count = static_cast<int>(rest.size());
  benchmark::Initialize(&rest_count, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (!g_figures.empty()) write_figures();
  return 0;
}
