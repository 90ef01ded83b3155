// cylaeb against independent answers:
// - the split surfaces: every piece of the refinement by splits alone (cylaeb_partition) lies in
//   its node, checked by brute force — dense sampling of the exact line in long double — for
//   random rays and hard ones (through the axis, in the plane of two half-planes, grazing the
//   axis, tangent to a cylinder, across the φ wrap, along y, on the axis, eye inside);
// - the intervals at EVERY step of refinement (through the observer) contain the independent
//   long-double reference of tests/recon/cyl_reference.h, and the final ones meet the tolerance;
// - agreement with cylcp within the two tolerances; exact zeros for empty volumes and misses;
//   images that do not depend on the thread count.
#include "recon/cylindrical/cyl_aeb.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "tests/recon/cyl_reference.h"

namespace echo4d::recon {
namespace {

using cyl_reference::Real;
constexpr unsigned kSeed = 80917;

grid::CylindricalVolume random_volume(unsigned seed, double sigma_scale, double emission_scale,
                                      double phi0 = 0.3) {
  return cyl_reference::random_volume(cyl_reference::small_grid(phi0), seed, sigma_scale,
                                      emission_scale);
}

render::Ray towards(const Eigen::Vector3d& origin, const Eigen::Vector3d& target) {
  return render::Ray{origin, (target - origin).normalized()};
}

// The hard rays, for a grid with dr = 1.3 (r_2 = 2.6) around y in [−2, 1.6].
std::vector<std::pair<std::string, render::Ray>> hard_rays() {
  return {
      {"through the axis", render::Ray{{-9, 0.1, 0}, {1, 0, 0}}},
      {"through the axis, oblique", towards({-9, -1.5, 4}, {9, 1.2, -4})},
      {"grazing the axis", towards({-9, -1, 1e-6}, {9, 1.2, 1e-6})},
      {"tangent to r_2", render::Ray{{-9, 0.3, 2.6}, {1, 0, 0}}},
      {"along y", render::Ray{{1.1, -5, -2.2}, {0, 1, 0}}},
      {"on the axis", render::Ray{{0, 5, 0}, {0, -1, 0}}},
      {"eye inside", towards({0.7, 0.2, -0.4}, {5, -1, 3})},
      {"across the phi wrap", towards({6, 0.4, -3}, {6, 0.1, 3})},
      {"tangent to the outer cylinder", render::Ray{{-9, 0.3, 6.5}, {1, 0, 0}}},
      {"1e-12 inside r_2", render::Ray{{-9, 0.3, 2.6 - 1e-12}, {1, 0, 0}}},
      {"1e-13 off a half-plane's plane",
       render::Ray{{-9, 0.2, 0}, Eigen::Vector3d(1, 0, 1e-13).normalized()}},
      {"along z through the axis", render::Ray{{0, 0.2, -9}, {0, 0, 1}}},
  };
}

// ---- split surfaces ----

double circular_excess(Real p, int lo, int hi, int n) {
  // How far p lies outside the arc [lo, hi] of a circle of n (0 inside).
  if (p >= lo && p <= hi) return 0;
  Real a = std::fmod(lo - p + 2 * n, static_cast<Real>(n)),
       b = std::fmod(p - hi + 2 * n, static_cast<Real>(n));
  return static_cast<double>(std::min(a, b));
}

void expect_partition(const grid::CylindricalVolume& v, const CylHierarchy& h,
                      const render::Ray& ray, const std::string& label) {
  SCOPED_TRACE(label + ": " + cyl_reference::describe(ray));
  const grid::CylindricalGrid& g = v.grid();
  const CylClip clip = clip_to_cylinder(g, ray);
  for (int max_depth : {2, 5, h.max_depth()}) {
    const std::vector<CylAebPiece> pieces = cylaeb_partition(h, ray, max_depth);
    ASSERT_EQ(pieces.empty(), !clip.hit);
    if (pieces.empty()) continue;
    EXPECT_EQ(pieces.front().t0, clip.t_enter);
    EXPECT_EQ(pieces.back().t1, clip.t_exit);
    for (std::size_t n = 0; n < pieces.size(); ++n) {
      const CylAebPiece& p = pieces[n];
      ASSERT_LT(p.t0, p.t1);
      if (n > 0) {
        ASSERT_EQ(p.t0, pieces[n - 1].t1);
      }
      if (max_depth == h.max_depth()) {
        ASSERT_TRUE(h.box(p.node).is_cell());
      }
      const CellBox b = h.box(p.node);
      // Interior points (away from the ends, whose own rounding the hierarchy's cover allows
      // for) must be in the node's box; 1e-9 index units is far above position rounding
      // (~1e-15) and far below the distance a missed crossing would put points outside.
      for (int q = 1; q < 64; ++q) {
        const Real t = p.t0 + (p.t1 - p.t0) * (0.001L + 0.998L * q / 64);
        Real ri, yj, ph;
        cyl_reference::index_of(g, ray, t, ri, yj, ph);
        const double excess_r =
            static_cast<double>(std::max<Real>({0, b.lo[0] - ri, ri - b.hi[0]}));
        const double excess_y =
            static_cast<double>(std::max<Real>({0, b.lo[1] - yj, yj - b.hi[1]}));
        // On the axis φ is undefined: any half-plane holds the point.
        const double excess_p = ri < 1e-9 ? 0 : circular_excess(ph, b.lo[2], b.hi[2], g.nphi);
        ASSERT_LE(std::max({excess_r, excess_y, excess_p}), 1e-9)
            << "piece " << n << " [" << p.t0 << ", " << p.t1 << "] depth " << p.node.depth
            << " box r [" << b.lo[0] << ", " << b.hi[0] << ") y [" << b.lo[1] << ", " << b.hi[1]
            << ") phi [" << b.lo[2] << ", " << b.hi[2] << ") point (" << double(ri) << ", "
            << double(yj) << ", " << double(ph) << ") max_depth " << max_depth;
      }
    }
  }
}

TEST(CylAebSplits, RandomRaysPiecesLieInTheirNodes) {
  const grid::CylindricalVolume v = random_volume(kSeed, 1, 1);
  const CylHierarchy h(v);
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 200; ++n) {
    const Eigen::Vector3d origin(12 * u(rng), 6 * u(rng), 12 * u(rng));
    const Eigen::Vector3d target(6 * u(rng), -0.2 + 1.6 * u(rng), 6 * u(rng));
    expect_partition(v, h, towards(origin, target),
                     "random ray " + std::to_string(n) + " (seed " + std::to_string(kSeed) +
                         "; replay: --gtest_filter=CylAebSplits.RandomRaysPiecesLieInTheirNodes)");
    ASSERT_FALSE(HasFatalFailure());
  }
}

TEST(CylAebSplits, HardRaysPiecesLieInTheirNodes) {
  // φ0 = 0: the rays along x lie in the planes of the half-planes φ_0 and φ_6 (= π).
  for (double phi0 : {0.3, 0.0}) {
    const grid::CylindricalVolume v = random_volume(kSeed, 1, 1, phi0);
    const CylHierarchy h(v);
    for (const auto& [label, ray] : hard_rays()) {
      expect_partition(v, h, ray, label + " phi0 " + std::to_string(phi0));
      ASSERT_FALSE(HasFatalFailure());
    }
  }
}

// ---- certified intervals ----

struct Check {
  long steps = 0;
  render::CertifiedRay result;
};

Check expect_contains(const grid::CylindricalVolume& v, const CylField& field,
                      const CylHierarchy& h, const render::Ray& ray, const CylAebOptions& options,
                      const std::string& label) {
  SCOPED_TRACE(label + ": " + cyl_reference::describe(ray));
  const cyl_reference::Checked ref = cyl_reference::checked_reference(v, ray);
  const Real value = ref.value.intensity, transparency = ref.value.transparency;
  Check check;
  long bad = 0;
  const BracketObserver observer = [&](const render::Composite& c) {
    ++check.steps;
    const bool ok = c.intensity.lower <= value + ref.intensity_error &&
                    c.intensity.upper >= value - ref.intensity_error &&
                    c.transparency.lower <= transparency + ref.transparency_error &&
                    c.transparency.upper >= transparency - ref.transparency_error;
    if (!ok && bad++ == 0)
      ADD_FAILURE() << "step " << check.steps << ": I [" << c.intensity.lower << ", "
                    << c.intensity.upper << "] T [" << c.transparency.lower << ", "
                    << c.transparency.upper << "] reference I " << double(value) << " ± "
                    << double(ref.intensity_error) << " T " << double(transparency);
  };
  check.result = cast_cylaeb(field, h, ray, options, &observer);
  const render::CertifiedRay& r = check.result;
  EXPECT_TRUE(r.met) << "width " << r.intensity.upper - r.intensity.lower;
  EXPECT_LE(r.intensity.upper - r.intensity.lower, options.tolerance);
  EXPECT_LE(r.intensity.lower, value + ref.intensity_error);
  EXPECT_GE(r.intensity.upper, value - ref.intensity_error);
  EXPECT_LE(r.intensity.lower, r.intensity.estimate);
  EXPECT_LE(r.intensity.estimate, r.intensity.upper);
  EXPECT_EQ(bad, 0);
  // The reference must itself be far more accurate than what it checks.
  EXPECT_LT(ref.intensity_error, 0.05L * options.tolerance);
  return check;
}

TEST(CylAeb, RandomRaysContainTheReferenceAtEveryStep) {
  const grid::CylindricalVolume v = random_volume(kSeed + 1, 1.0, 1.0);
  const CylField field(v);
  const CylHierarchy h(v);
  std::mt19937_64 rng(kSeed + 1);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 24; ++n) {
    const Eigen::Vector3d origin(12 * u(rng), 6 * u(rng), 12 * u(rng));
    const Eigen::Vector3d target(6 * u(rng), -0.2 + 1.6 * u(rng), 6 * u(rng));
    const double tolerance = n % 2 == 0 ? 1e-2 : 1e-4;
    expect_contains(
        v, field, h, towards(origin, target), CylAebOptions{tolerance},
        "random ray " + std::to_string(n) + " tolerance " + std::to_string(tolerance) + " (seed " +
            std::to_string(kSeed + 1) +
            "; replay: --gtest_filter=CylAeb.RandomRaysContainTheReferenceAtEveryStep)");
  }
}

