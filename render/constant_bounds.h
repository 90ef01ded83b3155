// Piecewise-constant bounds (PCB, method notes §3, thesis eqs. 4.10–4.11) for one piece of a ray
// over which σ ∈ [σ−, σ+] and ε ∈ [ε−, ε+] are known, of length Δ:
//     T ∈ [e^{−σ+ Δ}, e^{−σ− Δ}]
//     I ∈ [ε−·g(σ+, Δ), ε+·g(σ−, Δ)],   g(σ, Δ) = (1 − e^{−σΔ})/σ  (= Δ when σ = 0)
// valid for every σ(t), ε(t) inside those ranges (I is increasing in ε and decreasing in σ
// pointwise). The estimate is the plain piecewise-constant value from the mean σ̄, ε̄:
// ε̄·g(σ̄, Δ) and e^{−σ̄Δ}, the thesis's better-than-midpoint choice (§4.1.2).
//
// Rounding: exp comes from the outward Interval exp; g is evaluated through expm1 with a relative
// margin that covers expm1's and the division's rounding. The length may be uncertain by a
// relative `length_margin` (the caller's sub-pieces, each a rounded difference of doubles, add up
// to Δ only within a few ulps): the bounds hold for every length in Δ·[1 − m, 1 + m].
#pragma once

#include "render/compositing.h"
#include "render/rounding_margins.h"

namespace echo4d::render {

struct ConstantRange {
  double lower = 0;
  double mean = 0;
  double upper = 0;
};

// The composite [I, T] of a piece with σ in `sigma` and ε in `emission`. Requires
// 0 <= lower <= mean <= upper for both and length >= 0 (all finite, except upper = +inf,
// which gives I upper = +inf where ε+ = inf and T lower = 0 where σ+ = inf).
Composite constant_bounds(const ConstantRange& sigma, const ConstantRange& emission, double length,
                          double length_margin = kLengthMargin);

// The transparency part of constant_bounds alone (the same bounds and estimate), for pieces
// known to emit nothing (I = 0 exactly), where computing I's bounds would be wasted work.
Amended constant_transparency(const ConstantRange& sigma, double length,
                              double length_margin = kLengthMargin);

// Certified bounds of g(σ, Δ) = (1 − e^{−σΔ})/σ for σ >= 0, Δ >= 0 (g = Δ at σ = 0). The
// one-sided forms take one expm1 each (the Interval form two): use them where one end is needed.
Interval attenuated_length(double sigma, double length);
double attenuated_length_lower(double sigma, double length);
double attenuated_length_upper(double sigma, double length);

// Certified I and T of a piece of constant σ > 0 (exactly σ over the whole piece) and ε in
// `emission`, over an exact length L, from ONE expm1 (constant_bounds takes two expm1 and two
// exps); T's upper bound is the caller's `transparency_upper` (which must bound e^{−σL}, e.g. a
// corner bound it already has). With x̃ = fl(σL) and m = expm1(−x̃):
// - I = ε·L·φ(σL), φ(x) = (1 − e^{−x})/x = −expm1(−x)/x. glibc's expm1 is within 1 ulp
//   (2^-52 relative) and the division within 2^-53; and since d ln φ / d ln x ∈ [−1, 0], the
//   exact x = σL, within u = 2^-53 of x̃ relatively, moves φ by at most a factor e^{±1.01u}. So
//   φ(σL) ∈ φ̃·[1 − 2^-49, 1 + 2^-49] with φ̃ = fl(−m/x̃) (four times the 2^-51 needed).
// - T = e^{−σL} = e^{−x̃}·e^{−(σL − x̃)} with e^{−x̃} = 1 + expm1(−x̃) ∈ 1 + m ± 2^-51·|m| and
//   e^{−(σL − x̃)} ≥ 1 − u·x̃ (≥ 1 − 2^-52·x̃ below). Cancellation in 1 + m costs at most
//   ~2^-52 absolute, below any tolerance a caster asks of a piece.
// Every product and sum is rounded outward. Only for x̃ in [2^-30, 2^30] (normal, and far from
// φ's 0/0 and from a factor 1 − 2^-52·x̃ that would go nowhere): returns false otherwise, and
// then leaves `out` untouched. The estimates are ε̄·L·φ̃ and 1 + m, clamped into the bounds.
bool constant_sigma_bounds(double sigma, const ConstantRange& emission, double length,
                           double transparency_upper, Composite& out);

}  // namespace echo4d::render
