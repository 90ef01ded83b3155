// Certified cylindrical ray integrals (cylcp) against the independent long-double reference of
// tests/recon/cyl_reference.h (shares no code with recon/cyl_raycast), and the cylpc baseline
// converging to it as its step shrinks. The reference's own error is estimated by halving its
// sub-intervals; the certified interval must contain it within that estimate.
#include "recon/cylindrical/cyl_raycast.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <vector>

#include "recon/cylindrical/cyl_traversal.h"
#include "render/util/error.h"
#include "tests/recon/cyl_reference.h"

namespace echo4d::recon {
namespace {

constexpr unsigned kSeed = 61213;

using cyl_reference::describe;
using cyl_reference::Real;
using cyl_reference::reference_integral;
using cyl_reference::RefResult;

grid::CylindricalVolume random_volume(unsigned seed, double sigma_scale, double emission_scale,
                                      double sparsity = 0) {
  return cyl_reference::random_volume(cyl_reference::small_grid(), seed, sigma_scale,
                                      emission_scale, true, sparsity);
}

void expect_contains(const grid::CylindricalVolume& v, const CylField& field,
                     const render::Ray& ray, double tolerance, const std::string& label,
                     CylCpOptions::Method method = CylCpOptions::Method::taylor) {
  SCOPED_TRACE(label + ": " + describe(ray));
  const RefResult coarse = reference_integral(v, ray, 4), fine = reference_integral(v, ray, 8);
  const Real ref_error = std::fabs(fine.intensity - coarse.intensity) + 1e-15L;
  const Real t_error = std::fabs(fine.transparency - coarse.transparency) + 1e-15L;
  CylCpOptions options{tolerance};
  options.method = method;
  const render::CertifiedRay r = cast_cylcp(field, ray, options);
  // A ray nearly tangent to the outer cylinder has clip parameters uncertain by t_error, whose
  // effect (the volume's largest σ and ε over that length) can exceed a tight tolerance: then
  // the result is rightly unmet and only containment is checked.
  const CylClip clip = clip_to_cylinder(v.grid(), ray);
  const double clip_effect = 2 * clip.t_error * (field.emission_max() + field.sigma_max() * 10);
  if (clip_effect < 0.1 * tolerance) {
    EXPECT_TRUE(r.met) << "width " << r.intensity.upper - r.intensity.lower;
    EXPECT_LE(r.intensity.upper - r.intensity.lower, tolerance);
  }
  EXPECT_LE(r.intensity.lower, fine.intensity + ref_error)
      << "reference " << static_cast<double>(fine.intensity) << " ± "
      << static_cast<double>(ref_error);
  EXPECT_GE(r.intensity.upper, fine.intensity - ref_error)
      << "reference " << static_cast<double>(fine.intensity) << " ± "
      << static_cast<double>(ref_error);
  EXPECT_LE(r.transparency.lower, fine.transparency + t_error);
  EXPECT_GE(r.transparency.upper, fine.transparency - t_error);
  EXPECT_LE(r.intensity.lower, r.intensity.estimate);
  EXPECT_LE(r.intensity.estimate, r.intensity.upper);
  // The reference must itself be far more accurate than what it checks.
  EXPECT_LT(ref_error, 0.05L * tolerance);
}

render::Ray towards(const Eigen::Vector3d& origin, const Eigen::Vector3d& target) {
  return render::Ray{origin, (target - origin).normalized()};
}

TEST(CylCp, RandomRaysContainTheReference) {
  const grid::CylindricalVolume v = random_volume(kSeed, 1.0, 1.0);
  const CylField field(v);
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 24; ++n) {
    const Eigen::Vector3d origin(12 * u(rng), 6 * u(rng), 12 * u(rng));
    const Eigen::Vector3d target(6 * u(rng), -0.2 + 1.6 * u(rng), 6 * u(rng));
    expect_contains(v, field, towards(origin, target), 2e-3,
                    "random ray " + std::to_string(n) + " (seed " + std::to_string(kSeed) +
                        "; replay: --gtest_filter=CylCp.RandomRaysContainTheReference)");
  }
}

TEST(CylCp, HardRays) {
  const grid::CylindricalVolume v = random_volume(kSeed + 1, 1.0, 1.0);
  const CylField field(v);
  const double tol = 2e-3;
  // Exactly through the axis (L = 0), grazing it at 1e-6 mm, tangent to r_2, along y, on the
  // axis, eye inside, through the φ wrap.
  expect_contains(v, field, render::Ray{{-9, 0.1, 0}, {1, 0, 0}}, tol, "through the axis");
  expect_contains(v, field, towards({-9, -1, 1e-6}, {9, 1.2, 1e-6}), tol, "grazing the axis");
  expect_contains(v, field, render::Ray{{-9, 0.3, 2.6}, {1, 0, 0}}, tol, "tangent to r_2");
  expect_contains(v, field, render::Ray{{1.1, -5, -2.2}, {0, 1, 0}}, tol, "along y");
  expect_contains(v, field, render::Ray{{0, 5, 0}, {0, -1, 0}}, tol, "on the axis");
  expect_contains(v, field, towards({0.7, 0.2, -0.4}, {5, -1, 3}), tol, "eye inside");
  expect_contains(v, field, towards({6, 0.4, -3}, {6, 0.1, 3}), tol, "across the phi wrap");
}

TEST(CylCp, TheFirstOrderBaselineContainsTheReference) {
  const grid::CylindricalVolume v = random_volume(kSeed + 6, 1.0, 1.0);
  const CylField field(v);
  std::mt19937_64 rng(kSeed + 6);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 4; ++n) {
    const Eigen::Vector3d origin(12 * u(rng), 6 * u(rng), 12 * u(rng));
    const Eigen::Vector3d target(6 * u(rng), -0.2 + 1.6 * u(rng), 6 * u(rng));
    expect_contains(v, field, towards(origin, target), 2e-3,
                    "pcb ray " + std::to_string(n) + " (seed " + std::to_string(kSeed + 6) +
                        "; replay: --gtest_filter=CylCp.TheFirstOrderBaselineContainsTheReference)",
                    CylCpOptions::Method::pcb);
  }
  expect_contains(v, field, towards({-9, -1, 1e-6}, {9, 1.2, 1e-6}), 2e-3, "pcb grazing the axis",
                  CylCpOptions::Method::pcb);
}

