// Small fixed-degree polynomials along one segment: σ(t) and ε(t) are cubic along a line through
// a trilinear cell, the optical depth τ(t) = ∫σ is quartic. Coefficients are stored low degree
// first in a std::array (monomial basis c_0 + c_1 u + ... unless a name says Bernstein), always
// on the unit parameter interval u ∈ [0, 1]: a piece [a, a+h] of a segment is first mapped to it
// with `shift_and_scale`, which is the "expansion about the segment start" that keeps bounds
// tight (method notes §2) and coefficients of the size of the values they describe.
//
// Scalar type S is `Interval` or `Ball` (both certified enclosures): every function returns an
// enclosure of the exact real result for all coefficients in the inputs' enclosures.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <span>
#include <utility>

#include "render/ball.h"
#include "render/interval.h"
#include "render/util/error.h"

namespace echo4d::render {

template <std::size_t N>
using Coefficients = std::array<double, N>;  // exact double coefficients (N = degree + 1)

namespace poly_detail {
// Binomial coefficients up to degree 8, exact in double, looked up (the hot loops call this
// with run-time indices; a loop of divisions there cost more than the arithmetic it feeds).
inline constexpr int kMaxDegree = 8;
constexpr std::array<std::array<double, kMaxDegree + 1>, kMaxDegree + 1> make_binomials() {
  std::array<std::array<double, kMaxDegree + 1>, kMaxDegree + 1> t{};
  for (int n = 0; n <= kMaxDegree; ++n) {
    t[n][0] = 1;
    for (int k = 1; k <= n; ++k) t[n][k] = t[n - 1][k - 1] + (k <= n - 1 ? t[n - 1][k] : 0.0);
  }
  return t;
}
inline constexpr auto kBinomials = make_binomials();
inline constexpr double binomial(std::size_t n, std::size_t k) {
  return kBinomials[n][k];
}
}  // namespace poly_detail

// p(x) by Horner's rule with x exact.
template <class S, std::size_t N>
S evaluate(const std::array<S, N>& c, double x) {
  S acc = c[N - 1];
  for (std::size_t k = N - 1; k-- > 0;) acc = c[k] + acc * x;
  return acc;
}
template <std::size_t N>
Ball evaluate(const std::array<Ball, N>& c, double x) {
  Ball acc = c[N - 1];
  for (std::size_t k = N - 1; k-- > 0;) acc = fused_add_mul(c[k], acc, x);
  return acc;
}

// Interval Horner: an enclosure of {p(x) : x ∈ X} for exact double coefficients.
template <std::size_t N>
Interval evaluate(const Coefficients<N>& c, Interval x) {
  Interval acc(c[N - 1]);
  for (std::size_t k = N - 1; k-- > 0;) acc = Interval(c[k]) + acc * x;
  return acc;
}

// Coefficients of u ↦ p(a + h·u). a and h exact; Taylor shift by synthetic division (the
// standard O(N²) scheme), then scaling by h^k (exact when h is a power of two).
template <class S, std::size_t N>
std::array<S, N> shift_and_scale(std::array<S, N> c, double a, double h) {
  if (a != 0) {
    for (std::size_t i = 0; i + 1 < N; ++i)
      for (std::size_t k = N - 1; k-- > i;) c[k] = c[k] + c[k + 1] * a;
  }
  if (h != 1) {
    double hk = h;
    for (std::size_t k = 1; k < N; ++k, hk *= h) c[k] = c[k] * hk;
  }
  return c;
}

// Antiderivative vanishing at u = 0 (one degree higher).
template <class S, std::size_t N>
std::array<S, N + 1> antiderivative(const std::array<S, N>& c) {
  std::array<S, N + 1> r{};
  r[0] = S(0.0);
  for (std::size_t k = 0; k < N; ++k) r[k + 1] = c[k] / double(k + 1);
  return r;
}

// Bernstein coefficients on [0,1] of a monomial polynomial:
// b_i = Σ_{j≤i} C(i,j)/C(n,j) m_j (divisions by exact integers, so rounding is accounted for).
template <class S, std::size_t N>
std::array<S, N> bernstein_from_monomial(const std::array<S, N>& m) {
  constexpr std::size_t n = N - 1;
  std::array<S, N> b{};
  for (std::size_t i = 0; i < N; ++i) {
    S acc = m[0];
    for (std::size_t j = 1; j <= i; ++j)
      acc = acc + m[j] * poly_detail::binomial(i, j) / poly_detail::binomial(n, j);
    b[i] = acc;
  }
  return b;
}

// Monomial coefficients of a Bernstein polynomial on [0,1]:
// m_k = C(n,k) Σ_{j≤k} (-1)^{k-j} C(k,j) b_j.
template <class S, std::size_t N>
std::array<S, N> monomial_from_bernstein(const std::array<S, N>& b) {
  constexpr std::size_t n = N - 1;
  std::array<S, N> m{};
  for (std::size_t k = 0; k < N; ++k) {
    S acc = b[k];
    for (std::size_t j = 0; j < k; ++j) {
      const double w = poly_detail::binomial(k, j);
      acc = ((k - j) % 2 == 1) ? acc - b[j] * w : acc + b[j] * w;
    }
    m[k] = acc * poly_detail::binomial(n, k);
  }
  return m;
}

// Upper bounds of sup_{u∈[0,1]} |p^{(k)}(u) / k!| for k = 0..N-1: the Taylor coefficients of p
// about any point of the unit interval. The k-th derivative over k! has monomial coefficients
// C(i,k) c_i; its Bernstein coefficients enclose its range (tighter than Σ|c_i|, the thesis's
// bound, whenever terms have mixed signs; the polynomial tests measure both).
template <class S, std::size_t N>
std::array<double, N> taylor_coefficient_bounds(const std::array<S, N>& c) {
  std::array<double, N> out{};
  // Each derivative is converted at its own degree N-1-K (degree elevation would stay valid but
  // is looser); N is tiny and the fold is unrolled at compile time.
  [&]<std::size_t... K>(std::index_sequence<K...>) {
    ((out[K] =
          [&] {
            std::array<S, N - K> d{};
            for (std::size_t i = K; i < N; ++i) d[i - K] = c[i] * poly_detail::binomial(i, K);
            double m = 0;
            for (const S& v : bernstein_from_monomial(d)) m = std::max(m, v.magnitude());
            return m;
          }()),
     ...);
  }
  (std::make_index_sequence<N>{});
  return out;
}

// The same bounds for a cubic with Ball coefficients, in plain double arithmetic (the hot path
// of every rule's derivative bounds): the Bernstein coefficients of each derivative of the
// midpoint polynomial, plus Σ C(i,k)(rad_i + 8u|mid_i|) for the coefficients' radii and the
// rounding of the conversion (each coefficient is a sum of at most 4 terms with weights ≤ 1),
// rounded up by the final factor.
inline std::array<double, 4> taylor_coefficient_bounds(const std::array<Ball, 4>& c) {
  constexpr double u = ball_detail::kUnitRoundoff;
  const double m0 = c[0].mid, m1 = c[1].mid, m2 = c[2].mid, m3 = c[3].mid;
  auto slack = [&](double w0, double w1, double w2, double w3) {
    return w0 * (c[0].rad + 8 * u * std::fabs(m0)) + w1 * (c[1].rad + 8 * u * std::fabs(m1)) +
           w2 * (c[2].rad + 8 * u * std::fabs(m2)) + w3 * (c[3].rad + 8 * u * std::fabs(m3));
  };
  auto max_abs = [](double a, double b) { return std::max(std::fabs(a), std::fabs(b)); };
  constexpr double kUp = 1 + 0x1p-48;
  constexpr double kTiny = 0x1p-1000;
  std::array<double, 4> out;
  // p: Bernstein [m0, m0 + m1/3, m0 + 2m1/3 + m2/3, m0 + m1 + m2 + m3].
  out[0] = (std::max(max_abs(m0, m0 + m1 / 3), max_abs(m0 + (2 * m1 + m2) / 3, m0 + m1 + m2 + m3)) +
            slack(1, 1, 1, 1)) *
               kUp +
           kTiny;
  // p'/1! = m1 + 2 m2 u + 3 m3 u²: Bernstein [m1, m1 + m2, m1 + 2m2 + 3m3].
  out[1] =
      (std::max(max_abs(m1, m1 + m2), std::fabs(m1 + 2 * m2 + 3 * m3)) + slack(0, 1, 2, 3)) * kUp +
      kTiny;
  // p''/2! = m2 + 3 m3 u: Bernstein [m2, m2 + 3m3].
  out[2] = (max_abs(m2, m2 + 3 * m3) + slack(0, 0, 1, 3)) * kUp + kTiny;
  out[3] = (std::fabs(m3) + slack(0, 0, 0, 1)) * kUp + kTiny;
  return out;
}

// The same for exact double coefficients (the plain-double power series): no radii, so the slack
// is only the conversion's rounding, 8u Σ C(i,k)|c_i| (the products by 8u are exact but for
// underflow, which kTiny covers).
inline std::array<double, 4> taylor_coefficient_bounds(const std::array<double, 4>& c) {
  constexpr double u8 = 8 * ball_detail::kUnitRoundoff;
  const double m0 = c[0], m1 = c[1], m2 = c[2], m3 = c[3];
  const double a0 = std::fabs(m0), a1 = std::fabs(m1), a2 = std::fabs(m2), a3 = std::fabs(m3);
  auto max_abs = [](double a, double b) { return std::max(std::fabs(a), std::fabs(b)); };
  constexpr double kUp = 1 + 0x1p-48;
  constexpr double kTiny = 0x1p-1000;
  std::array<double, 4> out;
  out[0] = (std::max(max_abs(m0, m0 + m1 / 3), max_abs(m0 + (2 * m1 + m2) / 3, m0 + m1 + m2 + m3)) +
            u8 * ((a0 + a1) + (a2 + a3))) *
               kUp +
           kTiny;
  out[1] = (std::max(max_abs(m1, m1 + m2), std::fabs(m1 + 2 * m2 + 3 * m3)) +
            u8 * ((a1 + 2 * a2) + 3 * a3)) *
               kUp +
           kTiny;
  out[2] = (max_abs(m2, m2 + 3 * m3) + u8 * (a2 + 3 * a3)) * kUp + kTiny;
  out[3] = (a3 + u8 * a3) * kUp + kTiny;
  return out;
}

// The thesis's cheap bound (method notes §2): sup |p^{(k)}/k!| ≤ Σ_{i≥k} C(i,k) |c_i| on [0,1].
template <class S, std::size_t N>
std::array<double, N> taylor_coefficient_bounds_naive(const std::array<S, N>& c) {
  std::array<double, N> out{};
  for (std::size_t k = 0; k < N; ++k) {
    double s = 0;
    for (std::size_t i = k; i < N; ++i) s += poly_detail::binomial(i, k) * c[i].magnitude();
    out[k] = next_up(s * (1 + 0x1p-48));  // the sum of ≤ 8 positive terms rounds by < 16u
  }
  return out;
}

// Range enclosures of an exact-coefficient polynomial over u ∈ [0,1] by three methods (measured
// against each other in tests/render/polynomial_test.cpp).
Interval range_naive(std::span<const double> c);      // c_0 ± Σ_{k≥1} |c_k|
Interval range_horner(std::span<const double> c);     // interval Horner with x = [0,1]
Interval range_bernstein(std::span<const double> c);  // hull of the Bernstein coefficients

// Theorem 4.1 bounds for f = q·e^{-τ} with τ' = σ ≥ 0 on u ∈ [0,1]: given
// sigma_bound[k] ≥ sup|σ^{(k)}/k!| (k = 0..3), emission_bound[j] ≥ sup|q^{(j)}/j!| (j = 0..3) and
// a0 ≥ sup e^{-τ}, produces B_n ≥ sup|f^{(n)}/n!| for n = 0, 1, 2, ... in turn. The exponential's
// Taylor coefficients satisfy A_n = (1/n) Σ_k k c_k A_{n-k} with k·c_k = -σ^{(k-1)}/(k-1)!, so
// their magnitudes are bounded by Ā_n = (1/n) Σ_{k=1}^{4} sigma_bound[k-1] Ā_{n-k}.
class IntegrandDerivativeBounds {
 public:
  static constexpr int kMaxOrder = 96;
  IntegrandDerivativeBounds(const std::array<double, 4>& sigma_bound,
                            const std::array<double, 4>& emission_bound, double a0)
      : sigma_(sigma_bound), emission_(emission_bound) {
    a_[0] = a0;
  }
  // B_n for the next n (first call n = 0). A computed sum of k ≤ 8 positive terms is at least
  // exact·(1-u)^k; the factor 1 + 32u (itself rounded) restores an upper bound at every step.
  double next() {
    constexpr double kPositiveUp = 1 + 0x1p-48;
    const int n = n_;
    ECHO4D_CHECK_MSG(n <= kMaxOrder, "derivative order " << n << " beyond " << kMaxOrder);
    if (n > 0) {
      double s = 0;
      for (int k = 1; k <= std::min(n, 4); ++k) s += sigma_[k - 1] * a_[n - k];
      a_[n] = s / n * kPositiveUp;
    }
    double b = 0;
    for (int j = 0; j <= std::min(n, 3); ++j) b += emission_[j] * a_[n - j];
    ++n_;
    return b * kPositiveUp;
  }
  int order() const { return n_; }

 private:
  std::array<double, 4> sigma_;
  std::array<double, 4> emission_;
  std::array<double, kMaxOrder + 1> a_;  // written before read: no zero fill in the hot path
  int n_ = 0;
};

// B_n for one fixed n (used by the trapezoid, n = 2, and Simpson, n = 4, rules).
double integrand_derivative_bound(const std::array<double, 4>& sigma_bound,
                                  const std::array<double, 4>& emission_bound, double a0, int n);

}  // namespace echo4d::render
