// Directed steps between neighbouring doubles, without touching the global rounding mode.
// Every IEEE operation in round-to-nearest is within half an ulp of the exact result, so
// stepping one double outward from a rounded result gives a guaranteed bound (pbrt-v4's
// NextFloatUp/Down idea).
#pragma once

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>

namespace echo4d::render {

// The smallest double strictly greater than x (x itself for +inf and NaN).
inline double next_up(double x) {
  if (std::isinf(x) && x > 0) return x;
  if (x == 0.0) return std::numeric_limits<double>::denorm_min();  // also for -0
  auto bits = std::bit_cast<std::uint64_t>(x);
  bits = x > 0 ? bits + 1 : bits - 1;
  return std::bit_cast<double>(bits);
}

// The largest double strictly less than x (x itself for -inf and NaN).
inline double next_down(double x) {
  if (std::isinf(x) && x < 0) return x;
  if (x == 0.0) return -std::numeric_limits<double>::denorm_min();
  auto bits = std::bit_cast<std::uint64_t>(x);
  bits = x > 0 ? bits - 1 : bits + 1;
  return std::bit_cast<double>(bits);
}

// Outward rounding of results that bound non-negative quantities (intensities, transparencies,
// optical depths, lengths): next_up / next_down without their branches for negative values, for
// the hot loops of the certified casters.
// up_nonnegative requires x >= 0 or x = −0: it is next_up(x) there (up(±0) is the smallest
// subnormal, subnormals step by one, up(+inf) = +inf) and NaN stays NaN. For negative x it steps
// the wrong way (the result is below x): never pass one.
// down_nonnegative is next_down(x) for x > 0 (down(+inf) is the largest double, subnormals step
// by one, the smallest subnormal goes to +0) and +0 for anything not > 0 (±0, a negative value
// from cancellation, NaN): a valid lower bound of any quantity known to be >= 0.
inline double up_nonnegative(double x) {
  const auto bits = std::bit_cast<std::uint64_t>(x + 0.0);  // −0 + 0 = +0
  return std::bit_cast<double>(bits + (x < std::numeric_limits<double>::infinity() ? 1 : 0));
}
inline double down_nonnegative(double x) {
  return x > 0 ? std::bit_cast<double>(std::bit_cast<std::uint64_t>(x) - 1) : 0.0;
}

}  // namespace echo4d::render
