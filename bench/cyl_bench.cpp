// Native cylindrical ray casting (issue 6, method 3): cylpc (the thesis's even-step baseline) at
// several steps against cylcp (certified) at half a grey level of the brightest pixel, on a
// synthetic mapped phase: an ellipsoidal "ventricle" shell of echo intensity sampled on a
// cylindrical grid around the probe axis, then map_echo (Levoy opacity, Phong emission).
// Counters: cylcp pixels not met, pieces per pixel, widest interval (grey levels); for cylpc the
// largest and mean distance of its estimate from the certified interval (grey levels, 255 =
// brightest certified lower bound), computed against the cylcp image rendered once.
//
// BM_CylCp/0 is the default certified method (Taylor models per cell piece,
// recon/cylindrical/cyl_piece.h), BM_CylCp/1 the first-order baseline (PCB bisection over the whole
// ray), side by side on the same image and tolerance. BM_CylCpThesis renders a thesis-scale phase
// (256 radii × 512 depths × 124 half-planes, same shell, same physical extent) with the default
// method at
// --thesis-size=N (skipped unless given); its tolerance is half a grey level of its own fine
// cylpc pass. Time is wall time; CPU time is the whole process's (all OpenMP threads).
//
// Extra flags (before Google Benchmark's own): --size=N (image N×N, default 128);
// --figures=DIR writes DIR/cyl_cp_estimate.png, cyl_cp_error.png (scaled to the widest interval)
// and cyl_pc_dr.png (cylpc at one radial spacing) after the benchmarks.
// Run with OMP_NUM_THREADS=2 (this machine) for wall time; CPU time counts every thread.
#include <benchmark/benchmark.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <numeric>
#include <string>
#include <vector>

#include "bench/cyl_scene.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/cylindrical/cyl_traversal.h"
#include "recon/mapping/echo_mapping.h"
#include "recon/methods/registry.h"
#include "render/camera.h"
#include "render/image_driver.h"
#include "render/image_io.h"

