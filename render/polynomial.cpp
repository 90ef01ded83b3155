#include "render/polynomial.h"

#include <vector>

#include "render/util/error.h"

namespace echo4d::render {

namespace {
// A computed sum/product of k positive terms is at least exact·(1-u)^k; multiplying by 1 + 32u
// (itself rounded) restores an upper bound for k ≤ 30. Used for the derivative bounds, which are
// sums of positive products.
constexpr double kPositiveUp = 1 + 0x1p-48;
}  // namespace

Interval range_naive(std::span<const double> c) {
  ECHO4D_CHECK(!c.empty());
  double spread = 0;
  for (std::size_t k = 1; k < c.size(); ++k) spread += std::fabs(c[k]);
  spread = next_up(spread * kPositiveUp);
  return Interval(next_down(c[0] - spread), next_up(c[0] + spread));
}

Interval range_horner(std::span<const double> c) {
  ECHO4D_CHECK(!c.empty());
  const Interval x(0.0, 1.0);
  Interval acc(c.back());
  for (std::size_t k = c.size() - 1; k-- > 0;) acc = Interval(c[k]) + acc * x;
  return acc;
}

Interval range_bernstein(std::span<const double> c) {
  ECHO4D_CHECK(!c.empty() && c.size() <= 9);
  const std::size_t n = c.size() - 1;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (std::size_t i = 0; i <= n; ++i) {
    Interval acc(c[0]);
    for (std::size_t j = 1; j <= i; ++j)
      acc = acc + Interval(c[j]) * poly_detail::binomial(i, j) / poly_detail::binomial(n, j);
    lo = std::min(lo, acc.lo());
    hi = std::max(hi, acc.hi());
  }
  return Interval(lo, hi);
}

double integrand_derivative_bound(const std::array<double, 4>& sigma_bound,
                                  const std::array<double, 4>& emission_bound, double a0, int n) {
  IntegrandDerivativeBounds bounds(sigma_bound, emission_bound, a0);
  double b = 0;
  for (int i = 0; i <= n; ++i) b = bounds.next();
  return b;
}

}  // namespace echo4d::render
