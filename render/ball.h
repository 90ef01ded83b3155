// Midpoint-radius enclosures ("balls", as in Arb): a double `mid` and a radius `rad` such that the
// exact real value lies in [mid - rad, mid + rad]. Every operation adds its own rounding error to
// the radius, so a chain of operations stays a certified enclosure without touching the rounding
// mode. Used in the quadrature hot loops instead of `Interval` because a ball product costs a few
// multiply-adds and no min/max or bit stepping, and because series terms stay relative: a small
// term has a small radius. Convert to an `Interval` (outward) at the end.
#pragma once

#include <cmath>
#include <limits>

#include "render/float_bits.h"
#include "render/interval.h"

namespace echo4d::render {

namespace ball_detail {
// Unit roundoff of round-to-nearest doubles: |fl(x) - x| <= u |fl(x)| for normal results.
inline constexpr double kUnitRoundoff = 0x1p-53;
// Every radius is computed by a short expression of non-negative terms (at most ~8 roundings
// of relative size u each); multiplying by 1 + 32u and adding a tiny absolute term makes the
// computed radius an upper bound of the exact one, including the absolute error of
// multiplications whose results underflow (at most 2^-1075 each). 2^-1040 is far above the
// underflow error of any operation and far below any tolerance anyone can request of a double.
inline constexpr double kRadiusUp = 1 + 0x1p-48;
inline constexpr double kUnderflow = 0x1p-1040;
inline double up(double radius) {
  return radius * kRadiusUp + kUnderflow;
}
}  // namespace ball_detail

struct Ball {
  double mid = 0;
  double rad = 0;

  constexpr Ball() = default;
  // A point (exact: the double itself).
  constexpr explicit Ball(double m) : mid(m) {}
  constexpr Ball(double m, double r) : mid(m), rad(r) {}

  // Outward-rounded endpoints (an overflowed ball, inf ± inf, gives the whole line).
  double lo() const {
    const double v = mid - rad;
    return std::isnan(v) ? -std::numeric_limits<double>::infinity() : next_down(v);
  }
  double hi() const {
    const double v = mid + rad;
    return std::isnan(v) ? std::numeric_limits<double>::infinity() : next_up(v);
  }
  // Upper bound of |x| over the ball.
  double magnitude() const { return next_up(std::fabs(mid) + rad); }
  Interval to_interval() const { return Interval(lo(), hi()); }
};

inline Ball operator+(Ball a, Ball b) {
  using namespace ball_detail;
  const double m = a.mid + b.mid;
  return {m, up(a.rad + b.rad + kUnitRoundoff * std::fabs(m))};
}
inline Ball operator-(Ball a) {
  return {-a.mid, a.rad};
}
inline Ball operator-(Ball a, Ball b) {
  return a + (-b);
}

inline Ball operator*(Ball a, Ball b) {
  using namespace ball_detail;
  const double m = a.mid * b.mid;
  // |xy - a.mid b.mid| <= |a.mid| b.rad + a.rad |b.mid| + a.rad b.rad, plus rounding of m.
  return {m, up(std::fabs(a.mid) * b.rad + a.rad * (std::fabs(b.mid) + b.rad) +
                kUnitRoundoff * std::fabs(m))};
}

// Multiplication by an exact double (a node position, a power of two, a binomial).
inline Ball operator*(Ball a, double c) {
  using namespace ball_detail;
  const double m = a.mid * c;
  return {m, up(a.rad * std::fabs(c) + kUnitRoundoff * std::fabs(m))};
}
inline Ball operator*(double c, Ball a) {
  return a * c;
}

// Division by an exact non-zero double (1/n in series recurrences).
inline Ball operator/(Ball a, double c) {
  using namespace ball_detail;
  const double m = a.mid / c;
  return {m, up(a.rad / std::fabs(c) + kUnitRoundoff * std::fabs(m))};
}

inline Ball& operator+=(Ball& a, Ball b) {
  return a = a + b;
}

// acc + a*b with one radius computation (the hot operation of Horner and series recurrences).
inline Ball fused_add_mul(Ball acc, Ball a, Ball b) {
  using namespace ball_detail;
  const double p = a.mid * b.mid;
  const double m = acc.mid + p;
  return {m, up(acc.rad + std::fabs(a.mid) * b.rad + a.rad * (std::fabs(b.mid) + b.rad) +
                kUnitRoundoff * (std::fabs(p) + std::fabs(m)))};
}
// acc + a*c with c an exact double.
inline Ball fused_add_mul(Ball acc, Ball a, double c) {
  using namespace ball_detail;
  const double p = a.mid * c;
  const double m = acc.mid + p;
  return {m, up(acc.rad + a.rad * std::fabs(c) + kUnitRoundoff * (std::fabs(p) + std::fabs(m)))};
}

// exp over the ball. glibc's exp and expm1 are accurate to 1 ulp (<= 2u relative; Debian 12's
// glibc 2.36 documents < 1 ulp for both on x86-64); the factors below allow twice that.
// e^[m-r, m+r] = e^m [e^-r, e^r] and e^r - 1 >= 1 - e^-r, so the radius is e^m (e^r - 1) plus the
// library's error on e^m.
inline Ball exp(Ball a) {
  using namespace ball_detail;
  const double y = std::exp(a.mid);
  // e^r - 1 ≤ r + r² for r ≤ 1 (the series' tail after r is ≤ r²(1/2 + r/6 + …)): no second
  // transcendental call for the small radii of the quadrature loops.
  const double grow = a.rad <= 0x1p-20 ? a.rad * (1 + a.rad) * (1 + 8 * kUnitRoundoff)
                                       : std::expm1(a.rad) * (1 + 8 * kUnitRoundoff);
  return {y, up(y * (grow + 4 * kUnitRoundoff) * (1 + 4 * kUnitRoundoff))};
}

// A long sum of balls (quadrature nodes). Plain recursive summation would add u·|running sum|
// to the radius at every step (n·u·|S| in total, dominating for thousands of nodes); TwoSum
// captures each addition's rounding error exactly in a compensation term instead, so the radius
// grows with the terms' own radii. The compensation's own rounding is bounded at the end.
class BallAccumulator {
 public:
  void add(Ball b) {
    const double s = hi_ + b.mid;
    const double bb = s - hi_;
    const double err = (hi_ - (s - bb)) + (b.mid - bb);  // exact: hi_ + b.mid = s + err
    hi_ = s;
    lo_ += err;
    abs_err_ += std::fabs(err);
    rad_ += b.rad;
    ++count_;
  }
  Ball result() const {
    using namespace ball_detail;
    const double n = double(count_) + 2;
    const double m = hi_ + lo_;
    // lo_ and rad_ are sums of n terms: each within γ_n of exact (γ_n ≤ 1.01·n·u here).
    const double growth = 1 + 1.01 * n * kUnitRoundoff;
    const double r = (rad_ * growth + 1.01 * n * kUnitRoundoff * abs_err_) * growth +
                     kUnitRoundoff * std::fabs(m);
    return {m, up(r)};
  }

 private:
  double hi_ = 0, lo_ = 0, abs_err_ = 0, rad_ = 0;
  long count_ = 0;
};

}  // namespace echo4d::render