namespace {

using namespace echo4d;

int g_size = 128;
int g_thesis_size = 0;
std::string g_figures;

using Scene = bench::CylScene;

// The shell of bench/cyl_scene.h on 64 × 128 × 124 (0.5 mm) and at the thesis's 256 × 512 × 124.
Scene& scene() {
  static Scene* s = bench::make_shell_scene(64, 128, 124).release();
  return *s;
}

Scene& thesis_scene() {
  static Scene* s = bench::make_shell_scene(256, 512, 124).release();
  return *s;
}

// A scene's volume as the method registry sees it (its own CylField, built from the same mapped
// volume), and the registry's method `name` prepared on it.
struct Registered {
  const methods::Method* method = nullptr;
  std::unique_ptr<methods::Prepared> prepared;
  render::Image render(const render::Camera& camera, int size, double tolerance,
                       render::RenderStats* stats = nullptr) const {
    methods::RenderRequest request(camera, size, size);
    request.tolerance = tolerance;
    methods::MethodImage out = method->render(*prepared, request);
    if (stats) *stats = out.stats;
    return std::move(out.image);
  }
};

const methods::Scene& registry_scene(const Scene& s) {
  static std::map<const Scene*, std::unique_ptr<methods::Scene>> scenes;
  auto& slot = scenes[&s];
  if (!slot) slot = std::make_unique<methods::Scene>(s.mapped);
  return *slot;
}

Registered registered(const Scene& s, const std::string& name,
                      const methods::MethodDefaults& defaults = {}) {
  Registered r;
  r.method = methods::MethodRegistry::builtin().find(name);
  r.prepared = r.method->prepare(registry_scene(s), r.method->parse(name), defaults);
  return r;
}

// The certified reference image (kept from BM_CylCp's last run, or rendered on demand) and its
// grey-level scale: 255 grey levels = the brightest pixel of a fine cylpc pass (step dr/10 of
// the 64-radius grid).
struct Reference {
  render::Image image;
  double tolerance = 0;
  double grey = 1;  // intensity of one grey level
};

Reference* make_reference(Scene& s, int size) {
  auto* ref = new Reference;
  const render::Image fine =
      recon::render_cylpc(*s.field, s.camera, size, size, render::PcOptions{0.05});
  const auto& e = fine.layer("estimate");
  ref->grey = *std::max_element(e.begin(), e.end()) / 255;
  ref->tolerance = 0.5 * ref->grey;
  return ref;
}

Reference& reference_scale() {
  static Reference* r = make_reference(scene(), g_size);
  return *r;
}

const Reference& reference() {
  Reference& ref = reference_scale();
  if (ref.image.pixel_count() == 0) {
    Scene& s = scene();
    ref.image =
        recon::render_cylcp(*s.field, s.camera, g_size, g_size, recon::CylCpOptions{ref.tolerance});
  }
  return ref;
}

void report(benchmark::State& state, const render::RenderStats& stats, const Reference& ref,
            int size, long evaluations) {
  const double pixels = static_cast<double>(size) * size;
  state.counters["unmet_pixels"] = static_cast<double>(stats.unmet_pixels);
  state.counters["pieces_per_pixel"] = static_cast<double>(stats.quadratures) / pixels;
  state.counters["segments_per_pixel"] = static_cast<double>(stats.segments) / pixels;
  state.counters["work_per_pixel"] = static_cast<double>(evaluations) / pixels;
  state.counters["widest_error_grey"] = stats.widest_error / ref.grey;
  state.counters["pixels"] = pixels;
}

// Sum of the per-ray work counters (an extra pass is not needed: recomputed from one ray per
// pixel would double the time, so the counter comes from a separate untimed cast of a subset).
long sampled_work(const Scene& s, int size, const recon::CylCpOptions& options) {
  long work = 0;
  for (int y = 0; y < size; y += 4)
    for (int x = 0; x < size; x += 4)
      work +=
          recon::cast_cylcp(*s.field, s.camera.pixel_ray(x, y, size, size), options).evaluations;
  return work * 16;
}

// Skips a thesis-scale benchmark unless --thesis-size=N was given.
bool skipped_without_thesis_size(benchmark::State& state) {
  if (g_thesis_size > 0) return false;
  state.SkipWithError("pass --thesis-size=N to run the thesis-scale phase");
  for (auto _ : state) {
  }
  return true;
}

void BM_CylCp(benchmark::State& state) {
  Scene& s = scene();
  Reference& ref = reference_scale();
  recon::CylCpOptions options{ref.tolerance};
  options.method =
      state.range(0) == 0 ? recon::CylCpOptions::Method::taylor : recon::CylCpOptions::Method::pcb;
  render::RenderStats stats;
  const Registered cylcp = registered(s, "cylcp");
  for (auto _ : state) {
    // pcb:1 bypasses the registry: CylCpOptions::Method::pcb is an internal variant of cylcp.
    render::Image image =
        state.range(0) == 0
            ? cylcp.render(s.camera, g_size, ref.tolerance, &stats)
            : recon::render_cylcp(*s.field, s.camera, g_size, g_size, options, &stats);
    benchmark::DoNotOptimize(image);
    if (state.range(0) == 0) ref.image = std::move(image);
  }
  report(state, stats, ref, g_size, sampled_work(s, g_size, options));
}

void BM_CylCpThesis(benchmark::State& state) {
  if (skipped_without_thesis_size(state)) return;
  Scene& s = thesis_scene();
  static Reference* ref = make_reference(s, g_thesis_size);
  recon::CylCpOptions options{ref->tolerance};
  render::RenderStats stats;
  const Registered cylcp = registered(s, "cylcp");
  for (auto _ : state) {
    render::Image image = cylcp.render(s.camera, g_thesis_size, ref->tolerance, &stats);
    benchmark::DoNotOptimize(image);
  }
  report(state, stats, *ref, g_thesis_size, sampled_work(s, g_thesis_size, options));
}

// The traversal alone on the thesis-scale phase (every pixel's cell sequence and the clear-cell
// test, nothing integrated): the floor under cylcp's time there.
// Bypasses the registry: traversal-only timing, no method renders it.
void BM_CylTraversalThesis(benchmark::State& state) {
  if (skipped_without_thesis_size(state)) return;
  Scene& s = thesis_scene();
  const int n = g_thesis_size;
  std::vector<long> segments(static_cast<std::size_t>(n) * n), clear(segments.size());
  for (auto _ : state) {
    render::for_each_pixel(n, n, {}, [&](int x, int y) {
      const std::size_t p = static_cast<std::size_t>(y) * n + x;
      segments[p] = clear[p] = 0;
      recon::traverse_cylindrical(
          s.field->grid(), s.camera.pixel_ray(x, y, n, n), [&](const recon::CylSegment& seg) {
            ++segments[p];
            clear[p] += s.field->clear(seg.cell[0], seg.cell[1], seg.cell[2]);
          });
    });
  }
  const double total = static_cast<double>(std::accumulate(segments.begin(), segments.end(), 0L));
  const double cleared = static_cast<double>(std::accumulate(clear.begin(), clear.end(), 0L));
  state.counters["segments_per_pixel"] = total / (double(n) * n);
  state.counters["clear_share"] = cleared / std::max(1.0, total);
}

void BM_CylPc(benchmark::State& state) {
  Scene& s = scene();
  const Reference& ref = reference();
  // Step in units of dr / 100.
  const double step = s.mapped.grid().dr * static_cast<double>(state.range(0)) / 100.0;
  // The registry's cylpc stepping exactly this world length (MethodDefaults::step_world).
  methods::MethodDefaults defaults;
  defaults.step_world = step;
  const Registered cylpc = registered(s, "cylpc", defaults);
  render::Image image;
  for (auto _ : state) {
    image = cylpc.render(s.camera, g_size, 0);
    benchmark::DoNotOptimize(image);
  }
  const auto& e = image.layer("estimate");
  const auto& lo = ref.image.layer("lower");
  const auto& hi = ref.image.layer("upper");
  double worst = 0, sum = 0;
  for (std::size_t n = 0; n < e.size(); ++n) {
    const double d = std::max({0.0, double(lo[n]) - e[n], double(e[n]) - hi[n]});
    worst = std::max(worst, d);
    sum += d;
  }
  state.counters["step_mm"] = step;
  state.counters["max_error_grey"] = worst / ref.grey;
  state.counters["mean_error_grey"] = sum / static_cast<double>(e.size()) / ref.grey;
}

// cylpc's exact empty-space skipping on the thesis-scale phase (--thesis-size=N): step in units of
// dr / 100, finest occupancy block (0: the plain march, no skipping), a coarser level's block (0:
// one level), cutoff in units of 1e−4 (0: off).
// Counters: steps sampled per pixel, the share of coarse cells clear, and (cutoff only) the
// largest change against the plain march in grey levels of the brightest plain pixel.
// Bypasses the registry: single-ray loops with explicit occupancy levels and skip_empty, which
// the registry's cylpc does not expose.
void BM_CylPcSkipThesis(benchmark::State& state) {
  if (skipped_without_thesis_size(state)) return;
  Scene& s = thesis_scene();
  const int n = g_thesis_size;
  render::PcOptions options;
  options.step = s.mapped.grid().dr * static_cast<double>(state.range(0)) / 100.0;
  const int block = static_cast<int>(state.range(1)), coarse = static_cast<int>(state.range(2));
  options.skip_empty = block > 0;
  options.cutoff = 1e-4 * static_cast<double>(state.range(3));
  std::vector<recon::CylOccupancy> occupancy;
  for (int b : {block, coarse})
    if (b > 0)
      occupancy.emplace_back(s.field->grid(), b,
                             [&](int i, int j, int k) { return s.field->clear(i, j, k); });
  std::vector<double> intensity(static_cast<std::size_t>(n) * n);
  std::vector<long> samples(intensity.size());
  for (auto _ : state) {
    render::for_each_pixel(n, n, {}, [&](int x, int y) {
      const std::size_t p = static_cast<std::size_t>(y) * n + x;
      const render::PcResult r =
          recon::cast_cylpc(*s.field, s.camera.pixel_ray(x, y, n, n), options, &occupancy);
      intensity[p] = r.intensity;
      samples[p] = r.samples;
    });
  }
  state.counters["samples_per_pixel"] =
      static_cast<double>(std::accumulate(samples.begin(), samples.end(), 0L)) /
      static_cast<double>(samples.size());
  if (!occupancy.empty()) state.counters["clear_share"] = occupancy.front().clear_fraction();
  if (options.cutoff > 0) {
    render::PcOptions plain = options;
    plain.cutoff = 0;
    const render::Image full = recon::render_cylpc(*s.field, s.camera, n, n, plain);
    const auto& e = full.layer("estimate");
    const double grey = *std::max_element(e.begin(), e.end()) / 255;
    double worst = 0;
    for (std::size_t p = 0; p < e.size(); ++p)
      worst = std::max(worst, std::fabs(static_cast<double>(e[p]) - intensity[p]));
    state.counters["cutoff_change_grey"] = worst / grey;
  }
}

}  // namespace

