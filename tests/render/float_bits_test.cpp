// up_nonnegative / down_nonnegative against next_up / next_down (themselves checked against
// std::nextafter here): equal wherever the contract says so, including ±0, subnormals, the
// normal/subnormal boundary, the largest double, infinities and NaN.
#include "render/float_bits.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

namespace echo4d::render {
namespace {

constexpr unsigned kSeed = 4242u;
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMin = std::numeric_limits<double>::min();
constexpr double kDenorm = std::numeric_limits<double>::denorm_min();
constexpr double kMax = std::numeric_limits<double>::max();

std::uint64_t bits(double x) {
  return std::bit_cast<std::uint64_t>(x);
}

TEST(FloatBits, NonnegativeEdgeCases) {
  EXPECT_EQ(bits(up_nonnegative(0.0)), bits(kDenorm));
  EXPECT_EQ(bits(up_nonnegative(-0.0)), bits(kDenorm));
  EXPECT_EQ(bits(up_nonnegative(kDenorm)), bits(2 * kDenorm));
  EXPECT_EQ(bits(up_nonnegative(std::nextafter(kMin, 0.0))), bits(kMin));  // subnormal → normal
  EXPECT_EQ(bits(up_nonnegative(kMax)), bits(kInf));
  EXPECT_EQ(bits(up_nonnegative(kInf)), bits(kInf));
  EXPECT_TRUE(std::isnan(up_nonnegative(std::numeric_limits<double>::quiet_NaN())));
  EXPECT_EQ(bits(up_nonnegative(1.0)), bits(std::nextafter(1.0, 2.0)));

  EXPECT_EQ(bits(down_nonnegative(0.0)), bits(0.0));
  EXPECT_EQ(bits(down_nonnegative(-0.0)), bits(0.0));  // +0, not −0
  EXPECT_EQ(bits(down_nonnegative(-1.0)), bits(0.0));
  EXPECT_EQ(bits(down_nonnegative(-kInf)), bits(0.0));
  EXPECT_EQ(bits(down_nonnegative(std::numeric_limits<double>::quiet_NaN())), bits(0.0));
  EXPECT_EQ(bits(down_nonnegative(kDenorm)), bits(0.0));
  EXPECT_EQ(bits(down_nonnegative(2 * kDenorm)), bits(kDenorm));
  EXPECT_EQ(bits(down_nonnegative(kMin)), bits(std::nextafter(kMin, 0.0)));  // normal → subnormal
  EXPECT_EQ(bits(down_nonnegative(kInf)), bits(kMax));
  EXPECT_EQ(bits(down_nonnegative(1.0)), bits(std::nextafter(1.0, 0.0)));
}

// Random non-negative doubles of every binade, subnormals included: the one-step neighbours.
TEST(FloatBits, NonnegativeMatchesNextUpDown) {
  std::mt19937_64 rng(kSeed);
  for (int trial = 0; trial < 200000; ++trial) {
    // Uniform over the bit patterns of [+0, +inf): every exponent equally likely.
    const double x = std::bit_cast<double>(rng() % bits(kInf));
    const std::string where = "seed " + std::to_string(kSeed) + " trial " + std::to_string(trial) +
                              " (replay: --gtest_filter=FloatBits.NonnegativeMatchesNextUpDown)";
    ASSERT_EQ(bits(up_nonnegative(x)), bits(next_up(x))) << x << " " << where;
    ASSERT_EQ(bits(up_nonnegative(x)), bits(std::nextafter(x, kInf))) << x << " " << where;
    if (x > 0) {
      ASSERT_EQ(bits(down_nonnegative(x)), bits(next_down(x))) << x << " " << where;
      ASSERT_EQ(bits(down_nonnegative(x)), bits(std::nextafter(x, 0.0))) << x << " " << where;
    }
    // A negative input to down (cancellation) gives the valid bound +0.
    ASSERT_EQ(bits(down_nonnegative(-x)), bits(0.0)) << where;
  }
}

}  // namespace
}  // namespace echo4d::render
