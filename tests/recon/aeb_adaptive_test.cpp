// AEB and FTB over the adaptive hierarchy (RectHierarchy::Options::adaptive_planes) against the
// long-double exact-line reference of ray_reference.h: every intermediate interval (the
// observer's) and the final one must contain the reference, with no slack, and the final one
// must meet the tolerance. Volumes: random (rough), piecewise linear with kinks on and between
// sample planes (the data the adaptive planes are for, so nodes are exactly affine and the
// first-order and ratio bounds are at their tightest), and the cloud scene. The same checks for
// the balanced hierarchy are in aeb_test.cpp.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_hierarchy.h"
#include "tests/random_uniform.h"
#include "tests/recon/ray_reference.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::recon {
namespace {

constexpr unsigned kSeed = 9091u;

using testing::uniform;

// Random dims (3..14 per axis); either rough random samples with empty regions, or a piecewise
// linear field: σ = base + Σ slope·|x_a − p| and ε = ratio·σ or its own kinks.
grid::RectVolume make_volume(std::mt19937& rng, bool kinked) {
  const std::array<int, 3> dims{3 + static_cast<int>(rng() % 12), 3 + static_cast<int>(rng() % 12),
                                3 + static_cast<int>(rng() % 12)};
  grid::RectVolume v(dims, Eigen::Vector3d(uniform(rng, -2, 2), 0, 1),
                     Eigen::Vector3d(uniform(rng, 0.5, 2), uniform(rng, 0.5, 2), 1));
  struct Kink {
    int axis;
    double at, slope;
  };
  std::vector<Kink> kinks;
  for (int n = 1 + static_cast<int>(rng() % 4); n > 0; --n) {
    const int axis = static_cast<int>(rng() % 3);
    const double at = rng() % 4 == 0
                          ? uniform(rng, 0, dims[axis] - 1)
                          : static_cast<double>(rng() % static_cast<unsigned>(dims[axis]));
    kinks.push_back({axis, at, uniform(rng, -0.3, 0.5)});
  }
  const double ratio = uniform(rng, 0.1, 3);
  const bool proportional = rng() % 2 == 0;
  const double empty_below = uniform(rng, 0, 0.5);
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        if (!kinked) {
          const double u = uniform(rng, 0, 1);
          v.set(i, j, k, u < empty_below ? 0 : uniform(rng, 0, 2),
                u < empty_below ? 0 : uniform(rng, 0, 1));
          continue;
        }
        const Eigen::Vector3d p(i, j, k);
        double s = 0.2;
        for (const Kink& c : kinks) s += c.slope * std::fabs(p[c.axis] - c.at);
        s = std::max(0.0, s);
        const double e = proportional ? ratio * s : std::max(0.0, 0.5 - 0.1 * std::fabs(p[0] - 2));
        v.set(i, j, k, s, e);
      }
  return v;
}

render::Ray random_ray(std::mt19937& rng, const grid::RectVolume& v, bool axis_aligned) {
  const Eigen::AlignedBox3d box = v.bounds();
  const Eigen::Vector3d size = box.sizes();
  Eigen::Vector3d target;
  for (int a = 0; a < 3; ++a) target[a] = box.min()[a] + uniform(rng, 0, 1) * size[a];
  render::Ray ray;
  Eigen::Vector3d d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
  if (axis_aligned) {
    const int axis = static_cast<int>(rng() % 3);
    d = Eigen::Vector3d::Zero();
    d[axis] = rng() % 2 ? 1 : -1;
  }
  d.normalize();
  ray.origin = target - 2 * size.norm() * d;
  ray.direction = d;
  return ray;
}

struct Variant {
  const char* name;
  AebOptions aeb;
  bool ftb = false;
};

std::vector<Variant> variants() {
  AebOptions thesis;
  thesis.leaf_precision = LeafPrecision::full;
  thesis.whole_levels = 0;
  thesis.reuse_pattern = false;
  thesis.first_order = false;
  thesis.emission_ratio = false;
  AebOptions own_models;
  own_models.implicit_models = true;
  AebOptions no_whole;
  no_whole.whole_levels = 0;
  return {{"aeb_default", AebOptions{}},
          {"aeb_thesis", thesis},
          {"aeb_own_models", own_models},
          {"aeb_whole0", no_whole},
          {"ftb", AebOptions{}, true}};
}

