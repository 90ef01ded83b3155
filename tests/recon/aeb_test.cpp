// AEB and FTB against independent answers: the long-double Gauss–Legendre ray reference of
// tests/recon/ray_reference.h (brute-force plane crossings, no shared code) must lie inside the
// ray's interval at EVERY step of refinement (through the observer), for every variant; the
// final intervals must meet the tolerance and agree with cp; closed forms for constant volumes;
// missing rays; images that do not depend on the thread count; progressive passes that stay
// certified and end at the requested relative tolerance.
//
// No slack against the reference: every interval (intermediate ones too) must contain the
// integral along the exact ray, which AEB and FTB certify by widening their path bounds with the
// geometry allowance (recon/rectilinear/rect_traversal.h); the long-double reference is exact to
// ~1e-19.
#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_raycast.h"
#include "recon/rectilinear/rect_traversal.h"
#include "tests/random_uniform.h"
#include "tests/recon/ray_reference.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::recon {
namespace {

constexpr unsigned kSeed = 31337u;

using testing::uniform;

// Random volume: smooth blobs plus noise, empty regions, varied density (optical depths from
// clear to opaque), anisotropic spacing.
grid::RectVolume random_volume(std::mt19937& rng) {
  const std::array<int, 3> dims{3 + static_cast<int>(rng() % 10), 3 + static_cast<int>(rng() % 10),
                                3 + static_cast<int>(rng() % 10)};
  const Eigen::Vector3d spacing(uniform(rng, 0.5, 1.5), uniform(rng, 0.5, 1.5),
                                uniform(rng, 0.5, 1.5));
  grid::RectVolume v(dims, Eigen::Vector3d(uniform(rng, -2, 2), uniform(rng, -2, 2), 0), spacing);
  const double density = std::pow(10.0, uniform(rng, -2, 0.5));
  const double empty_below = uniform(rng, -0.5, 0.5);
  // Noise from 1e-4 (nearly smooth: PCB bounds of small nodes are then tight, so a bound that is
  // slightly too narrow is caught) to 0.3 (rough).
  const double noise = std::pow(10.0, uniform(rng, -4, -0.5));
  const double slope = uniform(rng, 0, 2);  // from near-constant to strongly varying
  const Eigen::Vector3d c(uniform(rng, 0, dims[0]), uniform(rng, 0, dims[1]),
                          uniform(rng, 0, dims[2]));
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const double r = (Eigen::Vector3d(i, j, k) - c).norm() / dims[0];
        const double field = std::exp(-slope * r * r) * (1 + noise * uniform(rng, -1, 1));
        if (field < empty_below) {
          v.set(i, j, k, 0, 0);
        } else {
          v.set(i, j, k, density * field * (1 + noise * uniform(rng, -1, 1)),
                field * (1 + noise * uniform(rng, -1, 1)));
        }
      }
  return v;
}

enum class RayKind { through, axis_aligned, in_plane, inside, missing };

render::Ray random_ray(std::mt19937& rng, const grid::RectVolume& v, RayKind kind) {
  const Eigen::AlignedBox3d box = v.bounds();
  const Eigen::Vector3d size = box.sizes(), centre = box.center();
  const auto inside_point = [&] {
    return Eigen::Vector3d(box.min().x() + uniform(rng, 0, 1) * size.x(),
                           box.min().y() + uniform(rng, 0, 1) * size.y(),
                           box.min().z() + uniform(rng, 0, 1) * size.z());
  };
  render::Ray ray;
  switch (kind) {
    case RayKind::through: {
      Eigen::Vector3d d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      d.normalize();
      const Eigen::Vector3d target = inside_point();
      ray.origin = target - 2 * size.norm() * d;
      ray.direction = d;
      break;
    }
    case RayKind::axis_aligned:
    case RayKind::in_plane: {
      const int axis = static_cast<int>(rng() % 3);
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d[axis] = rng() % 2 ? 1 : -1;
      ray.origin = inside_point();
      if (kind == RayKind::in_plane) {
        // Exactly on grid planes of the two other axes (a cell edge).
        for (int a = 0; a < 3; ++a) {
          if (a == axis) continue;
          const int m = static_cast<int>(rng() % static_cast<unsigned>(v.dims()[a]));
          ray.origin[a] = v.origin()[a] + m * v.spacing()[a];
        }
      }
      ray.origin[axis] = d[axis] > 0 ? box.min()[axis] - 1 : box.max()[axis] + 1;
      ray.direction = d;
      break;
    }
    case RayKind::inside: {
      Eigen::Vector3d d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      ray.origin = inside_point();
      ray.direction = d.normalized();
      break;
    }
    case RayKind::missing: {
      Eigen::Vector3d d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      d.normalize();
      // From outside, pointing away from the box.
      ray.origin = centre + (size.norm() + 1) * d;
      ray.direction = d;
      break;
    }
  }
  return ray;
}

