// PCB bounds against closed forms: for constant σ, ε inside the ranges the exact I and T
// (computed in long double) must lie inside, for σ = 0 and huge optical depths too; and for a
// degenerate range (σ− = σ+, ε− = ε+) the bounds must be tight (a few ulps).
#include "render/constant_bounds.h"

#include <gtest/gtest.h>
#include <quadmath.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "tests/random_uniform.h"

namespace echo4d::render {
namespace {

constexpr unsigned kSeed = 777u;

using testing::uniform;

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

// Closed forms in __float128 (113-bit, the same exponent range as long double, so σL is exact
// for any two doubles and never underflows): g(σ, L) = (1 − e^{−σL})/σ (= L at σ = 0), T =
// e^{−σL}. Their own error (~1e-34 relative) is far below any bound's outward step.
__float128 exact_g(double sigma, double length) {
  if (sigma == 0) return length;
  const __float128 x = static_cast<__float128>(sigma) * length;
  return -expm1q(-x) / sigma;
}
__float128 exact_t(double sigma, double length) {
  return expq(-(static_cast<__float128>(sigma) * length));
}
double to_double(__float128 v) {
  return static_cast<double>(v);
}

constexpr double kUlp = 0x1p-52;
constexpr double kDenorm = std::numeric_limits<double>::denorm_min();

// (σ, L) with σL from 1e-300 to 1e4 and L from 1e-300 to 1e300 (σ then spans subnormal to
// huge), plus σ = 0, subnormal σ and subnormal L.
void random_sigma_length(std::mt19937& rng, int trial, double& sigma, double& length) {
  length = std::pow(10.0, uniform(rng, -300, 300));
  switch (trial % 10) {
    case 0:
      sigma = 0;
      break;
    case 1:
      sigma = kDenorm * static_cast<double>(1 + rng() % 1000000);
      break;
    case 2:
      sigma = std::pow(10.0, uniform(rng, -6, 3));
      length = kDenorm * static_cast<double>(1 + rng() % 1000000);
      break;
    default:
      sigma = std::pow(10.0, uniform(rng, -300, 4)) / length;
      break;
  }
  if (!std::isfinite(sigma) || sigma * length > 1e4) sigma = 1e4 / length;  // keep σL <= 1e4
}

// ε ranges from 1e-5 to 1e5 wide, with ε− = 0 and point ranges.
ConstantRange random_emission(std::mt19937& rng, int trial) {
  ConstantRange e;
  const double scale = std::pow(10.0, uniform(rng, -5, 5));
  e.lower = trial % 7 == 0 ? 0 : uniform(rng, 0, 1) * scale;
  e.upper = trial % 5 == 0 ? e.lower : e.lower + uniform(rng, 0, 1) * scale;
  e.mean = 0.5 * (e.lower + e.upper);
  return e;
}

// The one-sided forms: each contains g, they are the Interval form's ends bit for bit, and the
// pair is a few ulps wide (2 × the 2^-50 φ margin, plus the roundings of σL and L·φ).
TEST(ConstantBounds, OneSidedAttenuatedLengthContainsClosedForm) {
  std::mt19937 rng(kSeed + 2);
  for (int trial = 0; trial < 200000; ++trial) {
    double sigma, length;
    random_sigma_length(rng, trial, sigma, length);
    const std::string where =
        "sigma " + std::to_string(sigma) + " length " + std::to_string(length) + " seed " +
        std::to_string(kSeed + 2) + " trial " + std::to_string(trial) +
        " (replay: --gtest_filter=ConstantBounds.OneSidedAttenuatedLengthContainsClosedForm)";
    const double lo = attenuated_length_lower(sigma, length);
    const double hi = attenuated_length_upper(sigma, length);
    const __float128 g = exact_g(sigma, length);
    ASSERT_TRUE(lo <= g) << where;
    ASSERT_TRUE(g <= hi) << where;
    const Interval both = attenuated_length(sigma, length);
    ASSERT_EQ(both.lo(), lo) << where;
    ASSERT_EQ(both.hi(), hi) << where;
    ASSERT_LE(hi - lo, 16 * kUlp * to_double(g) + 4 * kDenorm) << where;
  }
}

// Ranges [σ−, σ+] × [ε−, ε+]: the bounds contain the closed form at the extreme corners (I is
// lowest at (σ+, ε−), highest at (σ−, ε+); T lowest at σ+, highest at σ−) and their widths
// exceed the exact ranges' widths by a few ulps of the values only (the 2^-50 length and φ
// margins of each end, the roundings, and Interval exp's outward steps).
TEST(ConstantBounds, RangesContainClosedFormAndAreTight) {
  std::mt19937 rng(kSeed + 3);
  for (int trial = 0; trial < 100000; ++trial) {
    double sigma, length;
    random_sigma_length(rng, trial, sigma, length);
    ConstantRange s;
    s.lower = trial % 4 == 0 ? sigma : sigma * uniform(rng, 0, 1);
    s.upper = trial % 3 == 0 ? sigma : sigma * uniform(rng, 1, 1.5);
    s.mean = 0.5 * (s.lower + s.upper);
    const ConstantRange e = random_emission(rng, trial);
    const std::string where =
        "seed " + std::to_string(kSeed + 3) + " trial " + std::to_string(trial) +
        " (replay: --gtest_filter=ConstantBounds.RangesContainClosedFormAndAreTight)";
    const Composite c = constant_bounds(s, e, length);
    const __float128 i_lo = e.lower * exact_g(s.upper, length);
    const __float128 i_hi = e.upper * exact_g(s.lower, length);
    const __float128 t_lo = exact_t(s.upper, length), t_hi = exact_t(s.lower, length);
    ASSERT_TRUE(c.intensity.lower <= i_lo) << where;
    ASSERT_TRUE(i_hi <= c.intensity.upper) << where;
    ASSERT_TRUE(c.transparency.lower <= t_lo) << where;
    ASSERT_TRUE(t_hi <= c.transparency.upper) << where;
    // Each end is off by its margins (2^-50 of φ and of L: 4 ulps each, or 8 of φ in
    // constant_sigma_bounds) and a few roundings: well under 16 ulps of the value per end; a
    // subnormal g is off by whole subnormal steps, which the product with ε scales.
    ASSERT_LE(c.intensity.width(),
              to_double(i_hi - i_lo) + 32 * kUlp * to_double(i_hi) + 8 * kDenorm * (1 + e.upper))
        << where;
    // e^{−σL}'s condition number is σL: the length margin and the rounding of σL (relative
    // 2^-50 + 2^-53) move T by a relative ~5·σL ulps, on top of exp's 1 ulp and two steps.
    const double depth = s.upper * length;
    ASSERT_LE(c.transparency.width(),
              to_double(t_hi - t_lo) + (16 + 16 * depth) * kUlp * to_double(t_hi) + 8 * kDenorm)
        << where;
  }
}

// constant_sigma_bounds (one expm1): contains the closed form over its whole domain
// σL ∈ [2^-30, 2^30] (beyond 1e4 too: T's lower bound is then 0), a few ulps wide, and declines
// outside it without touching `out`.
TEST(ConstantBounds, ConstantSigmaContainsClosedForm) {
  std::mt19937 rng(kSeed + 4);
  int accepted = 0;
  for (int trial = 0; trial < 200000; ++trial) {
    const double length = std::pow(10.0, uniform(rng, -300, 300));
    const double sigma = std::pow(10.0, uniform(rng, -12, 10)) / length;
    const ConstantRange e = random_emission(rng, trial);
    const std::string where =
        "seed " + std::to_string(kSeed + 4) + " trial " + std::to_string(trial) +
        " (replay: --gtest_filter=ConstantBounds.ConstantSigmaContainsClosedForm)";
    if (!std::isfinite(sigma) || sigma == 0) continue;
    const __float128 t = exact_t(sigma, length);
    const double t_upper = std::nextafter(to_double(t), 2.0);  // the caller's bound of T
    Composite c;
    c.intensity = {-1, -1, -1};
    const double x = sigma * length;
    const bool in_domain = x >= 0x1p-30 && x <= 0x1p30;
    ASSERT_EQ(constant_sigma_bounds(sigma, e, length, t_upper, c), in_domain) << where;
    if (!in_domain) {
      ASSERT_EQ(c.intensity.lower, -1) << where;
      continue;
    }
    ++accepted;
    const __float128 g = exact_g(sigma, length);
    const __float128 i_lo = e.lower * g, i_hi = e.upper * g;
    ASSERT_TRUE(c.intensity.lower <= i_lo) << where;
    ASSERT_TRUE(i_hi <= c.intensity.upper) << where;
    ASSERT_TRUE(c.transparency.lower <= t && t <= c.transparency.upper) << where;
    ASSERT_LE(c.intensity.lower, c.intensity.estimate) << where;
    ASSERT_LE(c.intensity.estimate, c.intensity.upper) << where;
    ASSERT_LE(c.intensity.width(),
              to_double(i_hi - i_lo) + 32 * kUlp * to_double(i_hi) + 8 * kDenorm * (1 + e.upper))
        << where;
    // T's lower bound: relative 2^-51 (expm1) and 2^-52·x (the rounding of σL), plus the
    // absolute ~2^-52 of the cancellation in 1 + m.
    ASSERT_LE(to_double(t) - c.transparency.lower, (8 + x) * kUlp * to_double(t) + 4 * kUlp)
        << where;
  }
  EXPECT_GT(accepted, 100000);  // most trials fall in the domain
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
