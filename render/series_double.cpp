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

using Pair = double __attribute__((vector_size(16)));  // two lanes: â (0), its majorant Ā (1)

struct Reciprocals {
  std::array<double, kMaxTerms + 3> of{};  // fl(1/n): within u·(1/n) of 1/n
  std::array<double, kMaxTerms + 3> up{};  // fl(fl(1/n)·(1 + 2^-48)) ≥ (1/n)(1 + 29u)
  std::array<Pair, kMaxTerms + 3> step{};  // {-of[n], up[n]}: the two recurrences' factors
  std::array<double, kMaxTerms + 3> rounding_weight{};  // 6n + 7, exact
  constexpr Reciprocals() {
    for (int n = 1; n < kMaxTerms + 3; ++n) {
      of[n] = 1.0 / n;
      up[n] = of[n] * kPositiveUp;
      step[n] = Pair{-of[n], up[n]};
    }
    for (int n = 0; n < kMaxTerms + 3; ++n) rounding_weight[n] = 6.0 * n + 7;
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
  const std::array<double, 4> sb = taylor_coefficient_bounds(sigma);
  const std::array<double, 4> eb = taylor_coefficient_bounds(emission);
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
  // Each window entry pairs â_m (lane 0) with Ā_m (lane 1, the majorant, rounded up): the two
  // recurrences have the same shape, so one vector operation does both (SSE2 lanes round exactly
  // like scalar doubles; -ffp-contract=off keeps the products unfused).
  Pair w1 = {1, a0}, w2 = {0, 0}, w3 = {0, 0}, w4 = {0, 0};  // index n, n-1, n-2, n-3
  const Pair s_0 = {s0, sb[0]}, s_1 = {s1, sb[1]}, s_2 = {s2, sb[2]}, s_3 = {s3, sb[3]};
  const Pair q_0 = {q0, eb[0]}, q_1 = {q1, eb[1]}, q_2 = {q2, eb[2]}, q_3 = {q3, eb[3]};
  // Lane 0: t̂_n = Σ q_j â_{n-j}; lane 1: B_n/(1 + 2^-48) = Σ eb_j Ā_{n-j}. Sums of four
  // products as pairs of pairs: ≤ 3 roundings per term (inside γ_4), short dependency chains.
  Pair tb = (q_0 * w1 + q_1 * w2) + (q_2 * w3 + q_3 * w4);
  double sum = 0, weighted = 0, plain = 0;  // Σ t̂_n/(n+1), Σ (6n+7) w_n, Σ w_n
  double remainder = std::numeric_limits<double>::infinity(), rounding = 0;
  int n = 0;
  for (;;) {
    // Term n, the exact double weights and the rounding weight w_n = B_n/(n+1).
    const double b = tb[1] * kPositiveUp;  // B_n
    sum += tb[0] * kRecip.of[n + 1];
    const double w = b * kRecip.of[n + 1];
    weighted += kRecip.rounding_weight[n] * w;
    plain += w;
    // One step on: â_{n+1} = -(Σ σ_{k-1} â_{n+1-k})·fl(1/(n+1)) and the majorant Ā_{n+1} with
    // ≤ 4 roundings down (products, pairs, the product by up[n+1]), which up[] outweighs.
    // (â_{n+1} is wasted on the last term: cheaper than a branch.)
    const Pair next = ((s_0 * w1 + s_1 * w2) + (s_2 * w3 + s_3 * w4)) * kRecip.step[n + 1];
    w4 = w3;
    w3 = w2;
    w2 = w1;
    w1 = next;
    tb = (q_0 * w1 + q_1 * w2) + (q_2 * w3 + q_3 * w4);
    // The Lagrange remainder B_{n+1}/(n+2).
    remainder = tb[1] * kPositiveUp * kRecip.up[n + 2] + underflow;
    ++n;
    rounding = (u * (weighted + double(n) * plain) * kBoundUp + underflow) * kPositiveUp;
    if (remainder + rounding <= budget || remainder <= 0x1p-8 * rounding || n >= kMaxTerms) break;
  }
  out.value = sum;
  out.rounding = std::isfinite(sum) ? rounding : std::numeric_limits<double>::infinity();
  out.remainder = remainder;
  out.terms = n;
  return out;
}

}  // namespace echo4d::render