const char* kind_name(RayKind k) {
  switch (k) {
    case RayKind::through:
      return "through";
    case RayKind::axis_aligned:
      return "axis_aligned";
    case RayKind::in_plane:
      return "in_plane";
    case RayKind::inside:
      return "inside";
    case RayKind::missing:
      return "missing";
  }
  return "?";
}

struct Variant {
  std::string name;
  AebOptions aeb;
  bool ftb = false;
  FtbOptions ftb_options;
};

std::vector<Variant> variants() {
  std::vector<Variant> out;
  const auto add = [&](const char* name, const AebOptions& aeb, bool ftb = false,
                       const FtbOptions& ftb_options = FtbOptions{}) {
    out.push_back(Variant{name, aeb, ftb, ftb_options});
  };
  AebOptions thesis;
  thesis.leaf_precision = LeafPrecision::full;
  thesis.whole_levels = 0;
  thesis.reuse_pattern = false;
  thesis.first_order = false;  // the thesis's PCB only
  thesis.emission_ratio = false;
  thesis.transparency_walk = false;
  add("aeb_thesis", thesis);
  AebOptions defaults;  // the kept combination
  add("aeb_default", defaults);
  AebOptions adaptive;
  adaptive.whole_levels = 0;
  adaptive.reuse_pattern = false;
  add("aeb_adaptive", adaptive);
  AebOptions cost = adaptive;
  cost.cost_aware = true;
  add("aeb_cost_aware", cost);
  AebOptions whole = adaptive;
  whole.whole_levels = 2;
  add("aeb_whole2", whole);
  AebOptions pcb_rule = adaptive;
  pcb_rule.rule = render::Rule::trapezoid;
  add("aeb_trapezoid", pcb_rule);
  AebOptions zero = defaults;  // without the first-order transparency bounds
  zero.first_order = false;
  add("aeb_zero_order", zero);
  AebOptions first_thesis = thesis;  // first-order bounds with machine-precision leaves
  first_thesis.first_order = true;
  add("aeb_thesis_first_order", first_thesis);
  AebOptions ratio_thesis = thesis;  // ratio bounds with machine-precision leaves, no T models
  ratio_thesis.emission_ratio = true;
  add("aeb_thesis_ratio", ratio_thesis);
  AebOptions own_models = defaults;  // implicit nodes fit their own σ models
  own_models.implicit_models = true;
  add("aeb_own_models", own_models);
  AebOptions no_ratio = defaults;
  no_ratio.emission_ratio = false;
  add("aeb_no_ratio", no_ratio);
  AebOptions no_walk = defaults;
  no_walk.transparency_walk = false;
  add("aeb_no_walk", no_walk);
  AebOptions walk_zero = zero;  // walks with constant bounds and cells only (no σ models)
  walk_zero.whole_levels = 0;
  walk_zero.reuse_pattern = false;
  add("aeb_walk_zero_order", walk_zero);
  add("ftb", AebOptions{}, true);
  FtbOptions ftb_first;
  ftb_first.first_order = true;
  add("ftb_first_order", AebOptions{}, true, ftb_first);
  return out;
}

// Runs `variant` on the ray, asserting through the observer that every intermediate interval
// (intensity; transparency too for AEB, FTB bounds only the part it has integrated) contains the
// reference. The caller checks the returned final result.
render::CertifiedRay run_checked(const RectHierarchy& h, const render::Ray& ray,
                                 const testing::RefIntegral& ref, double tolerance,
                                 const Variant& variant, const std::string& where,
                                 int& checked_steps, RefinementPattern* pattern = nullptr) {
  int step = 0;
  const BracketObserver observer = [&](const render::Composite& c) {
    ++step;
    ++checked_steps;
    ASSERT_LE(c.intensity.lower, ref.intensity) << where << " step " << step;
    ASSERT_GE(c.intensity.upper, ref.intensity) << where << " step " << step;
    ASSERT_LE(c.intensity.lower, c.intensity.upper) << where;
    if (!variant.ftb) {
      ASSERT_LE(c.transparency.lower, ref.transparency) << where << " step " << step;
      ASSERT_GE(c.transparency.upper, ref.transparency) << where << " step " << step;
    }
  };
  if (variant.ftb) {
    FtbOptions options = variant.ftb_options;
    options.tolerance = tolerance;
    return cast_ftb(h, ray, options, &observer);
  }
  AebOptions options = variant.aeb;
  options.tolerance = tolerance;
  return cast_aeb(h, ray, options, &observer, pattern);
}