TEST(CylCp, SparseVolumesAndTightTolerancesContainTheReference) {
  // Mostly clear cells (skipped exactly), dense absorption (early termination), and tolerances
  // down to 1e-8.
  const grid::CylindricalVolume sparse = random_volume(kSeed + 7, 1.0, 1.0, 0.8);
  const CylField sparse_field(sparse);
  const grid::CylindricalVolume dense = random_volume(kSeed + 8, 40.0, 30.0);
  const CylField dense_field(dense);
  std::mt19937_64 rng(kSeed + 7);
  std::uniform_real_distribution<double> u(-1, 1);
  int n = 0;
  for (double tolerance : {1e-4, 1e-6, 1e-8}) {
    for (int m = 0; m < 4; ++m, ++n) {
      const Eigen::Vector3d origin(12 * u(rng), 6 * u(rng), 12 * u(rng));
      const Eigen::Vector3d target(6 * u(rng), -0.2 + 1.6 * u(rng), 6 * u(rng));
      const std::string label = "ray " + std::to_string(n) + " (seed " + std::to_string(kSeed + 7) +
                                "; replay: --gtest_filter=CylCp.SparseVolumesAndTight*)";
      expect_contains(sparse, sparse_field, towards(origin, target), tolerance, "sparse " + label);
      expect_contains(dense, dense_field, towards(origin, target), tolerance, "dense " + label);
    }
  }
}

// Issue 18: --tol 1e-300 passed the command line, then the pieces' shares (scaled down again
// by the second pass) underflowed to 0 and a check failed (exit 1, the whole batch lost). Now
// the ray is answered, unmet, with bounds that hold.
TEST(CylCp, ToleranceNearTheBottomOfTheDoubleRangeIsAnsweredUnmet) {
  const grid::CylindricalVolume v = random_volume(kSeed, 1.0, 1.0);
  const CylField field(v);
  const render::Ray ray = towards({-10, 0.5, -7}, {3, -1, 2});
  const RefResult coarse = reference_integral(v, ray, 4), fine = reference_integral(v, ray, 8);
  const Real ref_error = std::fabs(fine.intensity - coarse.intensity) + 1e-15L;
  for (double tolerance : {1e-300, 4.9e-324}) {
    render::CertifiedRay r;
    ASSERT_NO_THROW(r = cast_cylcp(field, ray, CylCpOptions{tolerance})) << tolerance;
    EXPECT_FALSE(r.met);
    EXPECT_LE(r.intensity.lower, fine.intensity + ref_error);
    EXPECT_GE(r.intensity.upper, fine.intensity - ref_error);
  }
  // A tight tolerance never ends looser than a loose one: pieces asked for less than their
  // models can give were left 0.07 wide by the halves and the PCB fallback (the ray 0.31 wide at
  // 1e-10 against 1.8e-7 at 1e-6); each piece now keeps its own model's enclosure too.
  const double loose = [&] {
    const render::CertifiedRay r = cast_cylcp(field, ray, CylCpOptions{1e-6});
    return r.intensity.upper - r.intensity.lower;
  }();
  for (double tolerance : {1e-10, 1e-12, 1e-300}) {
    const render::CertifiedRay r = cast_cylcp(field, ray, CylCpOptions{tolerance});
    EXPECT_LE(r.intensity.upper - r.intensity.lower, loose) << tolerance;
    EXPECT_LE(r.intensity.lower, fine.intensity + ref_error) << tolerance;
    EXPECT_GE(r.intensity.upper, fine.intensity - ref_error) << tolerance;
  }
}

