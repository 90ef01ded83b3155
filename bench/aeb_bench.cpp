// Issue 5's evidence (thesis Figs. 5.24–5.26): whole images of the three synthetic scenes at
// relative tolerances 170% … 0.2% of the brightest pixel, rendered by FTB, by AEB as the thesis
// built it, by AEB with each "beyond the thesis" idea alone, by the combination kept, and by cp
// (issue 4) for context. Counters per image: quadratures, refinements, pixels not met, and
// `violations` — pixels whose certified interval misses the cp reference interval computed at a
// 100× tighter tolerance (must be 0). BM_Hierarchy reports the build time and memory.
//
// Extra flags (before Google Benchmark's own):
//   --size=N        image N×N (default 128)
//   --figures=DIR   after the benchmarks, write DIR/aeb_<scene>.png (min / estimate / max /
//                   width rows × tolerance columns, the thesis's four-row figure) and
//                   DIR/aeb_<scene>_ftb.png for the methods run.
//   --diagnose      instead of benchmarking, print per-pixel work averages (refinements,
//                   splits, quadratures, evaluations, final leaves, span-tree depth) of
//                   aeb_best and aeb_best_noreuse on cloud and bone at 170% and 1%, and
//                   aeb_best on the balanced hierarchy (aeb_best_balanced).
// Methods run on the data-adaptive hierarchy (RectHierarchy::Options::adaptive_planes,
// recon/hierarchy/adaptive_layout.h), except aeb_thesis and those ending in _balanced, which run on
// the balanced implicit k-d layout (recon/hierarchy/hierarchy_layout.h, the library's default).
// Time: run with OMP_NUM_THREADS=1 for CPU time per image (scripts/results/aeb.sh does).
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "recon/methods/registry.h"
#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_hierarchy.h"
#include "recon/rectilinear/rect_raycast.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "tests/support/synthetic_scenes_aeb.h"
#include "tests/support/synthetic_volumes.h"