// The random cases of the step-by-step tests: 60 volumes from `make_volume`, each with a
// hierarchy (balanced of random implicit depth on even trials, data-adaptive on odd ones) and one
// ray of every kind at a random tolerance.
template <class MakeVolume, class Body>
void for_each_case(std::mt19937& rng, MakeVolume make_volume, Body body) {
  const RayKind kinds[] = {RayKind::through, RayKind::axis_aligned, RayKind::in_plane,
                           RayKind::inside, RayKind::missing};
  for (int trial = 0; trial < 60; ++trial) {
    const grid::RectVolume v = make_volume(rng);
    // Both layouts: the balanced one (at a random implicit depth) and the data-adaptive one.
    RectHierarchy::Options options;
    options.implicit_levels = static_cast<int>(rng() % 4);
    options.adaptive_planes = trial % 2 == 1;
    const RectHierarchy h(v, options);
    for (const RayKind kind : kinds) {
      const render::Ray ray = random_ray(rng, v, kind);
      const testing::RefIntegral ref = testing::reference_integral(v, ray);
      const double tolerance = std::pow(10.0, uniform(rng, -8, -1));
      body(trial, h, kind, ray, ref, tolerance);
    }
  }
}

// Every step's interval must contain the reference; the last must meet the tolerance.
TEST(Aeb, EveryIntermediateIntervalEnclosesReference) {
  std::mt19937 rng(kSeed);
  const std::vector<Variant> all = variants();
  int checked_steps = 0;
  for_each_case(
      rng, [](std::mt19937& r) { return random_volume(r); },
      [&](int trial, const RectHierarchy& h, RayKind kind, const render::Ray& ray,
          const testing::RefIntegral& ref, double tolerance) {
        for (const Variant& variant : all) {
          const std::string where =
              "seed " + std::to_string(kSeed) + " trial " + std::to_string(trial) + " ray " +
              kind_name(kind) + " variant " + variant.name +
              " (replay: --gtest_filter=Aeb.EveryIntermediateIntervalEnclosesReference)";
          const render::CertifiedRay result =
              run_checked(h, ray, ref, tolerance, variant, where, checked_steps);
          ASSERT_TRUE(result.met) << where << " width " << result.intensity.width() << " tol "
                                  << tolerance;
          ASSERT_LE(result.intensity.lower, ref.intensity) << where;
          ASSERT_GE(result.intensity.upper, ref.intensity) << where;
          ASSERT_LE(result.intensity.lower, result.intensity.estimate) << where;
          ASSERT_LE(result.intensity.estimate, result.intensity.upper) << where;
          if (kind == RayKind::missing) {
            EXPECT_EQ(result.intensity.upper, 0) << where;
            EXPECT_EQ(result.quadratures, 0) << where;
          }
        }
      });
  EXPECT_GT(checked_steps, 10000);  // the observer really saw many intermediate steps
}

// A smooth absorber for the first-order bounds: σ affine plus noise from 0 to 10% (and a kink in
// some volumes), emission zero on one side of a plane (so the first-order T is what bounds
// those segments: I = 0 exactly) and a blob on the other.
grid::RectVolume near_affine_volume(std::mt19937& rng) {
  const std::array<int, 3> dims{3 + static_cast<int>(rng() % 14), 3 + static_cast<int>(rng() % 14),
                                3 + static_cast<int>(rng() % 14)};
  const Eigen::Vector3d spacing(uniform(rng, 0.5, 1.5), uniform(rng, 0.5, 1.5),
                                uniform(rng, 0.5, 1.5));
  grid::RectVolume v(dims, Eigen::Vector3d(uniform(rng, -2, 2), uniform(rng, -2, 2), 0), spacing);
  const double density = std::pow(10.0, uniform(rng, -1.5, 0.5));
  const Eigen::Vector3d g(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
  const double base = g.cwiseAbs().dot(Eigen::Vector3d(dims[0], dims[1], dims[2]));
  const double noise = rng() % 3 == 0 ? 0 : std::pow(10.0, uniform(rng, -6, -1));
  const bool kink = rng() % 4 == 0;
  const double kink_at = uniform(rng, 0, dims[0]);
  const int dark_axis = static_cast<int>(rng() % 3);
  const double dark_below = uniform(rng, 0, dims[dark_axis]);
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const Eigen::Vector3d p(i, j, k);
        double s = base + g.dot(p) + (kink ? 2 * std::max(0.0, i - kink_at) : 0);
        s *= density / (1 + base) * (1 + noise * uniform(rng, -1, 1));
        const double e =
            p[dark_axis] < dark_below
                ? 0
                : std::exp(-(p - 0.5 * Eigen::Vector3d(dims[0], dims[1], dims[2])).squaredNorm() /
                           50);
        v.set(i, j, k, s, e);
      }
  return v;
}