BENCHMARK(BM_CylPcSkipThesis)
    ->ArgNames({"step", "block", "coarse", "cutoff"})
    ->Args({100, 0, 0, 0})
    ->Args({100, 32, 0, 0})
    ->Args({100, 8, 32, 0})
    ->Args({100, 8, 32, 20})
    ->Args({400, 0, 0, 0})
    ->Args({400, 32, 0, 0})
    ->Args({400, 8, 32, 0})
    ->Args({400, 8, 32, 20})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->Repetitions(3)
    ->ReportAggregatesOnly(true)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_CylCp)
    ->ArgName("pcb")
    ->Arg(0)
    ->Arg(1)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_CylTraversalThesis)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_CylCpThesis)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->MeasureProcessCPUTime()
    ->UseRealTime();
BENCHMARK(BM_CylPc)
    ->Arg(100)
    ->Arg(50)
    ->Arg(10)
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

int main(int argc, char** argv) {
  int kept = 1;
  for (int i = 1; i < argc; ++i) {
    if (std::strncmp(argv[i], "--size=", 7) == 0) {
      g_size = std::max(1, std::atoi(argv[i] + 7));
    } else if (std::strncmp(argv[i], "--thesis-size=", 14) == 0) {
      g_thesis_size = std::max(0, std::atoi(argv[i] + 14));
    } else if (std::strncmp(argv[i], "--figures=", 10) == 0) {
      g_figures = argv[i] + 10;
    } else {
      argv[kept++] = argv[i];
    }
  }
  argc = kept;
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  if (!g_figures.empty()) {
    const Reference& ref = reference();
    const std::string dir = g_figures + "/";
    render::write_png(dir + "cyl_cp_estimate.png", ref.image, "estimate");
    render::write_png(dir + "cyl_cp_error.png", ref.image, "error");
    Scene& s = scene();
    const render::Image pc = recon::render_cylpc(*s.field, s.camera, g_size, g_size,
                                                 render::PcOptions{s.mapped.grid().dr});
    render::write_png(dir + "cyl_pc_dr.png", pc, "estimate", render::brightest(ref.image));
  }
  benchmark::Shutdown();
  return 0;
}