namespace {

using namespace echo4d;

int g_size = 128;
std::string g_figures;

// The thesis's ladder: each tolerance 4× the next (170%, 43%, 11%, 2.7%, 0.7%, 0.2%).
const std::vector<double> kRelative{1.7, 0.43, 0.11, 0.027, 0.007, 0.002};

struct Scene {
  std::string name;
  grid::RectVolume volume;
  std::unique_ptr<recon::RectHierarchy> hierarchy;
  std::unique_ptr<recon::RectHierarchy> balanced;  // for aeb_thesis and the *_balanced methods
  render::Camera camera = render::Camera::framing(
      Eigen::AlignedBox3d(Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()), 1);
  // The registry's cp, aeb and ftb prepared on this volume (aeb and ftb on the balanced
  // hierarchy they build, the library's default): cp, aeb_best_balanced and ftb_balanced
  // render through them.
  std::unique_ptr<methods::Scene> registry;
  std::unique_ptr<methods::Prepared> cp, aeb, ftb;
  render::Image reference;  // cp at 100× the tightest tolerance
  double brightest = 0;     // brightest pixel of the reference (its estimate)
  double reference_tolerance = 0;
};

grid::RectVolume make_volume(const std::string& name) {
  if (name == "cloud") return recon::cloud_grid_scene(64);
  if (name == "bone") return recon::ct_phantom({192, 112, 73});
  return recon::electron_density_scene({97, 97, 116});
}

// Views that fill the picture with each scene (the default framing's 30° with a narrower
// field of view where the interesting part is small).
render::Camera camera_for(const std::string& name, const grid::RectVolume& volume) {
  const char* spec = name == "cloud" ? "fov=19" : name == "bone" ? "fov=24" : "fov=16";
  return render::Camera::parse(spec, volume.bounds(), 1.0);
}

Scene& scene(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Scene>> scenes;
  auto& slot = scenes[name];
  if (slot) return *slot;
  slot = std::make_unique<Scene>();
  Scene& s = *slot;
  s.name = name;
  s.volume = make_volume(name);
  // Built once and rendered many times (as issue 5 sets it up): the data-adaptive layout, the
  // one for that use (the library's default, the balanced layout, builds faster).
  recon::RectHierarchy::Options adaptive;
  adaptive.adaptive_planes = true;
  s.hierarchy = std::make_unique<recon::RectHierarchy>(s.volume, adaptive);
  recon::RectHierarchy::Options balanced;
  balanced.adaptive_planes = false;
  s.balanced = std::make_unique<recon::RectHierarchy>(s.volume, balanced);
  s.camera = camera_for(name, s.volume);
  s.registry = std::make_unique<methods::Scene>(s.volume);
  const methods::MethodRegistry& registry = methods::MethodRegistry::builtin();
  const auto prepare = [&](const char* method) {
    const methods::Method& m = *registry.find(method);
    return m.prepare(*s.registry, m.parse(method), methods::MethodDefaults{});
  };
  s.cp = prepare("cp");
  s.aeb = prepare("aeb");
  s.ftb = prepare("ftb");
  // The reference: a pc pass estimates the brightest pixel, cp certifies to 100× tighter than
  // the tightest tolerance benchmarked (with a 10% margin on the estimate).
  const render::Image pc =
      recon::render_pc(s.volume, s.camera, g_size, g_size, render::PcOptions{0.5});
  const double pc_brightest = render::brightest(pc);
  s.reference_tolerance = 0.9 * pc_brightest * kRelative.back() / 100;
  s.reference =
      recon::render_cp(s.volume, s.camera, g_size, g_size, recon::CpOptions{s.reference_tolerance});
  s.brightest = render::brightest(s.reference);
  std::fprintf(stderr, "scene %s: %dx%dx%d, brightest %.6g, reference tolerance %.3g\n",
               name.c_str(), s.volume.dims()[0], s.volume.dims()[1], s.volume.dims()[2],
               s.brightest, s.reference_tolerance);
  return s;
}

enum class Method {
  ftb,
  aeb_thesis,
  aeb_adaptive,
  aeb_cost,
  aeb_whole,
  aeb_reuse,
  aeb_zero,
  aeb_best,
  aeb_best_noreuse,
  aeb_noratio,
  aeb_own_models,
  ftb_first,
  cp,
  ftb_balanced,
  aeb_best_balanced,
  aeb_nowalk
};

bool on_balanced(Method m) {
  return m == Method::aeb_thesis || m == Method::ftb_balanced || m == Method::aeb_best_balanced;
}

const char* method_name(Method m) {
  switch (m) {
    case Method::ftb:
      return "ftb";
    case Method::aeb_thesis:
      return "aeb_thesis";
    case Method::aeb_adaptive:
      return "aeb_adaptive";
    case Method::aeb_cost:
      return "aeb_cost";
    case Method::aeb_whole:
      return "aeb_whole";
    case Method::aeb_reuse:
      return "aeb_reuse";
    case Method::aeb_zero:
      return "aeb_zero";
    case Method::aeb_best:
      return "aeb_best";
    case Method::aeb_best_noreuse:
      return "aeb_best_noreuse";
    case Method::aeb_noratio:
      return "aeb_noratio";
    case Method::aeb_own_models:
      return "aeb_own_models";
    case Method::ftb_first:
      return "ftb_first";
    case Method::cp:
      return "cp";
    case Method::ftb_balanced:
      return "ftb_balanced";
    case Method::aeb_best_balanced:
      return "aeb_best_balanced";
    case Method::aeb_nowalk:
      return "aeb_nowalk";
  }
  return "?";
}

// Each idea alone on top of the thesis's AEB with adaptive leaves (zero-order bounds, no walk);
// aeb_best is the library's default combination (recon::AebOptions{}) and aeb_zero the same
// without first-order transparency bounds (the combination kept before them).
recon::AebOptions aeb_options(Method m) {
  recon::AebOptions o;
  if (m == Method::aeb_best || m == Method::aeb_best_balanced) return o;
  if (m == Method::aeb_nowalk) {  // aeb_best without the transparency walk (the previous default)
    o.transparency_walk = false;
    return o;
  }
  if (m == Method::aeb_zero) {
    o.first_order = false;
    o.emission_ratio = false;
    return o;
  }
  if (m == Method::aeb_best_noreuse) {  // does pattern reuse still pay with first-order bounds?
    o.reuse_pattern = false;
    return o;
  }
  if (m == Method::aeb_noratio) {  // aeb_best without the ε/σ ratio intensity bounds
    o.emission_ratio = false;
    return o;
  }
  if (m == Method::aeb_own_models) {  // aeb_best with σ models fitted for implicit nodes too
    o.implicit_models = true;
    return o;
  }
  o.leaf_precision = recon::LeafPrecision::adaptive;
  o.cost_aware = false;
  o.whole_levels = 0;
  o.reuse_pattern = false;
  o.first_order = false;
  o.emission_ratio = false;
  o.transparency_walk = false;
  switch (m) {
    case Method::aeb_thesis:
      o.leaf_precision = recon::LeafPrecision::full;
      break;
    case Method::aeb_cost:
      o.cost_aware = true;
      break;
    case Method::aeb_whole:
      o.whole_levels = 2;
      break;
    case Method::aeb_reuse:
      o.reuse_pattern = true;
      break;
    default:
      break;
  }
  return o;
}

struct Rendered {
  render::Image image;
  long quadratures = 0;
  long refinements = 0;
  long splits = 0;
  long unmet = 0;
};

Rendered render_with(const Scene& s, Method m, double tolerance) {
  Rendered r;
  if (m == Method::cp || m == Method::aeb_best_balanced || m == Method::ftb_balanced) {
    const char* name = m == Method::cp ? "cp" : m == Method::ftb_balanced ? "ftb" : "aeb";
    const methods::Prepared& prepared = *(m == Method::cp             ? s.cp
                                          : m == Method::ftb_balanced ? s.ftb
                                                                      : s.aeb);
    methods::RenderRequest request(s.camera, g_size, g_size);
    request.tolerance = tolerance;
    methods::MethodImage out =
        methods::MethodRegistry::builtin().find(name)->render(prepared, request);
    r.image = std::move(out.image);
    r.quadratures = out.stats.quadratures;
    r.refinements = m == Method::cp ? out.stats.quadratures : out.stats.refinements;
    r.splits = m == Method::cp ? 0 : out.stats.splits;
    r.unmet = out.stats.unmet_pixels;
    return r;
  }
  // Bypasses the registry: the adaptive-hierarchy and per-idea AEB/FTB variants are internal
  // options (RectHierarchy::Options, AebOptions, FtbOptions) the registry does not expose.
  render::RenderStats stats;
  const recon::RectHierarchy& h = on_balanced(m) ? *s.balanced : *s.hierarchy;
  if (m == Method::ftb || m == Method::ftb_first || m == Method::ftb_balanced) {
    recon::FtbOptions o{tolerance};
    o.first_order = m == Method::ftb_first;
    r.image = recon::render_ftb(h, s.camera, g_size, g_size, o, &stats);
  } else {
    recon::AebOptions o = aeb_options(m);
    o.tolerance = tolerance;
    r.image = recon::render_aeb(h, s.camera, g_size, g_size, o, &stats);
  }
  r.quadratures = stats.quadratures;
  r.refinements = stats.refinements;
  r.splits = stats.splits;
  r.unmet = stats.unmet_pixels;
  return r;
}

// Pixels whose interval misses the reference interval (both certified: they must intersect).
long violations(const render::Image& image, const render::Image& reference) {
  const auto& lo = image.layer("lower");
  const auto& hi = image.layer("upper");
  const auto& rlo = reference.layer("lower");
  const auto& rhi = reference.layer("upper");
  long bad = 0;
  for (std::size_t n = 0; n < lo.size(); ++n)
    if (lo[n] > rhi[n] || hi[n] < rlo[n]) ++bad;
  return bad;
}

std::map<std::string, render::Image> g_images;  // "scene/method/index" → last image

// index < 0: the target tolerance, exactly 1% (between the ladder's 2.7% and 0.7%).
void BM_Render(benchmark::State& state, std::string scene_name, Method method, int index) {
  Scene& s = scene(scene_name);
  const double relative = index < 0 ? 0.01 : kRelative[static_cast<std::size_t>(index)];
  const double tolerance = relative * s.brightest;
  Rendered r;
  for (auto _ : state) {
    r = render_with(s, method, tolerance);
    benchmark::DoNotOptimize(r.image.layer("estimate").data());
  }
  state.counters["relative"] = relative;
  state.counters["tolerance"] = tolerance;
  state.counters["quadratures"] = static_cast<double>(r.quadratures);
  state.counters["refinements"] = static_cast<double>(r.refinements);
  state.counters["splits"] = static_cast<double>(r.splits);
  state.counters["unmet"] = static_cast<double>(r.unmet);
  state.counters["violations"] = static_cast<double>(violations(r.image, s.reference));
  state.counters["pixels"] = static_cast<double>(g_size) * g_size;
  g_images[scene_name + "/" + method_name(method) + "/" + std::to_string(index)] =
      std::move(r.image);
}

// The target measured robustly on a shared machine: FTB and AEB (aeb_best, and
// aeb_best_noreuse) at exactly 1% on the cloud, alternated for kRounds rounds in one benchmark,
// so a slow phase of the machine slows both; counters are the medians of each method's CPU time
// and of the per-round FTB/AEB ratios.
constexpr int kRounds = 7;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

double cpu_seconds() {
  return static_cast<double>(std::clock()) / CLOCKS_PER_SEC;
}

void BM_Interleaved(benchmark::State& state) {
  Scene& s = scene("cloud");
  const double tolerance = 0.01 * s.brightest;
  const Method methods[] = {Method::ftb, Method::aeb_best, Method::aeb_best_noreuse};
  std::map<Method, std::vector<double>> ms;
  std::vector<double> ratio, ratio_noreuse;
  long violated = 0, unmet = 0, images = 0;
  for (auto _ : state) {
    for (int round = 0; round < kRounds; ++round) {
      std::map<Method, double> t;
      for (Method m : methods) {
        const double start = cpu_seconds();
        const Rendered r = render_with(s, m, tolerance);
        t[m] = 1e3 * (cpu_seconds() - start);
        ms[m].push_back(t[m]);
        violated += violations(r.image, s.reference);
        unmet += r.unmet;
        ++images;
      }
      ratio.push_back(t[Method::ftb] / t[Method::aeb_best]);
      ratio_noreuse.push_back(t[Method::ftb] / t[Method::aeb_best_noreuse]);
    }
  }
  state.counters["rounds"] = kRounds;
  state.counters["ftb_ms"] = median(ms[Method::ftb]);
  state.counters["aeb_best_ms"] = median(ms[Method::aeb_best]);
  state.counters["aeb_best_noreuse_ms"] = median(ms[Method::aeb_best_noreuse]);
  state.counters["ratio"] = median(ratio);
  state.counters["ratio_min"] = *std::min_element(ratio.begin(), ratio.end());
  state.counters["ratio_max"] = *std::max_element(ratio.begin(), ratio.end());
  state.counters["ratio_noreuse"] = median(ratio_noreuse);
  state.counters["violations"] = static_cast<double>(violated);
  state.counters["unmet"] = static_cast<double>(unmet);
  state.counters["images"] = static_cast<double>(images);
}

// Bypasses the registry: times the hierarchy build itself (the registry's prepare step, with
// the layout as an internal option).
void BM_Hierarchy(benchmark::State& state, std::string scene_name, bool balanced) {
  const grid::RectVolume volume = make_volume(scene_name);
  recon::RectHierarchy::Options options;
  options.adaptive_planes = !balanced;
  std::size_t bytes = 0;
  for (auto _ : state) {
    const recon::RectHierarchy h(volume, options);
    bytes = h.memory_bytes();
    benchmark::DoNotOptimize(bytes);
  }
  state.counters["bytes"] = static_cast<double>(bytes);
  state.counters["bytes_per_voxel"] =
      static_cast<double>(bytes) / static_cast<double>(volume.sample_count());
  state.counters["voxels"] = static_cast<double>(volume.sample_count());
}

// Progressive refinement of the whole image from 170% down to `relative`, every pass (issue 5
// item: keep each unfinished pixel's span tree between passes). resume = false restarts every
// pass's pixels from the root (the earlier behaviour).
// Bypasses the registry: its progressive request has no resume_memory and runs on the balanced
// hierarchy, not the adaptive one.
void BM_Progressive(benchmark::State& state, std::string scene_name, bool resume, double relative) {
  Scene& s = scene(scene_name);
  recon::ProgressiveOptions o;
  o.relative = relative;
  o.start_relative = kRelative.front();
  o.factor = 4;
  o.resume_memory = resume ? std::size_t{256} << 20 : 0;
  long quadratures = 0, refinements = 0, resumed = 0, unmet = 0;
  int passes = 0;
  render::Image image;
  for (auto _ : state) {
    quadratures = refinements = resumed = 0;
    passes = 0;
    image = recon::render_progressive(
        *s.hierarchy, s.camera, g_size, g_size, o,
        [&](const render::Image&, int, double, const render::RenderStats& st) {
          ++passes;
          quadratures += st.quadratures;
          refinements += st.refinements;
          resumed += st.resumed;
          unmet = st.unmet_pixels;
          return true;
        });
  }
  state.counters["passes"] = passes;
  state.counters["quadratures"] = static_cast<double>(quadratures);
  state.counters["refinements"] = static_cast<double>(refinements);
  state.counters["resumed"] = static_cast<double>(resumed);
  state.counters["unmet"] = static_cast<double>(unmet);
  state.counters["relative"] = relative;
  state.counters["violations"] = static_cast<double>(violations(image, s.reference));
}

void register_all() {
  const char* scenes[] = {"cloud", "bone", "density"};
  for (const char* sc : scenes)
    for (bool balanced : {false, true})
      benchmark::RegisterBenchmark(
          (std::string("BM_Hierarchy/") + sc + (balanced ? "/balanced" : "")).c_str(), BM_Hierarchy,
          std::string(sc), balanced)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
  const Method methods[] = {Method::ftb,         Method::aeb_thesis,     Method::aeb_adaptive,
                            Method::aeb_cost,    Method::aeb_whole,      Method::aeb_reuse,
                            Method::aeb_zero,    Method::aeb_best,       Method::aeb_best_noreuse,
                            Method::aeb_noratio, Method::aeb_own_models, Method::ftb_first,
                            Method::cp,          Method::ftb_balanced,   Method::aeb_best_balanced,
                            Method::aeb_nowalk};
  for (const char* sc : scenes)
    for (Method m : methods)
      for (int i = 0; i < static_cast<int>(kRelative.size()); ++i) {
        const std::string name =
            std::string("BM_Render/") + sc + "/" + method_name(m) + "/" + std::to_string(i);
        benchmark::RegisterBenchmark(name.c_str(), BM_Render, std::string(sc), m, i)
            ->Unit(benchmark::kMillisecond)
            ->UseRealTime()
            ->Iterations(1);
      }
  for (Method m : {Method::ftb, Method::aeb_zero, Method::aeb_best, Method::aeb_best_noreuse,
                   Method::aeb_noratio, Method::aeb_own_models, Method::ftb_first,
                   Method::ftb_balanced, Method::aeb_best_balanced, Method::aeb_nowalk})
    benchmark::RegisterBenchmark(
        (std::string("BM_Render/cloud/") + method_name(m) + "/target1pct").c_str(), BM_Render,
        std::string("cloud"), m, -1)
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime()
        ->Iterations(1);
  benchmark::RegisterBenchmark("BM_Interleaved/cloud/target1pct", BM_Interleaved)
      ->Unit(benchmark::kMillisecond)
      ->UseRealTime()
      ->Iterations(1);
  for (const char* sc : scenes)
    for (bool resume : {false, true})
      benchmark::RegisterBenchmark(
          (std::string("BM_Progressive/") + sc + (resume ? "/resume" : "/restart")).c_str(),
          BM_Progressive, std::string(sc), resume, 0.007)
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime()
          ->Iterations(1);
}

// --diagnose: per-pixel averages of one method's rays (AEB work breakdown), cast one by one in
// row order with the neighbour pattern as render_aeb passes it.
// Bypasses the registry: single rays with their per-ray work counters.
void diagnose(const std::string& scene_name, Method method, double relative) {
  Scene& s = scene(scene_name);
  recon::AebOptions o = aeb_options(method);
  o.tolerance = relative * s.brightest;
  double quadratures = 0, splits = 0, refinements = 0, leaves = 0, depth = 0, evaluations = 0;
  for (int y = 0; y < g_size; ++y) {
    recon::RefinementPattern pattern;
    for (int x = 0; x < g_size; ++x) {
      const render::CertifiedRay r =
          recon::cast_aeb(on_balanced(method) ? *s.balanced : *s.hierarchy,
                          s.camera.pixel_ray(x, y, g_size, g_size), o, nullptr,
                          o.reuse_pattern ? &pattern : nullptr);
      quadratures += static_cast<double>(r.quadratures);
      splits += static_cast<double>(r.splits);
      refinements += static_cast<double>(r.refinements);
      leaves += static_cast<double>(r.leaves);
      depth += r.span_depth;
      evaluations += static_cast<double>(r.evaluations);
    }
  }
  const double n = static_cast<double>(g_size) * g_size;
  std::printf(
      "%s %s %.3g%%: per pixel %.2f refinements, %.2f splits, %.2f quadratures, %.1f evaluations, "
      "%.2f final leaves, span depth %.2f\n",
      scene_name.c_str(), method_name(method), 100 * relative, refinements / n, splits / n,
      quadratures / n, evaluations / n, leaves / n, depth / n);
}

void write_figures() {
  std::filesystem::create_directories(g_figures);
  for (const char* sc : {"cloud", "bone", "density"}) {
    for (const char* method : {"aeb_best", "ftb"}) {
      std::vector<render::MontageTile> tiles;
      const char* rows[] = {"lower", "estimate", "upper", "error"};
      const char* row_names[] = {"minimum", "estimate", "maximum", "max - min"};
      bool complete = true;
      for (int r = 0; r < 4 && complete; ++r)
        for (int i = 0; i < static_cast<int>(kRelative.size()); ++i) {
          const auto it = g_images.find(std::string(sc) + "/" + method + "/" + std::to_string(i));
          if (it == g_images.end()) {
            complete = false;
            break;
          }
          char caption[64];
          std::snprintf(caption, sizeof caption, "%s, %.3g%%", row_names[r],
                        100 * kRelative[static_cast<std::size_t>(i)]);
          // One scale for every tile (the reference's brightest pixel), as in the thesis, so
          // the width row shrinks visibly with the tolerance.
          tiles.push_back({&it->second, rows[r], scene(sc).brightest, caption, ""});
        }
      if (!complete) continue;
      const std::string file =
          g_figures + "/aeb_" + sc + (std::string(method) == "ftb" ? "_ftb" : "") + ".png";
      render::write_montage(
          file, tiles, static_cast<int>(kRelative.size()),
          std::string(sc) + ": " + method + ", rows min / estimate / max / width");
      std::fprintf(stderr, "wrote %s\n", file.c_str());
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<char*> rest;
  bool diagnose_only = false;
  for (int a = 0; a < argc; ++a) {
    if (std::strncmp(argv[a], "--size=", 7) == 0) {
      g_size = std::atoi(argv[a] + 7);
    } else if (std::strncmp(argv[a], "--figures=", 10) == 0) {
      g_figures = argv[a] + 10;
    } else if (std::strcmp(argv[a], "--diagnose") == 0) {
      diagnose_only = true;
    } else {
      rest.push_back(argv[a]);
    }
  }
  if (diagnose_only) {
    for (const char* sc : {"cloud", "bone"})
      for (Method m : {Method::aeb_best, Method::aeb_best_noreuse, Method::aeb_noratio,
                       Method::aeb_own_models, Method::aeb_best_balanced, Method::aeb_nowalk})
        for (double relative : {1.7, 0.01}) diagnose(sc, m, relative);
    return 0;
  }
  int rest_count = static_cast<int>(rest.size());
  register_all();
  benchmark::Initialize(&rest_count, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (!g_figures.empty()) write_figures();
  return 0;
}