// Shared by the tests of one extra bound (first-order T, ratio I): every step of every variant
// that `uses` selects, on volumes from `make_volume`; then the root's interval (no refinement)
// with the bound (the defaults) against without it (`disable`): never wider, and under half as
// wide on at least a quarter of the rays (the bound is used, not just valid). `width` picks the
// interval the bound tightens.
template <class MakeVolume, class Uses, class Disable, class Width>
void check_extra_bound(unsigned seed, const std::string& test, MakeVolume make_volume, Uses uses,
                       Disable disable, Width width) {
  std::mt19937 rng(seed);
  std::vector<Variant> all;
  for (const Variant& variant : variants())
    if (uses(variant)) all.push_back(variant);
  ASSERT_GE(all.size(), 3u);
  int checked_steps = 0, tighter = 0, rays = 0;
  for_each_case(rng, make_volume,
                [&](int trial, const RectHierarchy& h, RayKind kind, const render::Ray& ray,
                    const testing::RefIntegral& ref, double tolerance) {
                  for (const Variant& variant : all) {
                    const std::string where = "seed " + std::to_string(seed) + " trial " +
                                              std::to_string(trial) + " ray " + kind_name(kind) +
                                              " variant " + variant.name +
                                              " (replay: --gtest_filter=Aeb." + test + ")";
                    const render::CertifiedRay result =
                        run_checked(h, ray, ref, tolerance, variant, where, checked_steps);
                    ASSERT_TRUE(result.met) << where;
                    ASSERT_LE(result.intensity.lower, ref.intensity) << where;
                    ASSERT_GE(result.intensity.upper, ref.intensity) << where;
                  }
                  if (kind == RayKind::missing) return;
                  AebOptions with, without;
                  with.tolerance = without.tolerance = 1e300;  // no refinement: the root's bounds
                  disable(without);
                  const render::CertifiedRay a = cast_aeb(h, ray, with),
                                             b = cast_aeb(h, ray, without);
                  ASSERT_LE(width(a), width(b)) << "seed " << seed << " trial " << trial;
                  ++rays;
                  tighter += width(a) < 0.5 * width(b) ? 1 : 0;
                });
  EXPECT_GT(checked_steps, 10000);
  EXPECT_GT(tighter, rays / 4) << test << ": the bound is rarely tighter than PCB";
}

// The first-order transparency bounds at every step, on fields where they are the binding ones;
// the root's transparency interval must also be narrower than PCB's alone on an affine field.
TEST(Aeb, FirstOrderIntermediateIntervalsEncloseReference) {
  check_extra_bound(
      kSeed + 6, "FirstOrderIntermediateIntervalsEncloseReference",
      [](std::mt19937& r) { return near_affine_volume(r); },
      [](const Variant& v) { return v.ftb ? v.ftb_options.first_order : v.aeb.first_order; },
      [](AebOptions& o) { o.first_order = false; },
      [](const render::CertifiedRay& r) { return r.transparency.width(); });
}

// Emission that follows absorption, as in the cloud scene's grid bars: ε = k·σ·(1 + noise)
// with k slowly varying, σ from clear to very dense (optical depths up to ~300 across the
// volume), slabs where σ and ε step from 0 together, empty regions, and in some volumes samples
// with ε > 0 = σ (no finite ratio) or an absorber without emission.
grid::RectVolume ratio_volume(std::mt19937& rng) {
  const std::array<int, 3> dims{3 + static_cast<int>(rng() % 12), 3 + static_cast<int>(rng() % 12),
                                3 + static_cast<int>(rng() % 12)};
  const Eigen::Vector3d spacing(uniform(rng, 0.5, 1.5), uniform(rng, 0.5, 1.5),
                                uniform(rng, 0.5, 1.5));
  grid::RectVolume v(dims, Eigen::Vector3d(uniform(rng, -2, 2), uniform(rng, -2, 2), 0), spacing);
  const double density = std::pow(10.0, uniform(rng, -2.5, 1.5));
  const double k0 = std::pow(10.0, uniform(rng, -1.5, 0.5)), k_slope = uniform(rng, -0.05, 0.05);
  const double noise = rng() % 3 == 0 ? 0 : std::pow(10.0, uniform(rng, -8, -1));
  const int axis = static_cast<int>(rng() % 3);
  const double period = uniform(rng, 2, 6), duty = uniform(rng, 0.2, 0.8);
  const bool odd = rng() % 4 == 0;
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const std::array<int, 3> p{i, j, k};
        const bool on = std::fmod(p[axis] + 0.5, period) < duty * period;
        double sigma = on ? density * (1 + 0.3 * uniform(rng, -1, 1)) : 0;
        double emission = sigma * k0 * (1 + k_slope * j) * (1 + noise * uniform(rng, -1, 1));
        if (odd && rng() % 19 == 0) emission = sigma == 0 ? 0.3 : 0;
        v.set(i, j, k, sigma, emission);
      }
  return v;
}

