#include "render/series_double.h"

#include <cmath>
#include <limits>

#include "render/ball.h"
#include "render/float_bits.h"
#include "render/polynomial.h"

namespace echo4d::render {

namespace {

constexpr int kMaxTerms = 90;
constexpr double u = ball_detail::kUnitRoundoff;
// A computed sum or product of ≤ 8 positive terms is at least exact·(1-u)^8: this factor
// (itself ≥ (1-u)^-30 after rounding) restores an upper bound at each step of the majorant.
constexpr double kPositiveUp = 1 + 0x1p-48;
// The rounding bound is u·Σ k_n w_n with k_n ≤ 637 and ≤ 90 positive weights: γ_k ≤ k·u·(1 +
// 2^-43) and the accumulation loses ≤ 100u relative, both inside 1 + 2^-40.
constexpr double kBoundUp = 1 + 0x1p-40;

struct Reciprocals {
  std::array<double, kMaxTerms + 3> of{};  // fl(1/n): within u·(1/n) of 1/n
  std::array<double, kMaxTerms + 3> up{};  // fl(fl(1/n)·(1 + 2^-48)) ≥ (1/n)(1 + 29u)
  constexpr Reciprocals() {
    for (int n = 1; n < kMaxTerms + 3; ++n) {
      of[n] = 1.0 / n;
      up[n] = of[n] * kPositiveUp;
    }
  }
};
constexpr Reciprocals kRecip;

}  // namespace

double SeriesEnclosure::radius() const {
  return next_up(rounding + remainder);
}

SeriesEnclosure power_series_double(const std::array<double, 4>& sigma,
                                    const std::array<double, 4>& emission, double a0,
                                    double budget) {
  SeriesEnclosure out;
  const double s0 = sigma[0], s1 = sigma[1], s2 = sigma[2], s3 = sigma[3];
  const double q0 = emission[0], q1 = emission[1], q2 = emission[2], q3 = emission[3];
  const std::array<double, 4> sb =
      taylor_coefficient_bounds(std::array<Ball, 4>{Ball(s0), Ball(s1), Ball(s2), Ball(s3)});
  const std::array<double, 4> eb =
      taylor_coefficient_bounds(std::array<Ball, 4>{Ball(q0), Ball(q1), Ball(q2), Ball(q3)});
  // Underflow: results in the subnormal range round absolutely, by ≤ 2^-1075 per operation
  // (< 2^11 of them). An error in â_m or in the majorant Ā_m reaches the sums amplified at most
  // by e^{Σ sb_k/(k+1)} ≤ e^40 < 2^58 (sb_k ≥ |σ_k|: the generating function of either
  // recurrence is e^{Σ sb_k u^{k+1}/(k+1)}) times Σ eb_j ≥ Σ|q_j|, so 2^-960·(1 + Σ eb_j)
  // added to both the rounding and the remainder covers all of it.
  const double depth_majorant = ((sb[0] + sb[1] * 0.5) + sb[2] / 3) + sb[3] * 0.25;
  const double q_sum = (eb[0] + eb[1]) + (eb[2] + eb[3]);
  if (!(depth_majorant <= 40) || !(q_sum < 0x1p900)) {
    out.rounding = std::numeric_limits<double>::infinity();
    out.remainder = std::numeric_limits<double>::infinity();
    return out;
  }
  const double underflow = 0x1p-960 * (1 + q_sum);

  // Windows of the last four values, zero before n = 0 (exact zeros: they add no rounding).
  double a1 = 1, a2 = 0, a3 = 0, a4 = 0;    // â_n, â_{n-1}, â_{n-2}, â_{n-3}
  double m1 = a0, m2 = 0, m3 = 0, m4 = 0;   // Ā_n, ... (majorant, rounded up)
  double b = eb[0] * a0 * kPositiveUp;      // B_n
  double sum = 0, weighted = 0, plain = 0;  // Σ t̂_n/(n+1), Σ (6n+7) w_n, Σ w_n
  double remainder = std::numeric_limits<double>::infinity(), rounding = 0;
  int n = 0;
  for (;;) {
    // Term n (â_n is a1), the exact double weights and the rounding weight w_n = B_n/(n+1).
    // Sums of four products as pairs of pairs: ≤ 3 roundings per term (inside γ_4), shorter
    // dependency chains than left to right.
    const double t = (q0 * a1 + q1 * a2) + (q2 * a3 + q3 * a4);
    sum += t * kRecip.of[n + 1];
    const double w = b * kRecip.of[n + 1];
    weighted += double(6 * n + 7) * w;
    plain += w;
    // Majorant one step on: Ā_{n+1}, B_{n+1}, and the Lagrange remainder B_{n+1}/(n+2).
    // ≤ 4 roundings down (products, pairs, the product by up[n+1]), which up[] outweighs.
    const double m_next =
        ((sb[0] * m1 + sb[1] * m2) + (sb[2] * m3 + sb[3] * m4)) * kRecip.up[n + 1];
    m4 = m3;
    m3 = m2;
    m2 = m1;
    m1 = m_next;
    b = ((eb[0] * m1 + eb[1] * m2) + (eb[2] * m3 + eb[3] * m4)) * kPositiveUp;
    remainder = b * kRecip.up[n + 2] + underflow;
    ++n;
    rounding = (u * (weighted + double(n) * plain) * kBoundUp + underflow) * kPositiveUp;
    if (remainder + rounding <= budget || remainder <= 0x1p-8 * rounding || n >= kMaxTerms) break;
    // â_{n} from the window (the new n).
    const double a_next = -((s0 * a1 + s1 * a2) + (s2 * a3 + s3 * a4)) * kRecip.of[n];
    a4 = a3;
    a3 = a2;
    a2 = a1;
    a1 = a_next;
  }
  out.value = sum;
  out.rounding = std::isfinite(sum) ? rounding : std::numeric_limits<double>::infinity();
  out.remainder = remainder;
  out.terms = n;
  return out;
}

}  // namespace echo4d::render
