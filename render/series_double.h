// The power series of one piece (Theorem 4.1 recurrences, Lagrange remainder) in plain double,
// with an a-priori bound on its rounding error instead of a ball per operation.
//
// For exact double monomial coefficients σ_j, q_j (the piece's rates in its unit variable u) it
// encloses I = ∫_0^1 q(u) e^{-τ(u)} du, τ(u) = Σ σ_j u^{j+1}/(j+1). The coefficients of e^{-τ}
// follow a_n = -(1/n) Σ_{k=1}^{4} σ_{k-1} a_{n-k}. Rounding (Higham, Ch. 3): every computed â_n
// is a sum over paths 0 → n of products of the weights σ_{k-1}/n, each path carrying one factor
// (1 + θ), |θ| ≤ γ_6, per step (four products summed, the rounded 1/n, the product by it), so
// |â_n - a_n| ≤ γ_{6n} Ā_n with Ā the same recurrence on |σ_j|. The terms t_n = Σ q_j a_{n-j}
// add γ_4 and the sum Σ t_n/(n+1) another γ_{N+2-n}, so with N terms
//   |computed - exact partial sum| ≤ Σ_n γ_{6n+N+7} T̄_n/(n+1),  T̄_n = Σ_j |q_j| Ā_{n-j}.
// T̄_n ≤ B_n, the Theorem 4.1 bound of |f^{(n)}/n!| that the remainder needs anyway (its inputs
// bound |σ_j| and |q_j|, and a0 ≥ 1), so the rounding bound costs two multiply-adds per term.
// It is looser than a ball's running radius (B_n uses sup bounds over [0,1], not the values at
// 0), which is why callers fall back to balls when it does not fit the tolerance.
#pragma once

#include <array>

namespace echo4d::render {

struct SeriesEnclosure {
  double value = 0;      // the computed partial sum
  double rounding = 0;   // ≥ |value - exact partial sum|
  double remainder = 0;  // ≥ |exact partial sum - I| (Lagrange)
  long terms = 0;
  double radius() const;  // rounding + remainder, rounded up
};

// Terms are added until remainder + rounding ≤ budget, until rounding dominates the remainder,
// or until the term cap; the caller checks radius() against what it needs. Requires
// a0 ≥ sup_{[0,1]} e^{-τ} (1 for σ ≥ 0) and finite inputs; gives rounding = ∞ where its
// underflow allowance would not hold (Σ|σ_j|/(j+1) > 40: pieces are much thinner than that).
SeriesEnclosure power_series_double(const std::array<double, 4>& sigma,
                                    const std::array<double, 4>& emission, double a0,
                                    double budget);

}  // namespace echo4d::render
