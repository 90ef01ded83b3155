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

// One-sided bounds of g(σ, Δ) = Δ·φ(σΔ), one expm1 each (evaluating both ends, as the Interval
// form does, spends a second expm1 on the end a one-sided caller throws away). Rounding: the
// product rounded up, x̄ = product_up(σ, Δ) >= σΔ exactly, and φ is decreasing, so φ(σΔ) >=
// φ(x̄) >= phi_lower(x̄) (its margin covers expm1's and the division's rounding); then Δ·that is
// rounded down. Symmetrically the upper bound uses x̲ = product_down(σ, Δ) <= σΔ, phi_upper and
// a product rounded up. (0·inf counts as 0 in both products: σ = 0 gives g = Δ.)
double attenuated_length_lower(double sigma, double length) {
  return product_down(length, phi_lower(product_up(sigma, length)));
}

double attenuated_length_upper(double sigma, double length) {
  return product_up(length, phi_upper(product_down(sigma, length)));
}

Interval attenuated_length(double sigma, double length) {
  return Interval(attenuated_length_lower(sigma, length), attenuated_length_upper(sigma, length));
}

Composite constant_bounds(const ConstantRange& sigma, const ConstantRange& emission, double length,
                          double length_margin) {
  Composite out;
  if (length == 0) return out;  // I = 0, T = 1 exactly
  const double length_lo = std::max(0.0, next_down(length * (1 - length_margin)));
  const double length_hi = next_up(length * (1 + length_margin));

  // I >= ε−·g(σ+, Δ−) and I <= ε+·g(σ−, Δ+): each needs one side of one g.
  const double i_lo = product_down(emission.lower, attenuated_length_lower(sigma.upper, length_lo));
  const double i_hi =
      std::isinf(emission.upper)
          ? emission.upper
          : product_up(emission.upper, attenuated_length_upper(sigma.lower, length_hi));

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

bool constant_sigma_bounds(double sigma, const ConstantRange& emission, double length,
                           double transparency_upper, Composite& out) {
  const double x = sigma * length;
  if (!(x >= 0x1p-30 && x <= 0x1p30)) return false;
  const double m = std::expm1(-x);
  const double phi = -m / x;
  const double g_lo = down_nonnegative(length * down_nonnegative(phi * (1 - 0x1p-49)));
  const double g_hi = up_nonnegative(length * up_nonnegative(phi * (1 + 0x1p-49)));
  out.intensity.lower = down_nonnegative(emission.lower * g_lo);
  out.intensity.upper = up_nonnegative(emission.upper * g_hi);
  out.intensity.estimate =
      std::clamp(emission.mean * (length * phi), out.intensity.lower, out.intensity.upper);
  // (down_nonnegative clamps at 0: where 1 + m cancels to nothing, T >= 0 is the bound.)
  const double at_rounded =
      down_nonnegative(down_nonnegative(1 + m) - up_nonnegative(std::fabs(m) * 0x1p-51));
  out.transparency.lower = down_nonnegative(at_rounded * down_nonnegative(1 - 0x1p-52 * x));
  out.transparency.upper = transparency_upper;
  out.transparency.estimate = std::clamp(1 + m, out.transparency.lower, out.transparency.upper);
  return true;
}

}  // namespace echo4d::render
