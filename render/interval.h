// Closed intervals of doubles with outward rounding: every operation returns an interval that
// contains the exact real result for all real operands in the input intervals, whatever the
// rounding of the individual IEEE operations. No global rounding-mode changes: each rounded
// endpoint is stepped one double outward (see float_bits.h). Empty intervals do not exist.
#pragma once

#include <algorithm>
#include <cmath>
#include <iosfwd>
#include <limits>
#include <string>

#include "render/float_bits.h"

namespace echo4d::render {

class Interval {
 public:
  constexpr Interval() = default;
  // A point: exact, no widening (the double itself is the value).
  constexpr explicit Interval(double v) : lo_(v), hi_(v) {}
  // [lo, hi]; requires lo <= hi (checked by callers that take user data).
  constexpr Interval(double lo, double hi) : lo_(lo), hi_(hi) {}

  constexpr double lo() const { return lo_; }
  constexpr double hi() const { return hi_; }
  // Width rounded up, so `width() <= tol` is a safe test.
  double width() const { return next_up(hi_ - lo_); }
  constexpr double midpoint() const { return 0.5 * (lo_ + hi_); }
  constexpr bool contains(double v) const { return lo_ <= v && v <= hi_; }
  // Largest magnitude of any member.
  constexpr double magnitude() const { return std::max(std::fabs(lo_), std::fabs(hi_)); }
  // Smallest magnitude of any member (0 if the interval contains 0).
  constexpr double mignitude() const {
    return (lo_ <= 0 && hi_ >= 0) ? 0.0 : std::min(std::fabs(lo_), std::fabs(hi_));
  }

  // Hull of two intervals.
  static constexpr Interval hull(Interval a, Interval b) {
    return Interval(std::min(a.lo_, b.lo_), std::max(a.hi_, b.hi_));
  }

  std::string to_string() const;

 private:
  double lo_ = 0;
  double hi_ = 0;
};

inline Interval operator+(Interval a, Interval b) {
  return Interval(next_down(a.lo() + b.lo()), next_up(a.hi() + b.hi()));
}
inline Interval operator-(Interval a, Interval b) {
  return Interval(next_down(a.lo() - b.hi()), next_up(a.hi() - b.lo()));
}
inline Interval operator-(Interval a) {
  return Interval(-a.hi(), -a.lo());
}

inline Interval operator*(Interval a, Interval b) {
  const double p0 = a.lo() * b.lo(), p1 = a.lo() * b.hi(), p2 = a.hi() * b.lo(),
               p3 = a.hi() * b.hi();
  return Interval(next_down(std::min({p0, p1, p2, p3})), next_up(std::max({p0, p1, p2, p3})));
}

// Division by an interval containing zero gives the whole line (pbrt-v4's convention).
inline Interval operator/(Interval a, Interval b) {
  if (b.lo() <= 0 && b.hi() >= 0)
    return Interval(-std::numeric_limits<double>::infinity(),
                    std::numeric_limits<double>::infinity());
  const double q0 = a.lo() / b.lo(), q1 = a.lo() / b.hi(), q2 = a.hi() / b.lo(),
               q3 = a.hi() / b.hi();
  return Interval(next_down(std::min({q0, q1, q2, q3})), next_up(std::max({q0, q1, q2, q3})));
}

inline Interval& operator+=(Interval& a, Interval b) {
  return a = a + b;
}
inline Interval& operator-=(Interval& a, Interval b) {
  return a = a - b;
}
inline Interval& operator*=(Interval& a, Interval b) {
  return a = a * b;
}

inline Interval operator+(Interval a, double b) {
  return a + Interval(b);
}
inline Interval operator+(double a, Interval b) {
  return Interval(a) + b;
}
inline Interval operator-(Interval a, double b) {
  return a - Interval(b);
}
inline Interval operator-(double a, Interval b) {
  return Interval(a) - b;
}
inline Interval operator*(Interval a, double b) {
  return a * Interval(b);
}
inline Interval operator*(double a, Interval b) {
  return Interval(a) * b;
}
inline Interval operator/(Interval a, double b) {
  return a / Interval(b);
}

// x² for every x in a (tighter than a * a when a straddles 0).
inline Interval square(Interval a) {
  const double m = a.mignitude(), M = a.magnitude();
  return Interval(m == 0 ? 0.0 : std::max(0.0, next_down(m * m)), next_up(M * M));
}

// exp, monotone. glibc's exp is accurate to within 1 ulp on x86-64 (its documented bound);
// two steps outward cover that with a margin. exp never goes below 0.
inline Interval exp(Interval a) {
  const double lo = std::exp(a.lo()), hi = std::exp(a.hi());
  return Interval(std::max(0.0, next_down(next_down(lo))), next_up(next_up(hi)));
}

std::ostream& operator<<(std::ostream& os, Interval a);

}  // namespace echo4d::render
