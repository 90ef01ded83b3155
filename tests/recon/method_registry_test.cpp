// The method registry and the image driver under it (issue 14): every registered method
//  - parses its knob schema (defaults, ranges, the messages of the command line);
//  - renders through the driver: a failure injected into a worker thread (a progress callback
//    that throws mid-image, and a failed check inside a caster) reaches the caller as that
//    exception, never std::terminate;
//  - cancels promptly: a token set from inside the render stops it after at most the rows in
//    flight (one per thread) and it throws render::Cancelled, returning nothing;
//  - does not depend on the thread count (1 and 2 threads, bit for bit).
// Every method of the registry is listed by name, so a method added later runs all of these.
#include <gtest/gtest.h>
#include <omp.h>

#include <atomic>
#include <set>
#include <stdexcept>

#include "recon/cylindrical/cyl_field.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/mapping/echo_mapping.h"
#include "recon/methods/registry.h"
#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_hierarchy.h"
#include "recon/rectilinear/rect_pc.h"
#include "recon/rectilinear/rect_raycast.h"
#include "tests/recon/cyl_reference.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::methods {
namespace {

// The volumes every method renders: a random cylindrical one (composite and, its absorption
// read as echo, MIP) and the CT-like rectilinear phantom.
struct Volumes {
  grid::CylindricalVolume cylindrical =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), 7, 0.4, 1.0);
  grid::RectVolume rectilinear = recon::ct_phantom({20, 16, 12});
};

const Volumes& volumes() {
  static const Volumes v;
  return v;
}

struct PreparedScene {
  std::unique_ptr<Scene> scene;
  std::unique_ptr<Prepared> prepared;
  Eigen::AlignedBox3d box;
};

PreparedScene setup(const Method& m, const std::string& spec_text) {
  PreparedScene s;
  s.scene = m.info().grid == GridKind::cylindrical ? std::make_unique<Scene>(volumes().cylindrical)
                                                   : std::make_unique<Scene>(volumes().rectilinear);
  s.box = s.scene->bounds();
  s.prepared = m.prepare(*s.scene, m.parse(spec_text), MethodDefaults{});
  return s;
}

RenderRequest request_for(const PreparedScene& s, int w, int h) {
  RenderRequest q(render::Camera::parse("", s.box, static_cast<double>(w) / h), w, h);
  q.tolerance = 1e-3;
  return q;
}

std::vector<std::string> all_names() {
  std::vector<std::string> names;
  for (const Method* m : MethodRegistry::builtin().methods()) names.push_back(m->info().name);
  return names;
}

TEST(MethodRegistry, EveryMethodOnceWithASchema) {
  const std::vector<std::string> names = all_names();
  const std::set<std::string> unique(names.begin(), names.end());
  EXPECT_EQ(unique.size(), names.size());
  // The families the comparison and the command line have always offered.
  for (const char* want : {"resample-cp", "resample-aeb", "resample-pc", "splat", "cylpc", "cylcp",
                           "cylaeb", "cylmip", "cylmip-steps", "cp", "aeb", "ftb", "pc"})
    EXPECT_TRUE(unique.count(want)) << want;
  for (const Method* m : MethodRegistry::builtin().methods()) {
    const MethodInfo& i = m->info();
    EXPECT_EQ(i.certified, !i.certified_for.empty()) << i.name;
    const std::string help = MethodRegistry::builtin().help(i.grid);
    EXPECT_NE(help.find("  " + i.name), std::string::npos) << i.name;
    for (const KnobSchema& k : i.knobs)
      EXPECT_NE(help.find(k.name + "=VALUE"), std::string::npos) << i.name << " " << k.name;
  }
}