TEST(CylAeb, HardRaysContainTheReferenceAtEveryStep) {
  for (double phi0 : {0.3, 0.0}) {
    const grid::CylindricalVolume v = random_volume(kSeed + 2, 1.0, 1.0, phi0);
    const CylField field(v);
    const CylHierarchy h(v);
    for (const auto& [label, ray] : hard_rays())
      expect_contains(v, field, h, ray, CylAebOptions{1e-3},
                      label + " phi0 " + std::to_string(phi0));
  }
}

TEST(CylAeb, ZeroAbsorption) {
  const grid::CylindricalVolume clear = random_volume(kSeed + 3, 0.0, 1.0);
  expect_contains(clear, CylField(clear), CylHierarchy(clear), towards({-10, 0.5, -7}, {3, -1, 2}),
                  CylAebOptions{2e-3}, "sigma = 0");
}

TEST(CylAeb, DenseAbsorption) {
  const grid::CylindricalVolume dense = random_volume(kSeed + 4, 40.0, 30.0);
  const CylField dense_field(dense);
  const CylHierarchy dense_h(dense);
  expect_contains(dense, dense_field, dense_h, towards({-10, 0.5, -7}, {3, -1, 2}),
                  CylAebOptions{2e-3}, "dense sigma");
}

TEST(CylAeb, DenseAbsorptionGrazingTheAxis) {
  const grid::CylindricalVolume dense = random_volume(kSeed + 4, 40.0, 30.0);
  expect_contains(dense, CylField(dense), CylHierarchy(dense),
                  towards({-9, -1, 1e-6}, {9, 1.2, 1e-6}), CylAebOptions{2e-3},
                  "dense sigma grazing the axis");
}

