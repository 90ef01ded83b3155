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
                          double length_margin = 0x1p-50);

// The transparency part of constant_bounds alone (the same bounds and estimate), for pieces
// known to emit nothing (I = 0 exactly), where computing I's bounds would be wasted work.
Amended constant_transparency(const ConstantRange& sigma, double length,
                              double length_margin = 0x1p-50);

// Certified bounds of g(σ, Δ) = (1 − e^{−σΔ})/σ for σ >= 0, Δ >= 0 (g = Δ at σ = 0).
Interval attenuated_length(double sigma, double length);

}  // namespace echo4d::render
