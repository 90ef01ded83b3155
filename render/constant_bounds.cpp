#include "render/constant_bounds.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/float_bits.h"
#include "render/interval.h"

namespace echo4d::render {
namespace {

// φ(x) = (1 − e^{−x})/x, decreasing from φ(0) = 1 to 0. glibc's expm1 is accurate to about one
// ulp and the division adds half of one, so a relative margin of 2^-50 (8 unit roundoffs) on the
// computed value covers both.
constexpr double kPhiMargin = 0x1p-50;

double phi_estimate(double x) {
  if (x < 0x1p-30) return 1 - 0.5 * x;
  return -std::expm1(-x) / x;
}

// Lower bound of φ over [x_lo, x_hi] is φ(x_hi); upper is φ(x_lo).
double phi_lower(double x_hi) {
  if (x_hi < 0x1p-30) return next_down(1 - next_up(0.5 * x_hi));  // φ(x) >= 1 − x/2 (x < 1)
  if (std::isinf(x_hi)) return 0;
  return std::max(0.0, next_down(phi_estimate(x_hi) * (1 - kPhiMargin)));
}

double phi_upper(double x_lo) {
  // φ(x) <= 1 − x/2 + x²/6 (alternating series with decreasing terms for x < 1).
  if (x_lo < 0x1p-30)
    return std::min(1.0, next_up(next_up(1 - next_down(0.5 * x_lo)) + x_lo * x_lo));
  if (std::isinf(x_lo)) return 0;
  return std::min(1.0, next_up(phi_estimate(x_lo) * (1 + kPhiMargin)));
}

// x·y for x, y >= 0, rounded down / up (0·inf counts as 0: a zero rate over any length).
double product_down(double x, double y) {
  if (x == 0 || y == 0) return 0;
  return std::max(0.0, next_down(x * y));
}
double product_up(double x, double y) {
  if (x == 0 || y == 0) return 0;
  return next_up(x * y);
}

}  // namespace

Interval attenuated_length(double sigma, double length) {
  const double x_lo = product_down(sigma, length), x_hi = product_up(sigma, length);
  return Interval(product_down(length, phi_lower(x_hi)), product_up(length, phi_upper(x_lo)));
}

Composite constant_bounds(const ConstantRange& sigma, const ConstantRange& emission, double length,
                          double length_margin) {
  Composite out;
  if (length == 0) return out;  // I = 0, T = 1 exactly
  const double length_lo = std::max(0.0, next_down(length * (1 - length_margin)));
  const double length_hi = next_up(length * (1 + length_margin));

  const double i_lo = product_down(emission.lower, attenuated_length(sigma.upper, length_lo).lo());
  const double g_hi = attenuated_length(sigma.lower, length_hi).hi();
  const double i_hi =
      std::isinf(emission.upper) ? emission.upper : product_up(emission.upper, g_hi);

  const double depth_estimate = sigma.mean * length;
  const double i_est = emission.mean * length * phi_estimate(depth_estimate);
  out.intensity = {i_lo, std::clamp(i_est, i_lo, i_hi), i_hi};
  out.transparency = constant_transparency(sigma, length, length_margin);
  return out;
}

Amended constant_transparency(const ConstantRange& sigma, double length, double length_margin) {
  if (length == 0) return {1, 1, 1};
  const double length_lo = std::max(0.0, next_down(length * (1 - length_margin)));
  const double length_hi = next_up(length * (1 + length_margin));
  const double t_lo = exp(Interval(-product_up(sigma.upper, length_hi))).lo();
  const double t_hi = std::min(1.0, exp(Interval(-product_down(sigma.lower, length_lo))).hi());
  const double t_est = std::exp(-(sigma.mean * length));
  return {t_lo, std::clamp(t_est, t_lo, t_hi), t_hi};
}

}  // namespace echo4d::render