// The ratio intensity bounds at every step, on fields where they bind; the root's intensity
// interval with them must also be narrower than PCB's alone.
TEST(Aeb, RatioIntermediateIntervalsEncloseReference) {
  check_extra_bound(
      kSeed + 8, "RatioIntermediateIntervalsEncloseReference",
      [](std::mt19937& r) { return ratio_volume(r); },
      [](const Variant& v) { return !v.ftb && v.aeb.emission_ratio; },
      [](AebOptions& o) { o.emission_ratio = false; },
      [](const render::CertifiedRay& r) { return r.intensity.width(); });
}

// Where the transparency walk applies: slabs (along a random axis) that are empty, absorb
// without emitting (σ affine, with a kink, a bilinear term or noise in some), emit with a
// constant albedo (ε = k·σ exactly, σ varying, stepping from 0 together as the cloud scene's bars
// do), are constant (σ = c, ε = k·c: the bars' cores), or emit with a noisy albedo (the walk
// must not apply there: the ratio bounds are wide).
grid::RectVolume walk_volume(std::mt19937& rng) {
  const std::array<int, 3> dims{3 + static_cast<int>(rng() % 12), 3 + static_cast<int>(rng() % 12),
                                3 + static_cast<int>(rng() % 12)};
  const Eigen::Vector3d spacing(uniform(rng, 0.5, 1.5), uniform(rng, 0.5, 1.5),
                                uniform(rng, 0.5, 1.5));
  grid::RectVolume v(dims, Eigen::Vector3d(uniform(rng, -2, 2), uniform(rng, -2, 2), 0), spacing);
  const int axis = static_cast<int>(rng() % 3);
  const double density = std::pow(10.0, uniform(rng, -2.5, 1));
  const Eigen::Vector3d g(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
  const double base = g.cwiseAbs().dot(Eigen::Vector3d(dims[0], dims[1], dims[2]));
  const double kink_at = uniform(rng, 0, dims[(axis + 1) % 3]);
  const double noise = rng() % 2 ? 0 : std::pow(10.0, uniform(rng, -6, -2));
  // In half the volumes a bilinear term across two axes (the cloud's soft faces: a ramp times a
  // gradient), which only a multilinear model fits.
  const double bilinear = rng() % 2 ? 0 : uniform(rng, 0.05, 0.5);
  std::vector<int> slab_type(static_cast<std::size_t>(dims[axis]));
  std::vector<double> albedo(slab_type.size());
  for (std::size_t n = 0; n < slab_type.size();) {  // runs of 1–4 samples of one type
    const int type = static_cast<int>(rng() % 5);
    const double k = std::pow(10.0, uniform(rng, -1.5, 0.5));
    for (int run = 1 + static_cast<int>(rng() % 4); run > 0 && n < slab_type.size(); --run, ++n) {
      slab_type[n] = type;
      albedo[n] = k;
    }
  }
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const std::array<int, 3> p{i, j, k};
        const std::size_t slab = static_cast<std::size_t>(p[axis]);
        const double kink = std::max(0.0, p[(axis + 1) % 3] - kink_at);
        const double sigma = density / (1 + base) *
                             (base + g.dot(Eigen::Vector3d(i, j, k)) + 2 * kink +
                              bilinear * p[axis] * p[(axis + 2) % 3]) *
                             (1 + noise * uniform(rng, -1, 1));
        switch (slab_type[slab]) {
          case 0:
            v.set(i, j, k, 0, 0);
            break;
          case 1:
            v.set(i, j, k, sigma, 0);
            break;
          case 2:
            v.set(i, j, k, sigma, albedo[slab] * sigma);
            break;
          case 3:
            v.set(i, j, k, density, albedo[slab] * density);
            break;
          default:
            v.set(i, j, k, sigma, albedo[slab] * sigma * (1 + 0.3 * uniform(rng, 0, 1)));
            break;
        }
      }
  return v;
}

