// PCB bounds against closed forms: for constant σ, ε inside the ranges the exact I and T
// (computed in long double) must lie inside, for σ = 0 and huge optical depths too; and for a
// degenerate range (σ− = σ+, ε− = ε+) the bounds must be tight (a few ulps).
#include "render/constant_bounds.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>

namespace echo4d::render {
namespace {

constexpr unsigned kSeed = 777u;

double uniform(std::mt19937& rng, double lo, double hi) {
  return lo + (hi - lo) * (static_cast<double>(rng()) / 4294967296.0);
}

long double exact_intensity(long double sigma, long double emission, long double length) {
  if (sigma == 0) return emission * length;
  return emission * -std::expm1(-sigma * length) / sigma;
}

TEST(ConstantBounds, EncloseConstantFieldsInRange) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < 100000; ++trial) {
    const double scale = std::pow(10.0, uniform(rng, -6, 4));
    ConstantRange s, e;
    s.lower = trial % 5 == 0 ? 0 : uniform(rng, 0, 1) * scale;
    s.upper = s.lower + (trial % 3 == 0 ? 0 : uniform(rng, 0, 1) * scale);
    s.mean = 0.5 * (s.lower + s.upper);
    e.lower = uniform(rng, 0, 2);
    e.upper = e.lower + uniform(rng, 0, 1);
    e.mean = 0.5 * (e.lower + e.upper);
    const double length = std::pow(10.0, uniform(rng, -12, 3));
    const Composite c = constant_bounds(s, e, length);
    // Any constant pair in range, including the ends.
    for (int pick = 0; pick < 3; ++pick) {
      const long double sigma = pick == 0   ? s.lower
                                : pick == 1 ? s.upper
                                            : uniform(rng, s.lower, s.upper);
      const long double emission = pick == 0   ? e.upper
                                   : pick == 1 ? e.lower
                                               : uniform(rng, e.lower, e.upper);
      const long double i = exact_intensity(sigma, emission, length);
      const long double t = std::exp(-sigma * static_cast<long double>(length));
      ASSERT_LE(c.intensity.lower, i) << "seed " << kSeed << " trial " << trial;
      ASSERT_GE(c.intensity.upper, i) << "seed " << kSeed << " trial " << trial;
      ASSERT_LE(c.transparency.lower, t) << "seed " << kSeed << " trial " << trial;
      ASSERT_GE(c.transparency.upper, t) << "seed " << kSeed << " trial " << trial;
    }
    ASSERT_LE(c.intensity.lower, c.intensity.estimate);
    ASSERT_LE(c.intensity.estimate, c.intensity.upper);
  }
}

TEST(ConstantBounds, TightForPointRanges) {
  std::mt19937 rng(kSeed + 1);
  for (int trial = 0; trial < 10000; ++trial) {
    const double sigma = trial % 7 == 0 ? 0 : std::pow(10.0, uniform(rng, -8, 3));
    const double emission = uniform(rng, 0.1, 2);
    const double length = std::pow(10.0, uniform(rng, -6, 2));
    const Composite c =
        constant_bounds({sigma, sigma, sigma}, {emission, emission, emission}, length);
    const long double i = exact_intensity(sigma, emission, length);
    // The length margin (2^-50) and the φ margin (2^-50) dominate: well under 1e-13 relative.
    EXPECT_LE(c.intensity.upper - c.intensity.lower, 1e-13 * static_cast<double>(i)) << trial;
    EXPECT_NEAR(c.intensity.estimate, static_cast<double>(i), 1e-14 * static_cast<double>(i));
  }
}

TEST(ConstantBounds, ZeroLengthAndZeroAbsorption) {
  const Composite zero = constant_bounds({0, 1, 2}, {0, 1, 2}, 0);
  EXPECT_EQ(zero.intensity.upper, 0);
  EXPECT_EQ(zero.transparency.lower, 1);
  const Composite clear = constant_bounds({0, 0, 0}, {1, 1, 1}, 3);
  EXPECT_LE(clear.intensity.lower, 3);
  EXPECT_GE(clear.intensity.upper, 3);
  EXPECT_EQ(clear.transparency.upper, 1);
  // Enormous optical depth: I → ε/σ, T → 0, no overflow or NaN.
  const Composite dense = constant_bounds({1e300, 1e300, 1e300}, {1, 1, 1}, 1e10);
  EXPECT_LE(dense.intensity.lower, 1e-300);
  EXPECT_GE(dense.intensity.upper, 1e-300);
  EXPECT_EQ(dense.transparency.lower, 0);
}

}  // namespace
}  // namespace echo4d::render