TEST(CylCp, ZeroAndDenseAbsorption) {
  const grid::CylindricalVolume clear = random_volume(kSeed + 2, 0.0, 1.0);
  const CylField clear_field(clear);
  expect_contains(clear, clear_field, towards({-10, 0.5, -7}, {3, -1, 2}), 2e-3, "sigma = 0");
  const grid::CylindricalVolume dense = random_volume(kSeed + 3, 40.0, 30.0);
  const CylField dense_field(dense);
  expect_contains(dense, dense_field, towards({-10, 0.5, -7}, {3, -1, 2}), 2e-3, "dense sigma");
  expect_contains(dense, dense_field, towards({-9, -1, 1e-6}, {9, 1.2, 1e-6}), 2e-3,
                  "dense sigma grazing the axis");
}

TEST(CylCp, MissesAreExactlyZero) {
  const grid::CylindricalVolume v = random_volume(kSeed, 1.0, 1.0);
  const CylField field(v);
  const render::CertifiedRay r =
      cast_cylcp(field, render::Ray{{20, 0, -20}, {0, 0, 1}}, CylCpOptions{1e-3});
  EXPECT_TRUE(r.met);
  EXPECT_EQ(r.intensity.upper, 0.0);
  EXPECT_EQ(r.transparency.lower, 1.0);
  EXPECT_EQ(
      cast_cylpc(field, render::Ray{{20, 0, -20}, {0, 0, 1}}, render::PcOptions{0.1}).intensity,
      0.0);
}

TEST(CylCp, RejectsNegativeOrMissingFields) {
  grid::CylindricalVolume v = random_volume(kSeed, 1.0, 1.0);
  v.at(0, 2, 1, 3) = -0.5f;
  EXPECT_THROW(CylField{v}, InputError);
  grid::CylindricalVolume intensity(v.grid(), {"intensity"});
  EXPECT_THROW(CylField{intensity}, InputError);
}

TEST(CylPc, ConvergesToTheCertifiedValue) {
  const grid::CylindricalVolume v = random_volume(kSeed + 4, 1.0, 1.0);
  const CylField field(v);
  const render::Ray ray = towards({-10, 0.5, -7}, {3, -0.5, 2});
  const render::CertifiedRay cp = cast_cylcp(field, ray, CylCpOptions{1e-4});
  ASSERT_TRUE(cp.met);
  ASSERT_GT(cp.intensity.lower, 0.1);  // a ray with something to get wrong
  double previous = 1e300;
  for (double step : {0.4, 0.1, 0.025, 0.00625}) {
    const render::PcResult pc = cast_cylpc(field, ray, render::PcOptions{step});
    const double error =
        std::max(pc.intensity - cp.intensity.upper, cp.intensity.lower - pc.intensity);
    const double distance = std::max(error, 0.0);
    // The midpoint rule is O(step) at the kinks of the interpolant at cell faces and O(step²)
    // inside cells: a 4× smaller step must at least halve the error (or be inside the bounds).
    EXPECT_TRUE(distance <= 0.5 * previous || distance == 0)
        << "step " << step << " error " << distance;
    previous = std::max(distance, 1e-300);
  }
  const render::PcResult finest = cast_cylpc(field, ray, render::PcOptions{0.00625});
  EXPECT_NEAR(finest.intensity, cp.intensity.estimate, 2e-4);
}

TEST(CylCp, ImagesDoNotDependOnTheThreadCount) {
  const grid::CylindricalVolume v = random_volume(kSeed + 5, 1.0, 1.0);
  const CylField field(v);
  const render::Camera camera = render::Camera::framing(cylindrical_bounds(v.grid()), 1.5);
  const int threads = omp_get_max_threads();
  omp_set_num_threads(1);
  const render::Image one = render_cylcp(field, camera, 24, 16, CylCpOptions{1e-2});
  const render::Image pc_one = render_cylpc(field, camera, 24, 16, render::PcOptions{0.2});
  omp_set_num_threads(2);
  const render::Image two = render_cylcp(field, camera, 24, 16, CylCpOptions{1e-2});
  const render::Image pc_two = render_cylpc(field, camera, 24, 16, render::PcOptions{0.2});
  omp_set_num_threads(threads);
  for (const char* layer : {"estimate", "lower", "upper", "error"})
    EXPECT_EQ(one.layer(layer), two.layer(layer)) << layer;
  EXPECT_EQ(pc_one.layer("estimate"), pc_two.layer("estimate"));
  // Something was rendered and every bound is within tolerance.
  EXPECT_GT(*std::max_element(one.layer("lower").begin(), one.layer("lower").end()), 0.1f);
  EXPECT_LE(*std::max_element(one.layer("error").begin(), one.layer("error").end()), 1e-2f);
}

}  // namespace
}  // namespace echo4d::recon