TEST(CylAeb, AgreesWithCylcp) {
  const grid::CylindricalVolume v = random_volume(kSeed + 6, 1.0, 1.0);
  const CylField field(v);
  const CylHierarchy h(v);
  std::mt19937_64 rng(kSeed + 6);
  std::uniform_real_distribution<double> u(-1, 1);
  const double tolerance = 1e-3;
  int bright = 0;
  for (int n = 0; n < 8; ++n) {
    const render::Ray ray = towards(Eigen::Vector3d(12 * u(rng), 6 * u(rng), 12 * u(rng)),
                                    Eigen::Vector3d(4 * u(rng), 1.5 * u(rng), 4 * u(rng)));
    SCOPED_TRACE("ray " + std::to_string(n) + ": " + cyl_reference::describe(ray) +
                 " (replay: --gtest_filter=CylAeb.AgreesWithCylcp)");
    const render::CertifiedRay a = cast_cylaeb(field, h, ray, CylAebOptions{tolerance});
    const render::CertifiedRay c = cast_cylcp(field, ray, CylCpOptions{tolerance});
    ASSERT_TRUE(a.met && c.met);
    // Both enclose the same value: the intervals intersect, the estimates are within both
    // tolerances of each other.
    EXPECT_LE(a.intensity.lower, c.intensity.upper);
    EXPECT_LE(c.intensity.lower, a.intensity.upper);
    EXPECT_NEAR(a.intensity.estimate, c.intensity.estimate, 2 * tolerance);
    EXPECT_LE(a.transparency.lower, c.transparency.upper);
    EXPECT_LE(c.transparency.lower, a.transparency.upper);
    bright += a.intensity.lower > 0.1 ? 1 : 0;
  }
  EXPECT_GE(bright, 4);  // rays with something to get wrong
}

