// Polynomial bounds: containment (never below the true range/derivative found by dense sampling)
// and tightness (never far above it: a bound that is always true but much too wide makes every
// rule do needless work, so the ratios are asserted).
#include "render/polynomial.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <vector>

namespace echo4d::render {
namespace {

constexpr std::uint64_t kSeed = 77031;
constexpr int kSamples = 4001;

template <std::size_t N>
long double value_at(const Coefficients<N>& c, long double x) {
  long double v = 0;
  for (std::size_t k = N; k-- > 0;) v = v * x + c[k];
  return v;
}

template <std::size_t N>
std::pair<long double, long double> sampled_range(const Coefficients<N>& c) {
  long double lo = INFINITY, hi = -INFINITY;
  for (int i = 0; i < kSamples; ++i) {
    const long double v = value_at(c, (long double)i / (kSamples - 1));
    lo = std::min(lo, v);
    hi = std::max(hi, v);
  }
  return {lo, hi};
}

Coefficients<4> random_cubic(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> d(-1, 1);
  return {d(rng), d(rng), d(rng), d(rng)};
}

struct RatioStats {
  std::vector<double> ratios;
  double median() {
    std::sort(ratios.begin(), ratios.end());
    return ratios[ratios.size() / 2];
  }
  double p95() {
    std::sort(ratios.begin(), ratios.end());
    return ratios[ratios.size() * 95 / 100];
  }
};

TEST(Polynomial, RangeBoundsContainSampledRangeAndBernsteinIsTightest) {
  std::mt19937_64 rng(kSeed);
  RatioStats naive, horner, bernstein;
  for (int i = 0; i < 3000; ++i) {
    const auto c = random_cubic(rng);
    const auto [lo, hi] = sampled_range(c);
    const Interval rn = range_naive(c), rh = range_horner(c), rb = range_bernstein(c);
    for (const Interval& r : {rn, rh, rb}) {
      ASSERT_LE((long double)r.lo(), lo) << "seed " << kSeed << " case " << i;
      ASSERT_GE((long double)r.hi(), hi) << "seed " << kSeed << " case " << i;
    }
    // Bernstein's hull is inside the naive bound (|b_i - c_0| ≤ Σ|c_k|), up to rounding.
    EXPECT_LE(rb.hi() - rb.lo(), (rn.hi() - rn.lo()) * (1 + 1e-12));
    const double width = double(hi - lo);
    if (width < 1e-3) continue;
    naive.ratios.push_back((rn.hi() - rn.lo()) / width);
    horner.ratios.push_back((rh.hi() - rh.lo()) / width);
    bernstein.ratios.push_back((rb.hi() - rb.lo()) / width);
  }
  const double mb = bernstein.median(), mh = horner.median(), mn = naive.median();
  std::printf(
      "range width / true width, median (p95): naive %.2f (%.2f), horner %.2f (%.2f), "
      "bernstein %.2f (%.2f)\n",
      mn, naive.p95(), mh, horner.p95(), mb, bernstein.p95());
  // Measured (this seed): Bernstein median 1.00, p95 1.63; interval Horner 1.30; the thesis's
  // naive bound 3.76 (p95 14.7). The asserts leave a little room above the measurement.
  EXPECT_LE(mb, 1.1);
  EXPECT_LE(bernstein.p95(), 2.0);
  EXPECT_LT(mb, mn);
}

// Range of σ along the segment piece [a, a+h] after shift_and_scale: the expansion about the
// piece start keeps the bound tight on short pieces (the thesis's expansion about 0 does not).
TEST(Polynomial, ShiftedExpansionIsTightOnShortPieces) {
  std::mt19937_64 rng(kSeed + 1);
  std::uniform_real_distribution<double> d(0, 1);
  RatioStats shifted;
  for (int i = 0; i < 2000; ++i) {
    std::array<Ball, 4> bern{Ball(d(rng)), Ball(d(rng)), Ball(d(rng)), Ball(d(rng))};
    const auto m = monomial_from_bernstein(bern);
    const double h = 1.0 / 64, a = h * double(rng() % 64);
    const auto local = shift_and_scale(m, a, h);
    Coefficients<4> mids{local[0].mid, local[1].mid, local[2].mid, local[3].mid};
    const auto b = bernstein_from_monomial(local);
    double lo = INFINITY, hi = -INFINITY;
    for (const Ball& x : b) {
      lo = std::min(lo, x.lo());
      hi = std::max(hi, x.hi());
    }
    const auto [slo, shi] = sampled_range(mids);
    ASSERT_LE((long double)lo, slo + 1e-15L);
    ASSERT_GE((long double)hi, shi - 1e-15L);
    // Against the global polynomial sampled on [a, a+h] directly.
    Coefficients<4> global{m[0].mid, m[1].mid, m[2].mid, m[3].mid};
    long double glo = INFINITY, ghi = -INFINITY;
    for (int s = 0; s < 401; ++s) {
      const long double v = value_at(global, a + h * s / 400.0L);
      glo = std::min(glo, v);
      ghi = std::max(ghi, v);
    }
    ASSERT_LE((long double)lo, glo + 1e-14L);
    ASSERT_GE((long double)hi, ghi - 1e-14L);
    const double width = double(ghi - glo);
    if (width > 1e-6) shifted.ratios.push_back((hi - lo) / width);
  }
  std::printf("short pieces (h = 1/64): bernstein width / true width median %.3f p95 %.3f\n",
              shifted.median(), shifted.p95());
  // On short pieces a cubic is nearly linear, so the hull is nearly exact.
  EXPECT_LE(shifted.median(), 1.05);
  EXPECT_LE(shifted.p95(), 1.3);
}

// The exact-double overload (the plain-double power series' derivative bounds) must cover the
// hull of the Bernstein coefficients of every derivative, computed exactly in quad precision from
// the same coefficients (the hull contains the range, so this is stronger than sampling), and
// stay within rounding of it. Scales from denormal to 1e6, mixed signs, zeros.
TEST(Polynomial, ExactDoubleTaylorBoundsCoverTheBernsteinHull) {
  using Quad = __float128;
  constexpr std::uint64_t kHullSeed = kSeed + 5;
  std::mt19937_64 rng(kHullSeed);
  std::uniform_real_distribution<double> d(-1, 1);
  const double scales[] = {1.0, 1e6, 1e-12, 3e-310, 1e-320, 40.0};
  for (int i = 0; i < 6000; ++i) {
    Coefficients<4> c;
    for (double& v : c) v = scales[i % 6] * d(rng) * (rng() % 5 == 0 ? 0.0 : 1.0);
    const auto bound = taylor_coefficient_bounds(c);
    for (int k = 0; k < 4; ++k) {
      // p^{(k)}/k! has monomial coefficients C(j,k) c_j; its Bernstein coefficients on [0,1]
      // are b_i = Σ_{j≤i} C(i,j)/C(n,j) d_j (n = 3 - k), exact in quad for these inputs.
      const int n = 3 - k;
      Quad dk[4] = {};
      for (int j = k; j < 4; ++j) dk[j - k] = Quad(c[j]) * poly_detail::binomial(j, k);
      Quad hull = 0;
      for (int b = 0; b <= n; ++b) {
        Quad acc = 0;
        for (int j = 0; j <= b; ++j)
          acc += Quad(poly_detail::binomial(b, j)) / Quad(poly_detail::binomial(n, j)) * dk[j];
        hull = std::max(hull, acc < 0 ? -acc : acc);
      }
      ASSERT_GE(Quad(bound[k]), hull)
          << "k " << k << " case " << i << " (seed " << kHullSeed
          << "); replay: render_tests "
             "--gtest_filter=Polynomial.ExactDoubleTaylorBoundsCoverTheBernsteinHull";
      // Tight: only the conversion's rounding slack (≤ 8u·Σ C(j,k)|c_j| ≤ 64u·max|c|) on top.
      Quad magnitude = 0;
      for (int j = k; j < 4; ++j) magnitude += Quad(std::fabs(c[j])) * poly_detail::binomial(j, k);
      EXPECT_LE(Quad(bound[k]), hull * (1 + 0x1p-46) + magnitude * 0x1p-49 + 0x1p-999)
          << "k " << k << " case " << i;
    }
  }
}

TEST(Polynomial, TaylorCoefficientBoundsContainAndAreTight) {
  std::mt19937_64 rng(kSeed + 2);
  RatioStats ratio[4], naive_ratio[4];
  for (int i = 0; i < 2000; ++i) {
    const auto c = random_cubic(rng);
    const std::array<Ball, 4> balls{Ball(c[0]), Ball(c[1]), Ball(c[2]), Ball(c[3])};
    const auto bound = taylor_coefficient_bounds(balls);
    const auto naive = taylor_coefficient_bounds_naive(balls);
    for (int k = 0; k < 4; ++k) {
      // k-th derivative / k!: coefficients C(i,k) c_i.
      Coefficients<4> d{};
      for (int j = k; j < 4; ++j) d[j - k] = c[j] * poly_detail::binomial(j, k);
      const auto [lo, hi] = sampled_range(d);
      const long double sup = std::max(std::fabs(lo), std::fabs(hi));
      ASSERT_GE((long double)bound[k], sup) << "k " << k << " case " << i << " seed " << kSeed;
      ASSERT_GE((long double)naive[k], sup);
      if (sup > 1e-3) {
        ratio[k].ratios.push_back(bound[k] / double(sup));
        naive_ratio[k].ratios.push_back(naive[k] / double(sup));
      }
    }
  }
  for (int k = 0; k < 3; ++k) {
    std::printf(
        "sup|p^(%d)/%d!| bound / sampled: bernstein median %.3f p95 %.3f, naive median %.3f\n", k,
        k, ratio[k].median(), ratio[k].p95(), naive_ratio[k].median());
    EXPECT_LE(ratio[k].median(), 1.3) << "k " << k;
    EXPECT_LE(ratio[k].p95(), 2.0) << "k " << k;
    EXPECT_LE(ratio[k].median(), naive_ratio[k].median() * (1 + 1e-9))
        << "k " << k;  // equal when exact
  }
}

// Theorem 4.1: B_n ≥ sup |f^{(n)}/n!| for f = q e^{-τ}. The true Taylor coefficients of f at a
// point t come from the same recurrence with the polynomials re-expanded about t (long double,
// dense t); B_n from the sup-bounds must dominate them, and not by orders of magnitude.
TEST(Polynomial, IntegrandDerivativeBoundsContainAndAreTight) {
  std::mt19937_64 rng(kSeed + 3);
  std::uniform_real_distribution<double> d(0, 1);
  RatioStats ratio[7];
  for (int i = 0; i < 300; ++i) {
    std::array<Ball, 4> sb{Ball(d(rng)), Ball(d(rng)), Ball(d(rng)), Ball(d(rng))};
    std::array<Ball, 4> eb{Ball(d(rng)), Ball(d(rng)), Ball(d(rng)), Ball(d(rng))};
    const auto sigma = monomial_from_bernstein(sb), q = monomial_from_bernstein(eb);
    IntegrandDerivativeBounds bounds(taylor_coefficient_bounds(sigma), taylor_coefficient_bounds(q),
                                     1.0);
    double B[7];
    for (double& b : B) b = bounds.next();
    long double sup[7] = {};
    const auto tau = antiderivative(sigma);
    for (int s = 0; s <= 200; ++s) {
      const double t = s / 200.0;
      const auto qt = shift_and_scale(q, t, 1.0);
      const auto st = shift_and_scale(sigma, t, 1.0);
      long double A[7];
      A[0] = std::exp(-(long double)evaluate(tau, t).mid);
      for (int n = 1; n < 7; ++n) {
        long double acc = 0;
        for (int k = 1; k <= std::min(n, 4); ++k) acc += (long double)st[k - 1].mid * A[n - k];
        A[n] = -acc / n;
      }
      for (int n = 0; n < 7; ++n) {
        long double a = 0;
        for (int j = 0; j <= std::min(n, 3); ++j) a += (long double)qt[j].mid * A[n - j];
        sup[n] = std::max(sup[n], std::fabs(a));
      }
    }
    for (int n = 0; n < 7; ++n) {
      ASSERT_GE((long double)B[n] * (1 + 1e-12L), sup[n]) << "n " << n << " case " << i;
      if (sup[n] > 1e-6) ratio[n].ratios.push_back(B[n] / double(sup[n]));
    }
  }
  for (int n : {2, 4, 6}) {
    std::printf("B_%d / sampled sup|f^(%d)/%d!|: median %.2f p95 %.2f\n", n, n, n,
                ratio[n].median(), ratio[n].p95());
  }
  // The majorant replaces every term by its magnitude, so it overestimates where the terms of
  // f^{(n)} cancel; measured medians 2.0 (n = 2) and 3.9 (n = 4). The step of trapezoid scales
  // with the square root of the ratio and Simpson's with the fourth root, so these cost ~1.4×
  // nodes each. Asserted with headroom: a factor 10 would mean a bound gone loose.
  EXPECT_LE(ratio[2].median(), 3.0);
  EXPECT_LE(ratio[4].median(), 6.0);
}

}  // namespace
}  // namespace echo4d::render