// The transparency walk at every step of every variant that walks, against the long-double
// reference (no slack), and it is really used: it bounds many pieces and spares quadratures
// against the same variants without it (on these small volumes, 3–14 cells a side with slabs
// of 1–4 samples, about 15% of them: most segments mix slab types until they are small). The
// variants that reuse patterns run each ray again from loose root bounds
// (RefinementPattern::root_walked), as the next ray of a row after a one-walk ray does.
TEST(Aeb, TransparencyWalkIntermediateIntervalsEncloseReference) {
  constexpr unsigned seed = kSeed + 9;
  std::mt19937 rng(seed);
  std::vector<Variant> walking;
  for (const Variant& variant : variants())
    if (!variant.ftb && variant.aeb.transparency_walk) walking.push_back(variant);
  ASSERT_GE(walking.size(), 5u);
  int checked_steps = 0;
  long walked = 0, quadratures_with = 0, quadratures_without = 0, loose_root_walks = 0;
  for_each_case(
      rng, [](std::mt19937& r) { return walk_volume(r); },
      [&](int trial, const RectHierarchy& h, RayKind kind, const render::Ray& ray,
          const testing::RefIntegral& ref, double tolerance) {
        for (const Variant& variant : walking) {
          const std::string where =
              "seed " + std::to_string(seed) + " trial " + std::to_string(trial) + " ray " +
              kind_name(kind) + " variant " + variant.name +
              " (replay: --gtest_filter=Aeb.TransparencyWalkIntermediateIntervalsEncloseReference)";
          const render::CertifiedRay result =
              run_checked(h, ray, ref, tolerance, variant, where, checked_steps);
          ASSERT_TRUE(result.met) << where;
          ASSERT_LE(result.intensity.lower, ref.intensity) << where;
          ASSERT_GE(result.intensity.upper, ref.intensity) << where;
          ASSERT_LE(result.transparency.lower, ref.transparency) << where;
          ASSERT_GE(result.transparency.upper, ref.transparency) << where;
          walked += result.walked;
          quadratures_with += result.quadratures;
          AebOptions without = variant.aeb;
          without.tolerance = tolerance;
          without.transparency_walk = false;
          quadratures_without += cast_aeb(h, ray, without).quadratures;
          // Again as the next ray of a row whose last ray was finished by one root walk: from
          // loose root bounds (RefinementPattern::root_walked), with that ray's pattern.
          if (!variant.aeb.reuse_pattern) continue;
          RefinementPattern pattern;
          AebOptions first = variant.aeb;
          first.tolerance = tolerance;
          cast_aeb(h, ray, first, nullptr, &pattern);
          pattern.root_walked = true;
          const render::CertifiedRay loose = run_checked(
              h, ray, ref, tolerance, variant, where + " (loose root)", checked_steps, &pattern);
          ASSERT_TRUE(loose.met) << where << " (loose root)";
          ASSERT_LE(loose.intensity.lower, ref.intensity) << where << " (loose root)";
          ASSERT_GE(loose.intensity.upper, ref.intensity) << where << " (loose root)";
          ASSERT_LE(loose.transparency.lower, ref.transparency) << where << " (loose root)";
          ASSERT_GE(loose.transparency.upper, ref.transparency) << where << " (loose root)";
          loose_root_walks += loose.refinements == 1 && loose.walked > 0 ? 1 : 0;
        }
      });
  EXPECT_GT(checked_steps, 10000);
  EXPECT_GT(walked, 1000) << "the walk is rarely used";
  EXPECT_LT(quadratures_with, quadratures_without) << "the walk spares no quadratures";
  EXPECT_GT(loose_root_walks, 20) << "rays from loose root bounds rarely finish in one walk";
}

// AEB, FTB and cp (issue 4's certified caster, a separate code path) give overlapping intervals,
// each within its tolerance.
TEST(Aeb, AgreesWithFtbAndCp) {
  std::mt19937 rng(kSeed + 1);
  for (int trial = 0; trial < 80; ++trial) {
    const grid::RectVolume v = random_volume(rng);
    const RectHierarchy h(v);
    const render::Ray ray = random_ray(rng, v, trial % 4 == 0 ? RayKind::inside : RayKind::through);
    const double tolerance = std::pow(10.0, uniform(rng, -9, -2));
    AebOptions options;
    options.tolerance = tolerance;
    const render::CertifiedRay aeb = cast_aeb(h, ray, options);
    const render::CertifiedRay ftb = cast_ftb(h, ray, FtbOptions{tolerance});
    const render::CertifiedRay cp = cast_cp(v, ray, CpOptions{tolerance});
    const std::string where =
        "seed " + std::to_string(kSeed + 1) + " trial " + std::to_string(trial);
    ASSERT_TRUE(aeb.met && ftb.met && cp.met) << where;
    for (const render::Amended& a : {aeb.intensity, ftb.intensity}) {
      EXPECT_LE(a.lower, cp.intensity.upper) << where;
      EXPECT_GE(a.upper, cp.intensity.lower) << where;
      EXPECT_NEAR(a.estimate, cp.intensity.estimate, 2 * tolerance) << where;
    }
  }
}

// Closed form: constant σ, ε along any chord of length L: I = ε/σ·(1 − e^{−σL}).
TEST(Aeb, ConstantVolumeClosedForm) {
  std::mt19937 rng(kSeed + 2);
  for (int trial = 0; trial < 50; ++trial) {
    const double sigma = trial % 5 == 0 ? 0 : uniform(rng, 0.01, 2),
                 emission = uniform(rng, 0.1, 3);
    grid::RectVolume v({9, 7, 12}, Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 1.5, 0.7));
    for (double& s : v.sigma_values()) s = sigma;
    for (double& e : v.emission_values()) e = emission;
    const RectHierarchy h(v);
    const render::Ray ray = random_ray(rng, v, RayKind::through);
    // The chord of the exact ray, from the independent long-double crossings.
    const testing::RefRay cells = testing::reference_cells(v, ray);
    if (!cells.hit) continue;
    const long double length = cells.t_exit - cells.t_enter;
    const long double exact =
        sigma == 0 ? emission * length : emission / sigma * -std::expm1(-sigma * length);
    for (double tolerance : {1e-1, 1e-6, 1e-10}) {
      AebOptions options;
      options.tolerance = tolerance;
      const render::CertifiedRay r = cast_aeb(h, ray, options);
      EXPECT_TRUE(r.met);
      EXPECT_LE(r.intensity.lower, exact) << "trial " << trial << " tol " << tolerance;
      EXPECT_GE(r.intensity.upper, exact) << "trial " << trial << " tol " << tolerance;
    }
    // A constant field is bounded exactly by PCB at the root: no quadrature at all.
    AebOptions loose;
    loose.tolerance = 1e-6 * (1 + static_cast<double>(exact));
    EXPECT_EQ(cast_aeb(h, ray, loose).quadratures, 0) << "trial " << trial;
  }
}

