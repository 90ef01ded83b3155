#include "render/rules.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "render/polynomial.h"
#include "render/series_double.h"
#include "render/util/error.h"

namespace echo4d::render {

namespace {

using Cubic = std::array<Ball, 4>;

// Shares of the tolerance: truncation (both sides, so its width is twice this), the skipped
// tail, and what is left (≥ 0.2 tol) for the rounding radius.
constexpr double kTruncationShare = 0.35;
constexpr double kTailShare = 0.1;

// Largest optical depth across one piece, per rule. The power series's terms grow like
// Δτ^n/n! before they shrink, so a small Δτ keeps the series short and free of cancellation;
// the node rules only need the local attenuation to enter their derivative bounds.
constexpr double kPowerPieceDepthCoarse = 2.0;
// Below ~2^-36 the rounding radius matters: an alternating series's radius grows like e^{2Δτ}
// times its value, so tight tolerances use shorter pieces (measured: the floor of a constant
// cell, σL = √3, drops from 4.8e-14 to 2.3e-14 going from depth 2 to depth 1).
constexpr double kPowerPieceDepthFine = 1.0;
constexpr double kPowerFineBelow = 0x1p-36;
constexpr double kNodePieceDepth = 2.0;
constexpr int kMaxSeriesTerms = 90;

constexpr double kInf = std::numeric_limits<double>::infinity();

// ≥ next_up(x) for x ≥ 0 (every caller passes a magnitude, bound or sum of them) without
// next_up's branches, which the hot path would take a dozen times per integral: for x = m·2^e,
// m ∈ [1,2), x·2^-52 = m·ulp(x) ≥ ulp(x), so the rounded product is at least x + ulp(x); below
// the normal range the added 2^-1074 is the step. At most one ulp looser than next_up.
double round_up_positive(double x) {
  return x * (1 + 0x1p-52) + 0x1p-1074;
}

// ≥ |x| for every x in the ball: Ball::magnitude() with the cheaper rounding above.
double magnitude_up(Ball b) {
  return round_up_positive(std::fabs(b.mid) + b.rad);
}

double round_down_positive(double x) {
  return std::max(0.0, next_down(x));
}

Amended amended_from_ball(Ball b, double floor, double ceiling) {
  Amended a;
  a.lower = std::max(floor, b.lo());
  a.upper = std::min(ceiling, b.hi());
  a.estimate = std::clamp(b.mid, a.lower, a.upper);
  return a;
}

// Rigorous bounds of the exact fields, shared by every rule.
struct FieldBounds {
  double sigma_nominal_max = 0;  // largest nominal Bernstein coefficient (sets piece lengths)
  double emission_max = 0;       // ≥ exact ε̂(s) on [0,1]
  double emission_integral = 0;  // ≥ ∫_0^1 exact ε̂
  double sigma_relative_error = 0;
  double emission_relative_error = 0;
  double sigma_absolute_error = 0;
  double emission_absolute_error = 0;
};

// What the ball rules need about the segment, computed once: nominal monomial coefficients
// (balls carrying the conversion's rounding) and the field bounds.
struct Setup : FieldBounds {
  Cubic sigma_monomial;
  Cubic emission_monomial;
};

// Upper bound of the exact value behind a nominal x ≥ 0.
double exact_upper(double x, double relative_error, double absolute_error) {
  return round_up_positive(round_up_positive(x * (1 + relative_error)) + absolute_error);
}

Cubic as_balls(const std::array<double, 4>& c) {
  return {Ball(c[0]), Ball(c[1]), Ball(c[2]), Ball(c[3])};
}

// ∫_0^1 of a Bernstein cubic is the mean of its coefficients. Summed in pairs, every term goes
// through two roundings: |computed - exact| ≤ γ_2 Σ|b_k| (Higham (4.4)), and 2.01u of the
// computed magnitude (itself within γ_2 below the exact one) covers γ_2; the product by 0.25 is
// exact but for underflow, which `up`'s absolute term covers.
Ball bernstein_integral(const std::array<double, 4>& b) {
  const double mean = ((b[0] + b[1]) + (b[2] + b[3])) * 0.25;
  const double magnitude =
      ((std::fabs(b[0]) + std::fabs(b[1])) + (std::fabs(b[2]) + std::fabs(b[3]))) * 0.25;
  return {mean, ball_detail::up(2.01 * ball_detail::kUnitRoundoff * magnitude)};
}

FieldBounds field_bounds(const SegmentPolynomials& segment) {
  FieldBounds s;
  s.sigma_nominal_max = *std::max_element(segment.absorption.begin(), segment.absorption.end());
  s.sigma_relative_error = segment.absorption_relative_error;
  s.emission_relative_error = segment.emission_relative_error;
  s.sigma_absolute_error = segment.absorption_absolute_error;
  s.emission_absolute_error = segment.emission_absolute_error;
  s.emission_max = exact_upper(*std::max_element(segment.emission.begin(), segment.emission.end()),
                               s.emission_relative_error, s.emission_absolute_error);
  s.emission_integral = exact_upper(magnitude_up(bernstein_integral(segment.emission)),
                                    s.emission_relative_error, s.emission_absolute_error);
  return s;
}

Setup make_setup(const SegmentPolynomials& segment) {
  Setup s;
  static_cast<FieldBounds&>(s) = field_bounds(segment);
  s.sigma_monomial = monomial_from_bernstein(as_balls(segment.absorption));
  s.emission_monomial = monomial_from_bernstein(as_balls(segment.emission));
  return s;
}

// A nominal optical depth (ball) widened to enclose the exact one: τ(1 ± g) ± α.
// (α bounds the rate's error per unit s, so it bounds the depth's over any s ≤ 1.)
Ball exact_depth(Ball nominal, double relative_error, double absolute_error) {
  return {nominal.mid,
          round_up_positive(nominal.rad + relative_error * magnitude_up(nominal) + absolute_error)};
}

// [e^{-x}, e^{x}] ⊂ 1 ± (e^x - 1) for x ≥ 0: the factor by which an uncertain depth scales.
Ball depth_uncertainty_factor(double x) {
  constexpr double u = ball_detail::kUnitRoundoff;
  const double grow = x <= 0x1p-10 ? x * (1 + x) : std::expm1(x) * (1 + 8 * u);
  return {1.0, round_up_positive(grow * (1 + 4 * u))};
}

// T = exp(-τ(1)), τ(1) = ∫σ̂ exactly (the Bernstein mean), widened by the coefficients' error.
Amended transparency_of(const SegmentPolynomials& segment) {
  if (segment.absorption_zero) return {1.0, 1.0, 1.0};
  const Ball depth =
      exact_depth(bernstein_integral(segment.absorption), segment.absorption_relative_error,
                  segment.absorption_absolute_error);
  return amended_from_ball(exp(-depth), 0.0, 1.0);
}

SegmentResult exact_dark_result(const SegmentPolynomials& segment, double tolerance) {
  SegmentResult r;
  r.transparency = transparency_of(segment);
  r.intensity = {0.0, 0.0, 0.0};
  r.met = r.transparency.width() <= tolerance;
  return r;
}

// Largest power of two h ≤ 1 with σ_max·h ≤ depth.
double piece_length(double sigma_max, double depth) {
  if (!(sigma_max > depth)) return 1.0;
  int exponent = 0;
  std::frexp(depth / sigma_max, &exponent);  // depth/σ_max ∈ [2^(e-1), 2^e)
  double h = std::ldexp(1.0, exponent - 1);
  while (h * sigma_max > depth) h *= 0.5;  // the division above rounds
  return h;
}

// Coefficients in the piece's unit variable u of h·f(a + h·u): the rate per unit u.
Cubic local_piece(const Cubic& monomial, double a, double h) {
  Cubic c = shift_and_scale(monomial, a, h);
  if (h != 1.0)
    for (Ball& b : c) b = b * h;
  return c;
}

// Ball τ_loc(1) = Σ c_k/(k+1): the optical depth across a piece.
Ball piece_depth(const Cubic& sigma) {
  return sigma[0] + sigma[1] * 0.5 + sigma[2] / 3.0 + sigma[3] * 0.25;
}

// Node positions on a dyadic grid (k·2^-32, k integer): exact doubles whose differences and
// midpoints are exact too, so the quadrature weights carry no rounding.
constexpr double kGridStep = 0x1p-32;
std::uint64_t grid_index(long i, long n) {
  return ((std::uint64_t(i) << 32) + std::uint64_t(n) / 2) / std::uint64_t(n);
}

// Panels needed for c·h^order ≤ budget (h ≈ 1/n), capped.
long panels_for(double c, double budget, int order, long cap) {
  if (c == 0) return 1;
  const double ratio = c / budget;
  if (!(ratio < double(cap) * double(cap) * double(cap) * double(cap))) return cap;
  const double n = std::ceil(std::pow(ratio, 1.0 / order) * (1 + 1e-9));
  return std::clamp(static_cast<long>(n), 1L, cap);
}

// Truncation below a few ulps of the piece's largest emission is hidden by the nodes' own
// rounding, so asking for less (tol = 0, 1e-300) would only burn work: floor the budget there.
double rounding_floor(const Cubic& emission) {
  double q = 0;
  for (const Ball& c : emission) q += c.magnitude();
  return 0x1p-50 * q;
}

// The integrand f(u) = q(u) e^{-τ(u)} at an exact node.
struct LocalIntegrand {
  Cubic emission;
  std::array<Ball, 5> depth;  // τ_loc, the antiderivative of the local σ
  Ball operator()(double u) const { return evaluate(emission, u) * exp(-evaluate(depth, u)); }
};

// The transparency in front of a piece at a (exact depth: the nominal one widened by the
// field's errors) and the bound front·ε_max·(1 - a) of everything behind it.
struct PieceFront {
  Ball front{1.0};
  double front_hi = 1;
  double rest = 0;
};
PieceFront piece_front(const FieldBounds& fields, Ball nominal_depth, double a) {
  PieceFront f;
  if (a == 0) {  // the first piece (the only one for most low-precision segments): nothing in front
    f.rest = fields.emission_max;
    return f;
  }
  f.front =
      exp(-exact_depth(nominal_depth, fields.sigma_relative_error, fields.sigma_absolute_error));
  f.front_hi = std::min(1.0, f.front.hi());
  f.rest = round_up_positive(round_up_positive(f.front_hi * fields.emission_max) * (1.0 - a));
  return f;
}

// Σ front·local over the pieces, each local integral widened by the uncertainty of its depth.
struct PieceSum {
  Ball intensity{0.0};
  Ball nominal_depth{0.0};
  double tail = 0;
  void add(Ball front, Ball local, double depth_uncertainty, Ball depth_across) {
    intensity =
        fused_add_mul(intensity, front, local * depth_uncertainty_factor(depth_uncertainty));
    nominal_depth = nominal_depth + depth_across;
  }
};

// The intensity from the piece sum: exact ε = nominal·(1 ± g) ± α, and ∫ α e^{-τ} ≤ α.
void finish(Ball intensity, double tail, const FieldBounds& fields, double tolerance,
            SegmentResult& r) {
  intensity = intensity * Ball(1.0, fields.emission_relative_error);
  intensity.rad = round_up_positive(intensity.rad + fields.emission_absolute_error);
  // I ≤ ∫ε (T ≤ 1) is a free upper bound that helps when a rule is loose.
  Amended in = amended_from_ball(intensity, 0.0, kInf);
  in.upper = std::min(fields.emission_integral, round_up_positive(in.upper + tail));
  in.estimate = std::clamp(in.estimate, in.lower, in.upper);
  r.intensity = in;
  r.met = r.intensity.width() <= tolerance && r.transparency.width() <= tolerance;
}
void finish(const PieceSum& sum, const FieldBounds& fields, double tolerance, SegmentResult& r) {
  finish(sum.intensity, sum.tail, fields, tolerance, r);
}

// Sum over pieces (see rules.h). PieceRule(local σ, local q, truncation budget, evaluations)
// returns a ball enclosing ∫_0^1 q(u) e^{-τ_loc(u)} du.
template <class PieceRule>
SegmentResult integrate_by_pieces(const SegmentPolynomials& segment, double tolerance,
                                  double piece_depth_limit, PieceRule&& piece_rule) {
  if (segment.emission_zero) return exact_dark_result(segment, tolerance);
  SegmentResult r;
  r.transparency = transparency_of(segment);
  const Setup setup = make_setup(segment);
  const double h = piece_length(setup.sigma_nominal_max, piece_depth_limit);
  const double truncation_budget = kTruncationShare * tolerance;
  const double tail_budget = kTailShare * tolerance;

  PieceSum sum;
  for (double a = 0; a < 1.0; a += h) {  // a = i·h exactly (h a power of two)
    const PieceFront f = piece_front(setup, sum.nominal_depth, a);
    if (f.rest <= tail_budget || r.evaluations >= kMaxSegmentEvaluations) {
      sum.tail = f.rest;
      break;
    }
    const Cubic sigma = local_piece(setup.sigma_monomial, a, h);
    const Cubic emission = local_piece(setup.emission_monomial, a, h);
    const double budget = truncation_budget * h / f.front_hi;
    const Ball depth_across = piece_depth(sigma);
    sum.add(f.front, piece_rule(sigma, emission, budget, r.evaluations),
            setup.sigma_relative_error * depth_across.hi() + setup.sigma_absolute_error,
            depth_across);
  }
  finish(sum, setup, tolerance, r);
  return r;
}

// ---- power series (Theorem 4.1 recurrences, Lagrange remainder) ----

// Reciprocals 1/n as balls (1/n rounds; |1/n - fl(1/n)| ≤ u·fl(1/n)): a ball product is cheaper
// than the two divisions of Ball / double in the series loop.
struct Reciprocals {
  std::array<Ball, kMaxSeriesTerms + 2> of{};
  Reciprocals() {
    for (int n = 1; n <= kMaxSeriesTerms + 1; ++n)
      of[n] = Ball(1.0 / n, ball_detail::kUnitRoundoff * (1.0 / n));
  }
};
const Reciprocals kReciprocals;

Ball power_piece(const Cubic& sigma, const Cubic& emission, double budget, long& evaluations) {
  IntegrandDerivativeBounds bounds(taylor_coefficient_bounds(sigma),
                                   taylor_coefficient_bounds(emission), 1.0);
  bounds.next();  // B_0: not needed
  // Taylor coefficients of e^{-τ_loc} at u = 0; the recurrences reach back 4 terms, so a ring
  // of 4 (indexed n mod 4) holds all that is needed.
  std::array<Ball, 4> a_exp;
  a_exp[0] = Ball(1.0);
  Ball sum(0.0);
  double remainder = kInf;
  for (int n = 0; n < kMaxSeriesTerms; ++n) {
    if (n > 0) {
      Ball acc(0.0);
      for (int k = 1; k <= std::min(n, 4); ++k)
        acc = fused_add_mul(acc, sigma[k - 1], a_exp[(n - k) & 3]);
      a_exp[n & 3] = -(acc * kReciprocals.of[n]);
    }
    Ball term(0.0);
    for (int j = 0; j <= std::min(n, 3); ++j)
      term = fused_add_mul(term, emission[j], a_exp[(n - j) & 3]);
    sum = fused_add_mul(sum, term, kReciprocals.of[n + 1]);
    ++evaluations;
    remainder = round_up_positive(bounds.next() / double(n + 2));
    // Stop when the remainder meets the budget, or when rounding dominates so that more terms
    // cannot narrow the result (this is what makes tol = 0 terminate).
    if (remainder <= budget || remainder <= 0x1p-8 * sum.rad) break;
  }
  sum.rad = round_up_positive(sum.rad + remainder);
  return sum;
}

double power_piece_depth(double tolerance) {
  return tolerance < kPowerFineBelow ? kPowerPieceDepthFine : kPowerPieceDepthCoarse;
}

// ---- the power rule in plain double (render/series_double.h), balls only as a fallback ----
//
// The series runs on exact double coefficients; each conversion that produces them (Bernstein
// to monomial, the shift to a piece) is accounted for as an absolute error of the field, so
// the piece integral of the computed polynomials ± the series' bound, widened by those errors,
// encloses the piece integral of the nominal fields. A piece whose bound does not fit its
// budget (tight tolerances, where the a-priori bound is looser than a ball's running radius)
// is redone with balls: both enclose the same quantity, so they mix freely.

// The rounding share of a double piece, on top of kTruncationShare (the ball rule leaves its
// rounding the unbudgeted ≥ 0.2 tol; here it is bounded up front, so it can take part of it).
// (Measured: 0.07 let the totals of tight tolerances, 2^-44, exceed them: the emission's
// relative error and the depth factors also take their part there.)
constexpr double kSeriesRoundingShare = 0.02;

// Exact double coefficients and a bound of sup_{[0,1]} |their polynomial - the one they stand
// for|.
struct DoubleCubic {
  std::array<double, 4> c{};
  double error = 0;
};

constexpr double kU = ball_detail::kUnitRoundoff;
constexpr double kPositiveUp = 1 + 0x1p-48;  // covers ≤ 30 roundings of a positive sum

// m = (b0, 3(b1-b0), 3(b2-2b1+b0), (b3-b0) + 3(b1-b2)) from Bernstein coefficients b ≥ 0, with
// a running error bound (Higham §3.3): each rounded result r errs by ≤ u|r| (differences of
// doubles in the subnormal range are exact; a product ×3 there loses ≤ 2^-1075), propagated
// through the exact factors 3. The differences are small for smooth fields, so this bound is
// far below the a-priori γ_4·(7b0 + 12b1 + 6b2 + b3), which cost 2^-44 tolerances their met.
// sup_{[0,1]} |Σ error_k u^k| ≤ Σ_k |error_k|.
DoubleCubic monomial_double(const std::array<double, 4>& b) {
  const double b0 = b[0], b1 = b[1], b2 = b[2], b3 = b[3];
  const double d = b1 - b0, d1 = b2 - 2 * b1, d2 = d1 + b0, e1 = b3 - b0, e2 = b1 - b2;
  const double e3 = 3 * e2;
  DoubleCubic m;
  m.c = {b0, 3 * d, 3 * d2, e1 + e3};
  const double running =
      ((3 * std::fabs(d) + std::fabs(m.c[1])) +
       (3 * (std::fabs(d1) + std::fabs(d2)) + std::fabs(m.c[2]))) +
      ((std::fabs(e1) + 3 * std::fabs(e2)) + (std::fabs(e3) + std::fabs(m.c[3])));
  m.error = kU * running * kPositiveUp + 0x1p-1070;
  return m;
}

// The rate per unit u of the piece [a, a+h] (h·p(a + h·u)). The shift's coefficient k is a sum
// over i ≥ k of C(i,k) m_i a^{i-k} through ≤ 6 roundings, so its error is ≤ γ_6 of that sum of
// magnitudes, and summed over k with the weights h^{k+1} ≤ h·(a+h)^i ≤ h: ≤ h·γ_6·Σ|m_i|.
// Scaling by powers of two is exact but for underflow.
DoubleCubic local_piece_double(const DoubleCubic& m, double a, double h) {
  if (a == 0 && h == 1) return m;
  DoubleCubic out;
  out.c = shift_and_scale(m.c, a, h);
  for (double& x : out.c) x *= h;
  const double magnitude =
      (std::fabs(m.c[0]) + std::fabs(m.c[1])) + (std::fabs(m.c[2]) + std::fabs(m.c[3]));
  out.error = h * (m.error + 6.01 * kU * magnitude) * kPositiveUp + 0x1p-1069;
  return out;
}

// τ across the piece, Σ c_j/(j+1), as a ball around the nominal depth: the coefficients' error
// integrates to ≤ error over u ∈ [0,1]; the sum of 4 rounded terms adds ≤ γ_4 of magnitudes.
Ball depth_double(const DoubleCubic& s) {
  const double d = ((s.c[0] + s.c[1] * 0.5) + s.c[2] / 3) + s.c[3] * 0.25;
  const double magnitude = ((std::fabs(s.c[0]) + std::fabs(s.c[1]) * 0.5) + std::fabs(s.c[2]) / 3) +
                           std::fabs(s.c[3]) * 0.25;
  return {d, (s.error + 4.01 * kU * magnitude) * kPositiveUp + 0x1p-1070};
}

// One piece by the ball series (the fallback of the double path), out of line and without state
// carried across pieces: holding the ball monomials for the rare fallback cost every integral a
// 192-byte zero fill; converting per fallback piece costs ~5 % of that piece's ball series.
[[gnu::noinline]] Ball power_piece_balls(const SegmentPolynomials& segment, double a, double h,
                                         double budget, long& evaluations) {
  const Cubic sigma = local_piece(monomial_from_bernstein(as_balls(segment.absorption)), a, h);
  const Cubic emission = local_piece(monomial_from_bernstein(as_balls(segment.emission)), a, h);
  return power_piece(sigma, emission, budget, evaluations);
}

SegmentResult integrate_power_double(const SegmentPolynomials& segment, double tolerance) {
  SegmentResult r;
  r.transparency = transparency_of(segment);
  const FieldBounds fields = field_bounds(segment);
  const DoubleCubic sigma_monomial = monomial_double(segment.absorption);
  const DoubleCubic emission_monomial = monomial_double(segment.emission);
  const double h = piece_length(fields.sigma_nominal_max, power_piece_depth(tolerance));
  const double double_budget = (kTruncationShare + kSeriesRoundingShare) * tolerance;
  const double tail_budget = kTailShare * tolerance;

  PieceSum sum;
  for (double a = 0; a < 1.0; a += h) {  // a = i·h exactly (h a power of two)
    const PieceFront f = piece_front(fields, sum.nominal_depth, a);
    if (f.rest <= tail_budget || r.evaluations >= kMaxSegmentEvaluations) {
      sum.tail = f.rest;
      break;
    }
    const DoubleCubic sigma = local_piece_double(sigma_monomial, a, h);
    const DoubleCubic emission = local_piece_double(emission_monomial, a, h);
    const Ball depth_across = depth_double(sigma);
    // The computed σ may dip below 0 by its error: e^{-τ} ≤ e^{error} ≤ 1 + 2·error.
    const double a0 = round_up_positive(1 + 2 * sigma.error);
    const double budget = double_budget * h / f.front_hi;
    const double depth_uncertainty =
        fields.sigma_relative_error * magnitude_up(depth_across) + fields.sigma_absolute_error;
    // The a-priori bound is at least ~N·u·sup q with N ≥ 20 terms at such tolerances: below
    // that, go to balls directly rather than pay for both.
    if (budget > 32 * kU * fields.emission_max * h) {
      const SeriesEnclosure series = power_series_double(sigma.c, emission.c, a0, budget);
      r.evaluations += series.terms;
      // ∫ q_nominal e^{-τ} differs from the computed q's by ≤ error·sup e^{-τ} ≤ error·a0.
      const double radius = ball_detail::up(series.radius() + emission.error * a0);
      if (radius <= budget) {
        const Ball local(series.value, radius);
        sum.add(f.front, local, depth_uncertainty + sigma.error, depth_across);
        continue;
      }
    }
    const Ball local = power_piece_balls(
        segment, a, h, kTruncationShare * tolerance * h / f.front_hi, r.evaluations);
    sum.add(f.front, local, depth_uncertainty, depth_across);
  }
  finish(sum, fields, tolerance, r);
  return r;
}

// σ = 0 exactly: I = ∫ε̂, the Bernstein mean, exactly; T = 1.
SegmentResult transparent_result(const SegmentPolynomials& segment, double tolerance) {
  SegmentResult r;
  r.transparency = {1.0, 1.0, 1.0};
  finish(bernstein_integral(segment.emission), 0.0, field_bounds(segment), tolerance, r);
  return r;
}

// ---- trapezoid and Simpson (step from the derivative bound and the budget) ----

Ball trapezoid_piece(const Cubic& sigma, const Cubic& emission, double budget, long& evaluations) {
  // |E| ≤ (b-a)/12 · h² · sup|f''|, and B_2 bounds |f''|/2.
  const double f2 = 2 * integrand_derivative_bound(taylor_coefficient_bounds(sigma),
                                                   taylor_coefficient_bounds(emission), 1.0, 2);
  const double c = round_up_positive(f2 / 12);
  const long n = panels_for(c, std::max(budget, rounding_floor(emission)), 2, kMaxTrapezoidPanels);
  const LocalIntegrand f{emission, antiderivative(sigma)};
  BallAccumulator sum;
  Ball f_prev = f(0.0);
  double u_prev = 0, h_max = 0;
  for (long i = 1; i <= n; ++i) {
    const double u = double(grid_index(i, n)) * kGridStep;
    const Ball f_u = f(u);
    const double w = u - u_prev;  // exact
    sum.add((f_prev + f_u) * (0.5 * w));
    h_max = std::max(h_max, w);
    f_prev = f_u;
    u_prev = u;
  }
  evaluations += n + 1;
  Ball total = sum.result();
  total.rad =
      round_up_positive(total.rad + round_up_positive(c * round_up_positive(h_max * h_max)));
  return total;
}

Ball simpson_piece(const Cubic& sigma, const Cubic& emission, double budget, long& evaluations) {
  // Per panel of width W: |E| ≤ W^5/2880 · sup|f''''|, and B_4 bounds |f''''|/24.
  const double f4 = 24 * integrand_derivative_bound(taylor_coefficient_bounds(sigma),
                                                    taylor_coefficient_bounds(emission), 1.0, 4);
  const double c = round_up_positive(f4 / 2880);
  const long n = panels_for(c, std::max(budget, rounding_floor(emission)), 4, kMaxSimpsonPanels);
  const LocalIntegrand f{emission, antiderivative(sigma)};
  BallAccumulator sum;
  Ball f_prev = f(0.0);
  std::uint64_t k_prev = 0;
  double w_max = 0;
  for (long i = 1; i <= n; ++i) {
    const std::uint64_t k = grid_index(i, n);
    const double u = double(k) * kGridStep;
    const double mid = double(k + k_prev) * (0.5 * kGridStep);  // exact midpoint
    const double w = double(k - k_prev) * kGridStep;
    const Ball f_u = f(u);
    const Ball weighted = fused_add_mul(f_prev + f_u, f(mid), 4.0);
    sum.add(weighted * w / 6.0);
    w_max = std::max(w_max, w);
    f_prev = f_u;
    k_prev = k;
  }
  evaluations += 2 * n + 1;
  const double w4 =
      round_up_positive(round_up_positive(w_max * w_max) * round_up_positive(w_max * w_max));
  Ball total = sum.result();
  total.rad = round_up_positive(total.rad + round_up_positive(c * w4));
  return total;
}

// ---- piecewise-constant bounds ----

// φ(x) = (1 - e^{-x})/x for x ≥ 0 (φ(0) = 1), decreasing: lower and upper enclosures.
// For small x the alternating series gives 1 - x/2 ≤ φ ≤ 1 - x/2 + x²/6 (no 0/0).
struct PhiBounds {
  double lo, hi;
};
PhiBounds phi_bounds(double x) {
  constexpr double u = ball_detail::kUnitRoundoff;
  if (x <= 0x1p-26) {
    const double base = 1.0 - 0.5 * x;
    return {round_down_positive(base), round_up_positive(round_up_positive(base) + x * x)};
  }
  const double v = -std::expm1(-x) / x;  // expm1 ≤ 1 ulp, division 0.5 ulp: within 4u
  return {round_down_positive(v * (1 - 8 * u)), round_up_positive(v * (1 + 8 * u))};
}
double phi_estimate(double x) {
  return x <= 0x1p-26 ? 1.0 - 0.5 * x : -std::expm1(-x) / x;
}

struct ExpBounds {
  double lo, hi;
};
ExpBounds exp_minus_bounds(double x) {  // e^{-x}, x ≥ 0, exp within 2u
  constexpr double u = ball_detail::kUnitRoundoff;
  const double e = std::exp(-x);
  return {round_down_positive(e * (1 - 8 * u)), std::min(1.0, round_up_positive(e * (1 + 8 * u)))};
}

struct PcbPass {
  Amended intensity;
  long pieces = 0;
};

// Lower bound of the exact value behind a nominal x (clamped: the fields are ≥ 0).
double exact_lower(double x, double relative_error, double absolute_error) {
  return round_down_positive(round_down_positive(x * (1 - relative_error)) - absolute_error);
}

PcbPass pcb_pass(const Setup& setup, long n, double tail_budget) {
  const double h = 1.0 / double(n);  // n a power of two: exact
  double t_lo = 1, t_hi = 1, t_est = 1, i_lo = 0, i_hi = 0, i_est = 0;
  PcbPass pass;
  for (long i = 0; i < n; ++i) {
    const double a = double(i) * h;
    const double rest = round_up_positive(round_up_positive(t_hi * setup.emission_max) * (1.0 - a));
    if (rest <= tail_budget) {
      i_hi = round_up_positive(i_hi + rest);
      break;
    }
    const Cubic sigma = local_piece(setup.sigma_monomial, a, h);
    const Cubic emission = local_piece(setup.emission_monomial, a, h);
    // Range of each field over the piece: hull of its Bernstein coefficients, widened from the
    // nominal to the exact field.
    double s_lo = kInf, s_hi = 0, e_lo = kInf, e_hi = 0;
    for (const Ball& b : bernstein_from_monomial(sigma)) {
      s_lo = std::min(s_lo, b.lo());
      s_hi = std::max(s_hi, b.hi());
    }
    for (const Ball& b : bernstein_from_monomial(emission)) {
      e_lo = std::min(e_lo, b.lo());
      e_hi = std::max(e_hi, b.hi());
    }
    s_lo = exact_lower(s_lo, setup.sigma_relative_error, setup.sigma_absolute_error);
    s_hi = exact_upper(s_hi, setup.sigma_relative_error, setup.sigma_absolute_error);
    e_lo = exact_lower(e_lo, setup.emission_relative_error, setup.emission_absolute_error);
    e_hi = exact_upper(e_hi, setup.emission_relative_error, setup.emission_absolute_error);
    // I_k ∈ [ε⁻ φ(σ⁺), ε⁺ φ(σ⁻)] (rates already include the piece length), T_k ∈ [e^{-σ⁺},
    // e^{-σ⁻}].
    const PhiBounds phi_at_hi = phi_bounds(s_hi), phi_at_lo = phi_bounds(s_lo);
    i_lo = round_down_positive(
        i_lo + round_down_positive(t_lo * round_down_positive(e_lo * phi_at_hi.lo)));
    i_hi =
        round_up_positive(i_hi + round_up_positive(t_hi * round_up_positive(e_hi * phi_at_lo.hi)));
    const ExpBounds t_at_hi = exp_minus_bounds(s_hi), t_at_lo = exp_minus_bounds(s_lo);
    t_lo = round_down_positive(t_lo * t_at_hi.lo);
    t_hi = std::min(1.0, round_up_positive(t_hi * t_at_lo.hi));
    // Estimate: the plain piecewise-constant value from midpoint samples (thesis §4.1.2).
    const double s_mid = std::max(0.0, evaluate(sigma, 0.5).mid);
    const double e_mid = std::max(0.0, evaluate(emission, 0.5).mid);
    i_est += t_est * e_mid * phi_estimate(s_mid);
    t_est *= std::exp(-s_mid);
    ++pass.pieces;
  }
  pass.intensity.lower = i_lo;
  pass.intensity.upper = std::min(i_hi, setup.emission_integral);
  pass.intensity.estimate = std::clamp(i_est, i_lo, pass.intensity.upper);
  return pass;
}

// Every coefficient in [0, kMaxRuleCoefficient] (false for inf and NaN too).
bool within_rule_range(const std::array<double, 4>& coefficients) {
  for (double c : coefficients)
    if (!(c <= kMaxRuleCoefficient)) return false;
  return true;
}

// Bounds that need no rule (kMaxRuleCoefficient): I ∈ [0, ∫ε] since T ≤ 1 (+inf where that
// overflows), T the exact depth's where σ is in range, else [0, 1]; never met, never NaN.
SegmentResult a_priori_result(const SegmentPolynomials& segment) {
  SegmentResult r;
  r.transparency =
      within_rule_range(segment.absorption) ? transparency_of(segment) : Amended{0.0, 0.0, 1.0};
  double upper = kInf;
  if (segment.emission_zero)
    upper = 0;
  else if (within_rule_range(segment.emission))
    upper = field_bounds(segment).emission_integral;
  if (!(upper >= 0)) upper = kInf;
  r.intensity = {0.0, 0.0, upper};
  r.met = false;
  return r;
}

}  // namespace

SegmentResult integrate_pcb(const SegmentPolynomials& segment, double tolerance) {
  if (segment.emission_zero) return exact_dark_result(segment, tolerance);
  SegmentResult r;
  r.transparency = transparency_of(segment);
  const Setup setup = make_setup(segment);
  const double target = 0.8 * tolerance;  // leaves room for the bounds' own rounding
  long n = 1;
  for (;;) {
    const PcbPass pass = pcb_pass(setup, n, kTailShare * tolerance);
    r.evaluations += pass.pieces;
    r.intensity = pass.intensity;
    if (r.intensity.width() <= tolerance || n >= kMaxPcbPieces) break;
    // First order: the width shrinks like 1/n; jump to the predicted piece count (power of 2).
    const double factor = r.intensity.width() / target;
    long next = n * 2;
    while (next < kMaxPcbPieces && double(next) < double(n) * factor) next *= 2;
    n = std::min(next, kMaxPcbPieces);
  }
  r.met = r.intensity.width() <= tolerance && r.transparency.width() <= tolerance;
  return r;
}

SegmentResult integrate_trapezoid(const SegmentPolynomials& segment, double tolerance) {
  return integrate_by_pieces(segment, tolerance, kNodePieceDepth, trapezoid_piece);
}

SegmentResult integrate_simpson(const SegmentPolynomials& segment, double tolerance) {
  return integrate_by_pieces(segment, tolerance, kNodePieceDepth, simpson_piece);
}

SegmentResult integrate_power_balls(const SegmentPolynomials& segment, double tolerance) {
  return integrate_by_pieces(segment, tolerance, power_piece_depth(tolerance), power_piece);
}

SegmentResult integrate_power(const SegmentPolynomials& segment, double tolerance) {
  if (segment.emission_zero) return exact_dark_result(segment, tolerance);
  if (segment.absorption_zero) return transparent_result(segment, tolerance);
  return integrate_power_double(segment, tolerance);
}

Rule automatic_rule(double tolerance) {
  // Measured with bench/rules_bench (docs/results/rules.md: 10,000 random unit cells, one core):
  // the power series is the fastest rule at every precision from 2^-4 to 2^-52. With its series
  // in plain double (series_double.h) and the shared setup lean (validation two values per
  // comparison, both fields restricted at once, no ball arithmetic before the series) it is
  // about 2x faster than the ball-arithmetic trapezoid and Simpson rules at 2^-4 and 2^-8, which
  // share that setup. Unlike the thesis's Fig. 4.10, where trapezoid and Simpson win at low
  // precision, here every node of those rules costs an exp while the series costs none per
  // term, and the series' work grows only linearly in the bits. Kept as a function of the
  // tolerance so a re-measurement can move the crossovers.
  (void)tolerance;
  return Rule::power;
}

SegmentResult integrate_polynomials(const SegmentPolynomials& segment, Rule rule,
                                    double tolerance) {
  if (!within_rule_range(segment.absorption) || !within_rule_range(segment.emission))
    return a_priori_result(segment);
  switch (rule) {
    case Rule::pcb:
      return integrate_pcb(segment, tolerance);
    case Rule::trapezoid:
      return integrate_trapezoid(segment, tolerance);
    case Rule::simpson:
      return integrate_simpson(segment, tolerance);
    case Rule::power:
      return integrate_power(segment, tolerance);
    case Rule::automatic:
      return integrate_polynomials(segment, automatic_rule(tolerance), tolerance);
  }
  throw InternalError("integrate_polynomials: unknown rule");
}

Interval optical_depth(const SegmentPolynomials& segment) {
  if (segment.absorption_zero) return Interval(0.0, 0.0);
  const Ball depth =
      exact_depth(bernstein_integral(segment.absorption), segment.absorption_relative_error,
                  segment.absorption_absolute_error);
  return Interval(std::max(0.0, depth.lo()), depth.hi());
}

}  // namespace echo4d::render
