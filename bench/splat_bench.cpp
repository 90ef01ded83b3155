// Method 2 of issue 6: elliptical splatting of one mapped phantom phase (the bundled sample
// study, sorted into $ECHO4D_BENCH_DIR or /tmp/echo4d_bench, phase 0 through map_echo) in the
// comparison's side view (apex at the top, looking along −z at the centre, 30° perspective):
// plain and hierarchical, counters for samples, splats, splats saved by the hierarchy and
// footprint pixels composited.
//
// Extra flags (before Google Benchmark's own):
//   --size=N        image N×N (default 128)
//   --overlap=F     the kernels' overlap fraction (default recon::SplatOptions{}.overlap)
//   --figures=DIR   after the benchmarks, write DIR/splat.png, DIR/splat_hierarchical.png and,
//                   for comparison, the same view by resampling + pc (resample_pc.png) and by
//                   the native cylindrical cylpc and certified cylcp (all scaled to the pc
//                   image's brightest pixel), DIR/splat_montage.png with the differences, and
//                   print the differences in grey levels (against pc and against cylcp).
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
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/mapping/echo_mapping.h"
#include "recon/rectilinear/rect_raycast.h"
#include "recon/resample/cyl_resample.h"
#include "recon/splat/cyl_splat.h"
#include "render/image_io.h"
#include "render/montage.h"

