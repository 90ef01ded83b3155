// over_nonnegative against the general Interval-based over() and against exact composites: it
// must contain I_f + T_f·I_b and T_f·T_b for exact values picked inside the operands' bounds
// (computed in __float128, where the products of doubles are exact), be at least as tight as
// over(), and equal it bit for bit except for intensity lower bounds below 2^-1020.
#include "render/compositing.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>

namespace echo4d::render {
namespace {

constexpr unsigned kSeed = 9001u;

double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * (static_cast<double>(rng() >> 11) * 0x1p-53);
}

// A bound pair [lo, hi] in [0, cap] at magnitude `scale`, with exact zeros, point intervals and
// ends at cap often (the casters' common cases: empty pieces, opaque or clear ones).
Amended bounds(std::mt19937_64& rng, double scale, double cap) {
  double lo = rng() % 5 == 0 ? 0 : std::min(cap, uniform(rng, 0, 1) * scale);
  double hi = rng() % 5 == 0 ? lo : std::min(cap, lo + uniform(rng, 0, 1) * scale);
  if (rng() % 11 == 0) lo = hi = cap;
  return {lo, uniform(rng, lo, hi), hi};
}

TEST(Compositing, NonnegativeOverContainsExactAndMatchesOver) {
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < 200000; ++trial) {
    // Magnitudes from subnormal (2^-1074 and up) to 2^60.
    const auto scale = [&] { return std::ldexp(1.0, static_cast<int>(rng() % 1134) - 1074); };
    Composite front, back;
    front.intensity = bounds(rng, scale(), 1e300);
    front.transparency = bounds(rng, rng() % 3 == 0 ? scale() : 1.0, 1.0);
    back.intensity = bounds(rng, scale(), 1e300);
    back.transparency = bounds(rng, rng() % 3 == 0 ? scale() : 1.0, 1.0);
    const std::string where =
        "seed " + std::to_string(kSeed) + " trial " + std::to_string(trial) +
        " (replay: --gtest_filter=Compositing.NonnegativeOverContainsExactAndMatchesOver)";

    const Composite fast = over_nonnegative(front, back);
    const Composite general = over(front, back);
    ASSERT_GE(fast.intensity.lower, general.intensity.lower) << where;
    ASSERT_LE(fast.intensity.upper, general.intensity.upper) << where;
    ASSERT_GE(fast.transparency.lower, general.transparency.lower) << where;
    ASSERT_LE(fast.transparency.upper, general.transparency.upper) << where;
    const auto same = [](double a, double b) {
      return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b);
    };
    if (general.intensity.lower >= 0x1p-1020 || fast.intensity.lower >= 0x1p-1020) {
      ASSERT_TRUE(same(fast.intensity.lower, general.intensity.lower))
          << fast.intensity.lower << " vs " << general.intensity.lower << " from "
          << front.intensity.lower << " + " << front.transparency.lower << " * "
          << back.intensity.lower << " " << where;
    }
    ASSERT_TRUE(same(fast.intensity.upper, general.intensity.upper)) << where;
    ASSERT_TRUE(same(fast.intensity.estimate, general.intensity.estimate)) << where;
    ASSERT_TRUE(same(fast.transparency.lower, general.transparency.lower)) << where;
    ASSERT_TRUE(same(fast.transparency.upper, general.transparency.upper)) << where;
    ASSERT_TRUE(same(fast.transparency.estimate, general.transparency.estimate)) << where;

    // Exact composites of values inside the bounds, ends included.
    for (int pick = 0; pick < 4; ++pick) {
      const auto inside = [&](const Amended& a) {
        return pick == 0 ? a.lower : pick == 1 ? a.upper : uniform(rng, a.lower, a.upper);
      };
      const __float128 fi = inside(front.intensity), ft = inside(front.transparency);
      const __float128 bi = inside(back.intensity), bt = inside(back.transparency);
      const __float128 i = fi + ft * bi, t = ft * bt;
      ASSERT_TRUE(fast.intensity.lower <= i && i <= fast.intensity.upper)
          << "pick " << pick << " " << where;
      ASSERT_TRUE(fast.transparency.lower <= t && t <= fast.transparency.upper)
          << "pick " << pick << " " << where;
    }
  }
}

// The casters hand over pieces whose lower bounds went slightly negative by cancellation: they
// are clamped (the exact values are >= 0), so the result is still non-negative and certified.
TEST(Compositing, NonnegativeOverClampsNegativeBackLowers) {
  const Composite front{{0, 0, 0}, {0.5, 0.5, 0.5}};
  const Composite back{{-1e-17, 0, 1e-16}, {-1e-17, 0, 1}};
  const Composite c = over_nonnegative(front, back);
  EXPECT_EQ(c.intensity.lower, 0);
  EXPECT_EQ(c.transparency.lower, 0);
  EXPECT_GE(c.intensity.upper, 0.5e-16);
  EXPECT_GE(c.transparency.upper, 0.5);
  EXPECT_LE(c.transparency.upper, 1);
}

}  // namespace
}  // namespace echo4d::render