TEST(CylAeb, EmptyVolumesAndMissesAreExactlyZero) {
  const grid::CylindricalVolume empty = random_volume(kSeed, 0.0, 0.0);
  const CylField field(empty);
  const CylHierarchy h(empty);
  const render::CertifiedRay r = cast_cylaeb(field, h, towards({-10, 0.5, -7}, {3, -1, 2}), {1e-6});
  EXPECT_TRUE(r.met);
  EXPECT_EQ(r.intensity.upper, 0.0);
  EXPECT_EQ(r.transparency.lower, 1.0);
  EXPECT_EQ(r.quadratures, 0);
  const grid::CylindricalVolume v = random_volume(kSeed, 1.0, 1.0);
  const render::CertifiedRay miss =
      cast_cylaeb(CylField(v), CylHierarchy(v), render::Ray{{20, 0, -20}, {0, 0, 1}}, {1e-3});
  EXPECT_TRUE(miss.met);
  EXPECT_EQ(miss.intensity.upper, 0.0);
  EXPECT_EQ(miss.transparency.lower, 1.0);
}

TEST(CylAeb, ImagesDoNotDependOnTheThreadCount) {
  const grid::CylindricalVolume v = random_volume(kSeed + 7, 1.0, 1.0);
  const CylField field(v);
  const CylHierarchy h(v);
  const render::Camera camera = render::Camera::framing(cylindrical_bounds(v.grid()), 1.5);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  render::RenderStats stats;
  const render::Image one = render_cylaeb(field, h, camera, 24, 16, CylAebOptions{1e-2}, &stats);
  omp_set_num_threads(2);
  const render::Image two = render_cylaeb(field, h, camera, 24, 16, CylAebOptions{1e-2});
  omp_set_num_threads(threads);
  for (const char* layer : {"estimate", "lower", "upper", "error", "quadratures"})
    EXPECT_EQ(one.layer(layer), two.layer(layer)) << layer;
  EXPECT_GT(*std::max_element(one.layer("lower").begin(), one.layer("lower").end()), 0.1f);
  EXPECT_LE(*std::max_element(one.layer("error").begin(), one.layer("error").end()), 1e-2f);
  EXPECT_EQ(stats.unmet_pixels, 0);
  EXPECT_EQ(stats.rays, 24 * 16);
  // A relative tolerance is anchored below the brightest certified pixel.
  const double delta = cyl_relative_tolerance(field, h, camera, 24, 16, 0.01);
  const auto& upper = one.layer("upper");
  EXPECT_GT(delta, 0);
  EXPECT_LE(delta, 0.01 * *std::max_element(upper.begin(), upper.end()));
}

}  // namespace
}  // namespace echo4d::recon