TEST(MethodRegistry, SpecsAreCheckedAgainstTheSchema) {
  const MethodRegistry& r = MethodRegistry::builtin();
  auto [m, spec] = r.parse("cylpc:step=0.25:cutoff=0.002");
  EXPECT_EQ(m->info().name, "cylpc");
  EXPECT_EQ(spec.knob("step", 0), 0.25);
  EXPECT_EQ(spec.knob("cutoff", 1), 0.002);
  EXPECT_EQ(spec.file_stem(), "cylpc_step-0.25_cutoff-0.002");
  EXPECT_EQ(r.parse("resample:spacing=0.5").first->info().name, "resample-cp");
  const auto message = [&](const std::string& text) {
    try {
      r.parse(text);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message("nope").find("unknown method 'nope' (known: resample-cp"), std::string::npos);
  EXPECT_NE(message("cylpc:spacing=1").find("is not a knob of cylpc (it takes step=VALUE"),
            std::string::npos);
  EXPECT_NE(message("splat:hierarchical=2").find("bad value '2' for hierarchical (0 or 1)"),
            std::string::npos);
  EXPECT_NE(message("splat:overlap=0.99").find("(0 to 0.95)"), std::string::npos);
  EXPECT_NE(message("cylcp:rel-tol=1").find("(in (0, 1))"), std::string::npos);
  EXPECT_NE(message("cylpc:cutoff=1").find("(in [0, 1))"), std::string::npos);
  EXPECT_NE(message("cylpc:step=-1").find("(a number > 0)"), std::string::npos);
  EXPECT_NE(message("cylpc:step=nan").find("(a number > 0)"), std::string::npos);
}

// An exception thrown in a worker thread mid-image (here by the progress callback, which the
// driver calls on the worker after each row) comes back to the caller as itself.
TEST(MethodRegistry, AFailureInAWorkerIsTheRendersError) {
  for (const Method* m : MethodRegistry::builtin().methods()) {
    const PreparedScene s = setup(*m, m->info().name);
    RenderRequest q = request_for(s, 32, 64);  // splat: 64 rows are several bands
    std::atomic<int> rows{0};
    q.control.progress = [&](std::size_t, std::size_t) {
      if (++rows == 2) throw std::runtime_error("injected failure");
    };
    try {
      m->render(*s.prepared, q);
      ADD_FAILURE() << m->info().name << ": no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "injected failure") << m->info().name;
    }
  }
}

// A failed check inside the casters themselves (tolerance 0 reaches cast_ftb's and cast_aeb's
// checks only through the recon-level image functions: the registry refuses it up front).
TEST(MethodRegistry, AFailedCheckInsideACasterIsAnError) {
  const recon::RectHierarchy h(volumes().rectilinear);
  const render::Camera cam = render::Camera::parse("", volumes().rectilinear.bounds(), 1.0);
  EXPECT_THROW(recon::render_ftb(h, cam, 8, 8, recon::FtbOptions{0.0}), InternalError);
  for (const Method* m : MethodRegistry::builtin().methods()) {
    if (!m->info().certified) continue;
    const PreparedScene s = setup(*m, m->info().name);
    RenderRequest q = request_for(s, 8, 8);
    q.tolerance = 0;
    EXPECT_THROW(m->render(*s.prepared, q), InputError) << m->info().name;
  }
}

// Cancelled from inside (after the first finished row): the render throws Cancelled, and at most
// one row per worker thread (those already started) is finished after the token was set.
TEST(MethodRegistry, ACancelledRenderStopsAtOnceAndReturnsNothing) {
  const int threads = std::max(2, omp_get_max_threads());
  for (const Method* m : MethodRegistry::builtin().methods()) {
    const PreparedScene s = setup(*m, m->info().name);
    RenderRequest q = request_for(s, 64, 48);
    render::CancelToken token;
    std::atomic<int> after{0};
    q.control.cancel = &token;
    q.control.progress = [&](std::size_t, std::size_t) {
      if (token.cancelled()) ++after;
      token.cancel();
    };
    EXPECT_THROW(m->render(*s.prepared, q), render::Cancelled) << m->info().name;
    EXPECT_LE(after.load(), threads) << m->info().name;
  }
}

TEST(MethodRegistry, ImagesDoNotDependOnTheThreadCount) {
  const int saved = omp_get_max_threads();
  for (const Method* m : MethodRegistry::builtin().methods()) {
    const PreparedScene s = setup(*m, m->info().name);
    const RenderRequest q = request_for(s, 20, 14);
    omp_set_num_threads(1);
    const render::Image one = m->render(*s.prepared, q).image;
    omp_set_num_threads(2);
    const render::Image two = m->render(*s.prepared, q).image;
    ASSERT_EQ(one.layer_names(), two.layer_names()) << m->info().name;
    for (const std::string& layer : one.layer_names())
      EXPECT_EQ(one.layer(layer), two.layer(layer)) << m->info().name << " " << layer;
  }
  omp_set_num_threads(saved);
}

// The registry renders exactly what the recon-level image functions render (it adds no
// arithmetic of its own), and certified pixels contain the single-ray answer's interval.
TEST(MethodRegistry, RendersWhatTheCastersCast) {
  for (const Method* m : MethodRegistry::builtin().methods()) {
    if (!m->info().single_rays) continue;
    const PreparedScene s = setup(*m, m->info().name);
    const RenderRequest q = request_for(s, 10, 8);
    const render::Image image = m->render(*s.prepared, q).image;
    for (int y = 0; y < q.height; y += 3)
      for (int x = 0; x < q.width; x += 3) {
        const render::CertifiedRay r =
            m->cast(*s.prepared, q.camera.pixel_ray(x, y, q.width, q.height), q.tolerance, q.rule);
        if (m->info().certified) {
          EXPECT_LE(image.at("lower", x, y), r.intensity.upper) << m->info().name;
          EXPECT_GE(image.at("upper", x, y), r.intensity.lower) << m->info().name;
        } else {
          EXPECT_EQ(image.at("estimate", x, y), static_cast<float>(r.intensity.estimate))
              << m->info().name << " " << x << "," << y;
        }
      }
  }
}

void expect_same_image(const render::Image& registry, const render::Image& direct,
                       const std::string& what) {
  ASSERT_EQ(registry.layer_names(), direct.layer_names()) << what;
  for (const std::string& layer : direct.layer_names())
    EXPECT_EQ(registry.layer(layer), direct.layer(layer)) << what << " " << layer;
}

// The benchmarks (bench/aeb_bench.cpp, cyl_bench.cpp, raycast_bench.cpp) render through the
// registry where a method renders the image they measured with the recon-level call before:
// every layer the same, bit for bit, with the knobs they set (a pc world step, a cylpc
// MethodDefaults::step_world) and the library's default options otherwise.
TEST(MethodRegistry, BenchmarkCasesRenderWhatTheDirectCallsRendered) {
  const MethodRegistry& registry = MethodRegistry::builtin();
  const int w = 20, h = 14;
  const double tolerance = 1e-3;
  const auto through = [&](const Scene& scene, const std::string& name, const MethodSpec& spec,
                           const MethodDefaults& defaults, const render::Camera& camera) {
    const Method& m = *registry.find(name);
    const auto prepared = m.prepare(scene, spec, defaults);
    RenderRequest q(camera, w, h);
    q.tolerance = tolerance;
    return m.render(*prepared, q).image;
  };
  {
    const grid::RectVolume& volume = volumes().rectilinear;
    const Scene scene(volume);
    const render::Camera camera = render::Camera::parse("", scene.bounds(), double(w) / h);
    expect_same_image(through(scene, "cp", registry.find("cp")->parse("cp"), {}, camera),
                      recon::render_cp(volume, camera, w, h, recon::CpOptions{tolerance}), "cp");
    for (const double step : {0.5, 0.1, 0.75}) {
      MethodSpec spec = registry.find("pc")->parse("pc");
      spec.knobs.emplace_back("step", step);
      expect_same_image(through(scene, "pc", spec, {}, camera),
                        recon::render_pc(volume, camera, w, h, render::PcOptions{step}), "pc");
    }
    recon::RectHierarchy::Options balanced;
    balanced.adaptive_planes = false;
    const recon::RectHierarchy hierarchy(volume, balanced);
    recon::AebOptions aeb;
    aeb.tolerance = tolerance;
    expect_same_image(through(scene, "aeb", registry.find("aeb")->parse("aeb"), {}, camera),
                      recon::render_aeb(hierarchy, camera, w, h, aeb), "aeb");
    expect_same_image(through(scene, "ftb", registry.find("ftb")->parse("ftb"), {}, camera),
                      recon::render_ftb(hierarchy, camera, w, h, recon::FtbOptions{tolerance}),
                      "ftb");
  }
  {
    const grid::CylindricalVolume& volume = volumes().cylindrical;
    const Scene scene(volume);
    const recon::CylField field(volume);
    const render::Camera camera = render::Camera::parse("", scene.bounds(), double(w) / h);
    expect_same_image(through(scene, "cylcp", registry.find("cylcp")->parse("cylcp"), {}, camera),
                      recon::render_cylcp(field, camera, w, h, recon::CylCpOptions{tolerance}),
                      "cylcp");
    for (const double fraction : {1.0, 0.5, 0.1}) {
      MethodDefaults defaults;
      defaults.step_world = volume.grid().dr * fraction;
      expect_same_image(
          through(scene, "cylpc", registry.find("cylpc")->parse("cylpc"), defaults, camera),
          recon::render_cylpc(field, camera, w, h, render::PcOptions{defaults.step_world}),
          "cylpc");
    }
  }
}

}  // namespace
}  // namespace echo4d::methods