// Runs the variant with an observer that checks every intermediate interval.
render::CertifiedRay run_checked(const RectHierarchy& h, const render::Ray& ray,
                                 const testing::RefIntegral& ref, double tolerance,
                                 const Variant& variant, const std::string& where) {
  int step = 0;
  const BracketObserver observer = [&](const render::Composite& c) {
    ++step;
    ASSERT_LE(c.intensity.lower, ref.intensity) << where << " step " << step;
    ASSERT_GE(c.intensity.upper, ref.intensity) << where << " step " << step;
    if (!variant.ftb) {
      ASSERT_LE(c.transparency.lower, ref.transparency) << where << " step " << step;
      ASSERT_GE(c.transparency.upper, ref.transparency) << where << " step " << step;
    }
  };
  if (variant.ftb) {
    FtbOptions o;
    o.tolerance = tolerance;
    return cast_ftb(h, ray, o, &observer);
  }
  AebOptions o = variant.aeb;
  o.tolerance = tolerance;
  return cast_aeb(h, ray, o, &observer);
}

TEST(AebAdaptive, EveryIntervalEnclosesReference) {
  std::mt19937 rng(kSeed);
  RectHierarchy::Options adaptive;
  adaptive.adaptive_planes = true;
  const std::vector<Variant> all = variants();
  long checked = 0;
  for (int trial = 0; trial < 120; ++trial) {
    const grid::RectVolume v = make_volume(rng, trial % 3 != 0);
    const RectHierarchy h(v, adaptive);
    for (int r = 0; r < 3; ++r) {
      const render::Ray ray = random_ray(rng, v, r == 2);
      const testing::RefIntegral ref = testing::reference_integral(v, ray);
      const double tolerance = std::pow(10.0, uniform(rng, -8, -1));
      for (const Variant& variant : all) {
        const std::string where = "seed " + std::to_string(kSeed) + " trial " +
                                  std::to_string(trial) + " ray " + std::to_string(r) + " " +
                                  variant.name +
                                  " (replay: --gtest_filter=AebAdaptive.EveryInterval*)";
        const render::CertifiedRay result = run_checked(h, ray, ref, tolerance, variant, where);
        if (HasFatalFailure()) return;
        ++checked;
        ASSERT_TRUE(result.met) << where << " width " << result.intensity.width();
        ASSERT_LE(result.intensity.lower, ref.intensity) << where;
        ASSERT_GE(result.intensity.upper, ref.intensity) << where;
      }
    }
  }
  EXPECT_EQ(checked, 120 * 3 * 5);
}

// The cloud scene (the adaptive layout's target): the same checks on rays through its bars and
// its cloud, at the tolerances of issue 5's ladder.
TEST(AebAdaptive, CloudSceneEnclosesReference) {
  std::mt19937 rng(kSeed + 1);
  const grid::RectVolume v = cloud_grid_scene(32);
  RectHierarchy::Options adaptive;
  adaptive.adaptive_planes = true;
  const RectHierarchy h(v, adaptive);
  const std::vector<Variant> all = variants();
  for (int r = 0; r < 24; ++r) {
    const render::Ray ray = random_ray(rng, v, r % 4 == 3);
    const testing::RefIntegral ref = testing::reference_integral(v, ray);
    const double tolerance = static_cast<double>(ref.intensity) * (r % 2 ? 0.01 : 0.2) + 1e-9;
    for (const Variant& variant : all) {
      const std::string where = "seed " + std::to_string(kSeed + 1) + " ray " + std::to_string(r) +
                                " " + variant.name +
                                " (replay: --gtest_filter=AebAdaptive.CloudScene*)";
      const render::CertifiedRay result = run_checked(h, ray, ref, tolerance, variant, where);
      if (HasFatalFailure()) return;
      ASSERT_TRUE(result.met) << where;
      ASSERT_LE(result.intensity.lower, ref.intensity) << where;
      ASSERT_GE(result.intensity.upper, ref.intensity) << where;
    }
  }
}

}  // namespace
}  // namespace echo4d::recon
