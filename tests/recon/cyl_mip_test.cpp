// Certified cylindrical MIP against closed forms and an independent dense-sampling reference.
//
// Closed form: a field linear in r and y is reproduced exactly by the (r, y, φ) interpolant, and
// along a straight line r(t) is convex and y(t) linear, so with non-negative slopes for r the
// maximum over the ray's part inside the volume is at one of its two ends: computed in long double
// from the clip's end points (hypotl), no code shared with the renderer.
// Random fields: the true maximum lies between the densest sampled maximum of an independent
// long-double interpolant (a lower bound of it, up to that interpolant's Lipschitz gap between
// samples) and nothing certifiable above the upper bound.
#include "recon/cylindrical/cyl_mip.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "recon/cylindrical/cyl_traversal.h"
#include "tests/recon/cyl_reference.h"

namespace echo4d::recon {
namespace {

using cyl_reference::Real;
constexpr unsigned kSeed = 51213;

grid::CylindricalGrid test_grid() {
  grid::CylindricalGrid g;
  g.nr = 7;
  g.ny = 6;
  g.nphi = 16;
  g.dr = 1.1;
  g.y0 = -2.5;
  g.dy = 0.9;
  g.phi0 = 0.2;
  return g;
}

// A two-field volume with both fields = f(i, j, k) (the MIP reads field 0).
template <class F>
grid::CylindricalVolume volume_of(const grid::CylindricalGrid& g, F f) {
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const float value = static_cast<float>(f(i, j, k));
        v.at(0, i, j, k) = value;
        v.at(1, i, j, k) = value;
      }
  for (auto& c : v.coverage()) c = grid::kMeasured;
  return v;
}

render::Ray random_ray(std::mt19937_64& rng, const grid::CylindricalGrid& g) {
  std::uniform_real_distribution<double> u(-1, 1);
  const double R = g.r(g.nr - 1);
  render::Ray ray;
  ray.origin = Eigen::Vector3d(2.5 * R * u(rng), g.y(0) + (g.y(g.ny - 1) - g.y(0)) * (0.5 + u(rng)),
                               2.5 * R * u(rng));
  const Eigen::Vector3d target(0.9 * R * u(rng),
                               g.y(0) + (g.y(g.ny - 1) - g.y(0)) * (0.5 + 0.45 * u(rng)),
                               0.9 * R * u(rng));
  ray.direction = (target - ray.origin).normalized();
  return ray;
}

TEST(CylMip, LinearRadialDepthFieldMaximumIsAtTheEndsClosedForm) {
  // Spacings and coefficients with few binary digits, so every sample value is exact in float
  // and the interpolant is exactly the linear function.
  grid::CylindricalGrid g = test_grid();
  g.dr = 1.25;
  g.dy = 0.75;
  g.y0 = -2.5;
  const double a = 0.375, b = 0.25, c = -0.0625;  // f = a + b·r + c·(y − y0), ≥ 0 inside
  auto f = [&](Real r, Real y) { return Real(a) + Real(b) * r + Real(c) * (y - Real(g.y0)); };
  const auto volume = volume_of(g, [&](int i, int j, int) { return double(f(g.r(i), g.y(j))); });
  const CylField field(volume);
  std::mt19937_64 rng(kSeed);
  int hits = 0;
  for (int n = 0; n < 400; ++n) {
    const render::Ray ray = random_ray(rng, g);
    const CylClip clip = clip_to_cylinder(g, ray);
    CylMipOptions options;
    options.tolerance = n % 2 ? 1e-3 : 1e-6;
    const render::CertifiedRay r = cast_cylmip(field, ray, options);
    if (!clip.hit) {
      EXPECT_EQ(r.intensity.upper, 0.0);
      continue;
    }
    ++hits;
    Real best = 0;
    for (double t : {clip.t_enter, clip.t_exit}) {
      const Real x = ray.origin.x() + Real(t) * ray.direction.x();
      const Real y = ray.origin.y() + Real(t) * ray.direction.y();
      const Real z = ray.origin.z() + Real(t) * ray.direction.z();
      const Real r_clamped = std::min(std::hypot(x, z), Real(g.r(g.nr - 1)));
      const Real y_clamped = std::clamp(y, Real(g.y(0)), Real(g.y(g.ny - 1)));
      best = std::max(best, f(r_clamped, y_clamped));
    }
    // The clip's end points are rounded (t_error): allow the field's change over that distance.
    const Real slack = (std::fabs(b) + std::fabs(c)) * Real(clip.t_error) + 1e-15L;
    EXPECT_LE(Real(r.intensity.lower), best + slack)
        << "ray " << n << " (seed " << kSeed
        << "); replay: recon_tests --gtest_filter=CylMip.LinearRadialDepthField*";
    EXPECT_GE(Real(r.intensity.upper), best - slack) << "ray " << n << " (seed " << kSeed << ")";
    EXPECT_TRUE(r.met) << "ray " << n;
    EXPECT_LE(r.intensity.upper - r.intensity.lower, options.tolerance);
  }
  EXPECT_GT(hits, 100);
}

// The independent long-double interpolant of tests/recon/cyl_reference.h at the exact point o +
// t·d.
Real interpolate(const grid::CylindricalVolume& v, const render::Ray& ray, Real t) {
  Real ri, yj, p, sigma, emission;
  cyl_reference::index_of(v.grid(), ray, t, ri, yj, p);
  cyl_reference::interpolate(v, ri, yj, p, sigma, emission);
  return sigma;
}

TEST(CylMip, RandomFieldsBracketTheDenselySampledMaximum) {
  const grid::CylindricalGrid g = test_grid();
  std::mt19937_64 rng(kSeed + 1);
  std::uniform_real_distribution<double> u(0, 1);
  auto volume = volume_of(g, [&](int, int, int) { return u(rng); });
  volume.unify_axis();
  const CylField field(volume);
  int checked = 0;
  for (int n = 0; n < 150; ++n) {
    render::Ray ray = random_ray(rng, g);
    if (n % 10 == 0) ray.direction = Eigen::Vector3d(0, 1, 0);      // along the axis
    if (n % 10 == 1) ray.origin = Eigen::Vector3d(0.3, -6, 0.4);    // near the axis
    if (n % 10 == 2) ray.origin = Eigen::Vector3d(0.1, 0.2, -0.3);  // eye inside
    const CylClip clip = clip_to_cylinder(g, ray);
    if (!clip.hit) continue;
    ++checked;
    CylMipOptions options;
    options.tolerance = 1e-4;
    const render::CertifiedRay r = cast_cylmip(field, ray, options);
    // Dense samples: their maximum is below the true one; the interpolant changes by at most
    // max|∂f/∂index|·|Δindex| between neighbouring samples, which bounds how far below.
    const int samples = 20000;
    Real dense = 0;
    for (int s = 0; s <= samples; ++s)
      dense = std::max(
          dense, interpolate(volume, ray,
                             clip.t_enter + (clip.t_exit - clip.t_enter) * s / Real(samples)));
    const Real dt = (clip.t_exit - clip.t_enter) / Real(samples);
    // |Δindex| per unit t: 1/dr radially, 1/dy along y, r·Δφ-scaled tangentially (≤ 1/(ρ·Δφ)).
    const Real gap = dt * (1 / Real(g.dr) + 1 / Real(g.dy) + 50);
    EXPECT_GE(Real(r.intensity.upper), dense - 1e-12L)
        << "ray " << n << " (seed " << kSeed + 1
        << "); replay: recon_tests --gtest_filter=CylMip.RandomFieldsBracket*";
    EXPECT_LE(Real(r.intensity.lower), dense + gap) << "ray " << n << " (seed " << kSeed + 1 << ")";
    EXPECT_TRUE(r.met) << "ray " << n << " width " << r.intensity.upper - r.intensity.lower;
    // The even-step MIP never exceeds the certified upper bound.
    EXPECT_LE(cast_cylmip_steps(field, ray, 0.05), r.intensity.upper + 1e-12) << "ray " << n;
  }
  EXPECT_GT(checked, 60);
}

TEST(CylMip, MipVolumeIsTheSpeckleReducedIntensityWithNotDataEmpty) {
  const grid::CylindricalGrid g = test_grid();
  grid::CylindricalVolume echo(g, {"intensity"});
  std::mt19937_64 rng(kSeed + 2);
  std::uniform_real_distribution<double> u(0, 1);
  for (auto& x : echo.field(0)) x = static_cast<float>(u(rng));
  for (auto& c : echo.coverage()) c = grid::kMeasured;
  echo.coverage()[g.index(3, 2, 5)] = grid::kNotData;
  EchoMapping m;
  m.smoothing_passes = 0;
  const auto raw = mip_volume(echo, m);
  EXPECT_EQ(raw.at(0, 3, 2, 5), 0.0f);
  EXPECT_EQ(raw.at(0, 4, 2, 5), echo.at(0, 4, 2, 5));
  EXPECT_EQ(raw.at(1, 4, 2, 5), echo.at(0, 4, 2, 5));
  m.smoothing_passes = 2;
  const auto smooth = mip_volume(echo, m);
  const auto expected = speckle_reduced(echo, 2);
  EXPECT_EQ(smooth.at(0, 4, 3, 6), expected[g.index(4, 3, 6)]);
  // Smoothing lowers the largest value of random data.
  EXPECT_LT(*std::max_element(smooth.field(0).begin(), smooth.field(0).end()),
            *std::max_element(raw.field(0).begin(), raw.field(0).end()));
}

}  // namespace
}  // namespace echo4d::recon