namespace {

namespace fs = std::filesystem;
using namespace echo4d;

int g_size = 128;
double g_overlap = recon::SplatOptions{}.overlap;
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
  options.overlap = g_overlap;
  options.hierarchical = state.range(0) != 0;
  recon::SplatStats stats;
  for (auto _ : state) {
    const render::Image image =
        recon::render_splat(volume, camera, g_size, g_size, options, &stats);
    benchmark::DoNotOptimize(image.layer("estimate").data());
  }
  state.counters["samples"] = static_cast<double>(stats.samples);
  state.counters["splats"] = static_cast<double>(stats.splats);
  state.counters["saved_splats"] = static_cast<double>(stats.saved_splats);
  state.counters["pixel_updates"] = static_cast<double>(stats.pixel_updates);
  state.counters["splats_per_s"] = benchmark::Counter(
      static_cast<double>(stats.splats), benchmark::Counter::kIsIterationInvariantRate);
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
  options.overlap = g_overlap;
  const render::Image plain = recon::render_splat(volume, camera, g_size, g_size, options);
  options.hierarchical = true;
  const render::Image merged = recon::render_splat(volume, camera, g_size, g_size, options);
  const grid::RectVolume rect = recon::resample_to_rectilinear(volume);
  const render::Image pc = recon::render_pc(rect, camera, g_size, g_size,
                                            render::PcOptions{0.5 * rect.spacing().minCoeff()});
  // The native cylindrical renderers of the same model (recon/cylindrical/cyl_raycast.h): cylpc at
  // a quarter of the radial spacing and the certified cylcp to half a grey level of the pc image.
  const recon::CylField field(volume);
  const render::Image cylpc = recon::render_cylpc(field, camera, g_size, g_size,
                                                  render::PcOptions{0.25 * volume.grid().dr});
  const double white = render::brightest(pc);
  recon::CylCpOptions cp;
  cp.tolerance = 0.5 * white / 255.0;
  render::RenderStats cp_stats;
  const render::Image cylcp = recon::render_cylcp(field, camera, g_size, g_size, cp, &cp_stats);
  const fs::path dir(g_figures);
  fs::create_directories(dir);
  render::write_png(dir / "splat.png", plain, "estimate", white);
  render::write_png(dir / "splat_hierarchical.png", merged, "estimate", white);
  render::write_png(dir / "resample_pc.png", pc, "estimate", white);
  render::write_png(dir / "cylpc.png", cylpc, "estimate", white);
  render::write_png(dir / "cylcp.png", cylcp, "estimate", white);
  const render::Image diff = render::absolute_difference(plain, "estimate", pc, "estimate");
  const render::Image diff_h = render::absolute_difference(merged, "estimate", plain, "estimate");
  double sum_s = 0, sum_p = 0;
  std::vector<double> grey(pc.pixel_count()), grey_h(pc.pixel_count());
  for (std::size_t n = 0; n < pc.pixel_count(); ++n) {
    sum_s += plain.layer("estimate")[n];
    sum_p += pc.layer("estimate")[n];
    grey[n] = 255.0 * diff.layer("difference")[n] / white;
    grey_h[n] = 255.0 * diff_h.layer("difference")[n] / white;
  }
  // Largest, mean and 99th percentile of a difference, in grey levels of the pc image.
  const auto summary = [](std::vector<double> v) {
    double mean = 0;
    for (double x : v) mean += x;
    mean /= static_cast<double>(v.size());
    const auto k = static_cast<std::ptrdiff_t>(0.99 * static_cast<double>(v.size() - 1));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    const double p99 = v[static_cast<std::size_t>(k)];
    char text[128];
    std::snprintf(text, sizeof text, "max %.2f mean %.3f p99 %.2f grey levels",
                  *std::max_element(v.begin(), v.end()), mean, p99);
    return std::string(text);
  };
  // Inside the heart's silhouette (both images at least half the pc brightest, away from the
  // outline): the signed mean difference says whether splatting is brighter or darker there.
  double inside_sum = 0;
  long inside = 0;
  for (std::size_t n = 0; n < pc.pixel_count(); ++n)
    if (pc.layer("estimate")[n] > 0.5 * white && plain.layer("estimate")[n] > 0.5 * white) {
      inside_sum += 255.0 * (plain.layer("estimate")[n] - pc.layer("estimate")[n]) / white;
      ++inside;
    }
  std::printf("overlap %.3g\n", g_overlap);
  std::printf(
      "figures %dx%d: brightest pc %.4g, splat %.4g; image sums splat %.6g pc %.6g\n"
      "  |splat - pc|: %s\n  inside the silhouette (%ld px): mean splat - pc %.3f grey\n"
      "  |hierarchical - plain|: %s\n",
      g_size, g_size, white, render::brightest(plain), sum_s, sum_p, summary(grey).c_str(), inside,
      inside > 0 ? inside_sum / static_cast<double>(inside) : 0.0, summary(grey_h).c_str());
  const auto grey_against = [&](const render::Image& a, const render::Image& b) {
    std::vector<double> g(a.pixel_count());
    for (std::size_t n = 0; n < g.size(); ++n)
      g[n] = 255.0 * std::fabs(a.layer("estimate")[n] - b.layer("estimate")[n]) / white;
    return g;
  };
  std::printf("  cylcp: %ld pixels unmet, widest interval %.3f grey\n", cp_stats.unmet_pixels,
              255.0 * cp_stats.widest_error / white);
  std::printf(
      "  against cylcp: splat %s\n                 hierarchical %s\n"
      "                 resample+pc %s\n                 cylpc %s\n",
      summary(grey_against(plain, cylcp)).c_str(), summary(grey_against(merged, cylcp)).c_str(),
      summary(grey_against(pc, cylcp)).c_str(), summary(grey_against(cylpc, cylcp)).c_str());
  const render::Image diff_cp = render::absolute_difference(plain, "estimate", cylcp, "estimate");
  std::vector<render::MontageTile> tiles = {
      {&cylcp, "estimate", white, "cylcp", "certified"},
      {&cylpc, "estimate", white, "cylpc", "step dr/4"},
      {&pc, "estimate", white, "resample + pc", "step 0.5 spacing"},
      {&plain, "estimate", white, "splat", "plain"},
      {&merged, "estimate", white, "splat", "hierarchical"},
      {&diff, "difference", 0, "|splat - pc|", "stretched to its max"},
      {&diff_cp, "difference", 0, "|splat - cylcp|", "stretched to its max"},
      {&diff_h, "difference", 0, "|hier - plain|", "stretched to its max"}};
  render::write_montage(dir / "splat_montage.png", tiles, 4, "phantom phase 0, side view");
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest;
  for (int a = 0; a < argc; ++a) {
    if (std::strncmp(argv[a], "--size=", 7) == 0) {
      g_size = std::atoi(argv[a] + 7);
    } else if (std::strncmp(argv[a], "--overlap=", 10) == 0) {
      g_overlap = std::atof(argv[a] + 10);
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
