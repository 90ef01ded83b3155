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

}  // namespace echo4d::render