// AEB spends its work where the error is: a bright grid behind a weakly varying absorber needs
// far fewer quadratures than FTB, which has to integrate every cell in front of the grid.
TEST(Aeb, CloudSceneNeedsFewerQuadraturesThanFtb) {
  const grid::RectVolume v = cloud_grid_scene(32);
  const RectHierarchy h(v);
  const render::Camera camera = render::Camera::framing(v.bounds(), 1.0);
  long aeb = 0, ftb = 0;
  for (int y = 2; y < 16; y += 3)
    for (int x = 2; x < 16; x += 3) {
      const render::Ray ray = camera.pixel_ray(x, y, 16, 16);
      AebOptions options;
      options.tolerance = 0.01;
      aeb += cast_aeb(h, ray, options).quadratures;
      ftb += cast_ftb(h, ray, FtbOptions{0.01}).quadratures;
    }
  EXPECT_LT(3 * aeb, ftb) << "aeb " << aeb << " ftb " << ftb;
}

render::Camera test_camera(const grid::RectVolume& v) {
  return render::Camera::perspective(v.bounds().center() + Eigen::Vector3d(3, 5, 30),
                                     v.bounds().center(), Eigen::Vector3d::UnitY(), 30);
}

TEST(Aeb, ImagesDoNotDependOnThreadCount) {
  std::mt19937 rng(kSeed + 3);
  const grid::RectVolume v = random_volume(rng);
  const RectHierarchy h(v);
  const render::Camera camera = test_camera(v);
  AebOptions options;
  options.tolerance = 1e-3;
  options.reuse_pattern = true;
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const render::Image one = render_aeb(h, camera, 24, 20, options);
  const render::Image ftb_one = render_ftb(h, camera, 24, 20, FtbOptions{1e-3});
  omp_set_num_threads(3);
  const render::Image three = render_aeb(h, camera, 24, 20, options);
  const render::Image ftb_three = render_ftb(h, camera, 24, 20, FtbOptions{1e-3});
  omp_set_num_threads(saved);
  for (const char* layer : {"estimate", "lower", "upper", "quadratures"}) {
    EXPECT_EQ(one.layer(layer), three.layer(layer)) << layer;
    EXPECT_EQ(ftb_one.layer(layer), ftb_three.layer(layer)) << layer;
  }
}

// Reusing the neighbour's pattern changes the work, never the guarantee.
TEST(Aeb, PatternReuseKeepsBounds) {
  std::mt19937 rng(kSeed + 4);
  for (int trial = 0; trial < 6; ++trial) {
    const grid::RectVolume v = random_volume(rng);
    const RectHierarchy h(v);
    const render::Camera camera = test_camera(v);
    AebOptions options;
    options.tolerance = std::pow(10.0, uniform(rng, -6, -2));
    options.reuse_pattern = true;
    render::RenderStats stats;
    const render::Image image = render_aeb(h, camera, 12, 12, options, &stats);
    EXPECT_EQ(stats.unmet_pixels, 0);
    for (int y = 0; y < 12; y += 3)
      for (int x = 0; x < 12; x += 2) {
        const testing::RefIntegral ref =
            testing::reference_integral(v, camera.pixel_ray(x, y, 12, 12));
        EXPECT_LE(image.at("lower", x, y), ref.intensity) << "trial " << trial;
        EXPECT_GE(image.at("upper", x, y), ref.intensity) << "trial " << trial;
      }
  }
}

// Progressive passes that continue each pixel's kept span tree (resume_memory > 0, also a
// budget so small that only some pixels keep theirs) against passes that restart: every pass's
// image contains the reference at sampled pixels and meets its tolerance, and each setting gives
// identical passes on 1 and 2 threads (which pixels keep their state does not depend on the
// schedule).
TEST(Aeb, ProgressiveResumeIsCertifiedAndThreadIndependent) {
  std::mt19937 rng(kSeed + 7);
  for (int trial = 0; trial < 3; ++trial) {
    const grid::RectVolume v = trial == 2 ? near_affine_volume(rng) : random_volume(rng);
    const RectHierarchy h(v);
    const render::Camera camera = test_camera(v);
    constexpr int kW = 12, kH = 10;
    for (const std::size_t budget : {std::size_t{0}, std::size_t{64} << 20, std::size_t{6000}}) {
      ProgressiveOptions options;
      options.relative = 0.003;
      options.start_relative = 1.0;
      options.factor = 4;
      options.resume_memory = budget;
      std::vector<std::vector<float>> passes[2];
      long resumed = 0;
      for (int threads = 1; threads <= 2; ++threads) {
        const int saved = omp_get_max_threads();
        omp_set_num_threads(threads);
        render_progressive(
            h, camera, kW, kH, options,
            [&](const render::Image& image, int pass, double tolerance,
                const render::RenderStats& st) {
              const std::string where = "seed " + std::to_string(kSeed + 7) + " trial " +
                                        std::to_string(trial) + " budget " +
                                        std::to_string(budget) + " threads " +
                                        std::to_string(threads) + " pass " + std::to_string(pass);
              EXPECT_EQ(st.unmet_pixels, 0) << where;
              if (threads == 1) resumed += st.resumed;
              for (const char* layer : {"lower", "estimate", "upper"})
                passes[threads - 1].push_back(image.layer(layer));
              for (int y = 0; y < kH; y += 3)
                for (int x = 0; x < kW; x += 2) {
                  const testing::RefIntegral ref =
                      testing::reference_integral(v, camera.pixel_ray(x, y, kW, kH));
                  EXPECT_LE(image.at("lower", x, y), ref.intensity) << where;
                  EXPECT_GE(image.at("upper", x, y), ref.intensity) << where;
                  EXPECT_LE(image.at("error", x, y), tolerance * (1 + 1e-6)) << where;
                }
              return true;
            });
        omp_set_num_threads(saved);
      }
      ASSERT_EQ(passes[0].size(), passes[1].size());
      for (std::size_t p = 0; p < passes[0].size(); ++p)
        EXPECT_EQ(passes[0][p], passes[1][p])
            << "trial " << trial << " budget " << budget << " layer/pass " << p
            << " (replay: --gtest_filter=Aeb.ProgressiveResume*)";
      if (budget == 0) {
        EXPECT_EQ(resumed, 0);
      } else if (budget > 6000) {
        EXPECT_GT(resumed, 0) << "trial " << trial << ": no pixel continued its refinement";
      }
    }
  }
}

TEST(Aeb, ProgressivePassesStayCertifiedAndTighten) {
  std::mt19937 rng(kSeed + 5);
  const grid::RectVolume v = random_volume(rng);
  const RectHierarchy h(v);
  const render::Camera camera = test_camera(v);
  ProgressiveOptions options;
  options.relative = 0.01;
  options.start_relative = 1.0;
  options.factor = 4;
  std::vector<double> tolerances;
  const render::Image final_image = render_progressive(
      h, camera, 10, 10, options,
      [&](const render::Image& image, int pass, double tolerance,
          const render::RenderStats& stats) {
        EXPECT_EQ(pass, static_cast<int>(tolerances.size()));
        tolerances.push_back(tolerance);
        EXPECT_EQ(stats.unmet_pixels, 0) << "pass " << pass;
        for (int y = 0; y < 10; y += 3)
          for (int x = 0; x < 10; x += 3) {
            const testing::RefIntegral ref =
                testing::reference_integral(v, camera.pixel_ray(x, y, 10, 10));
            EXPECT_LE(image.at("lower", x, y), ref.intensity) << "pass " << pass;
            EXPECT_GE(image.at("upper", x, y), ref.intensity) << "pass " << pass;
            EXPECT_LE(image.at("error", x, y), tolerance * (1 + 1e-6)) << "pass " << pass;
          }
        return true;
      });
  ASSERT_GE(tolerances.size(), 3u);  // 1.0 → 0.25 → 0.0625 → 0.015625 → 0.01
  for (std::size_t p = 1; p < tolerances.size(); ++p) EXPECT_LT(tolerances[p], tolerances[p - 1]);
  // The last pass meets the relative target: δ = 1% of a certified lower bound L of the
  // brightest pixel. Every interval is at most δ wide, so that pixel's AEB lower bound is at
  // least L − δ = 0.99·L, hence widest <= δ <= 0.01·brightest / 0.99.
  double brightest = 0, widest = 0;
  for (std::size_t n = 0; n < final_image.pixel_count(); ++n) {
    brightest = std::max(brightest, static_cast<double>(final_image.layer("lower")[n]));
    widest = std::max(widest, static_cast<double>(final_image.layer("error")[n]));
  }
  EXPECT_LE(widest, 0.01 * brightest / 0.99 * (1 + 1e-6) + 1e-300);
}

}  // namespace
}  // namespace echo4d::recon
