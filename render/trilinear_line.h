// Restriction of a trilinear cell to a straight segment: σ and ε along the segment are cubic
// polynomials, and their Bernstein coefficients on s ∈ [0, 1] (s = fraction of the way from
// `from` to `to`) are averages of the interpolant at the 8 corners of the axis-aligned box
// spanned by the two end points (the blossom of a multi-affine function):
//   b0 = f(P0),  b1 = mean of the 3 box corners one coordinate away from P0,
//   b2 = mean of the 3 box corners one coordinate away from P1,  b3 = f(P1).
// Every term is a non-negative combination of non-negative corner values, so the coefficients
// are computed without cancellation and with a small relative error bound (SegmentPolynomials).
//
// The segment's world length L is folded into the coefficients (L·σ, L·ε per unit s), so that
// I = ∫_0^1 ε̂(s) e^{-τ(s)} ds with τ(s) = ∫_0^s σ̂. Parametrising by s rather than world
// distance keeps coefficients the size of the optical depth and emission they describe, for
// segments from 1e-12 to cell size alike.
#pragma once

#include <Eigen/Core>
#include <array>

#include "render/ball.h"
#include "render/segment.h"

namespace echo4d::render {

// The exact fields are enclosed by nominal polynomials with exact double coefficients: at every
// s, exact(s) = nominal(s)·(1 + θ) + α with |θ| ≤ relative_error and |α| ≤ absolute_error (for
// a restricted trilinear cell: per Bernstein coefficient, α only from underflow, kAbsoluteError;
// for a field that is only approximated by a cubic, e.g. a Taylor model of a cylindrical cell
// (recon/), α carries the approximation's remainder). Because the coefficients and the Bernstein
// basis are non-negative, the same holds for τ(s) with α·s. The rules integrate
// the nominal polynomials (exact doubles, so only their own rounding enters) and widen by these
// factors where they are smallest: per piece for σ (the transparency in front already carries
// the uncertainty of the depth before it), at the end for ε (I is linear in ε).
struct SegmentPolynomials {
  static constexpr double kAbsoluteError = 0x1p-1040;
  std::array<double, 4> absorption{};  // nominal Bernstein coefficients of L·σ(s), ≥ 0
  std::array<double, 4> emission{};    // nominal Bernstein coefficients of L·ε(s), ≥ 0
  double absorption_relative_error = 0;
  double emission_relative_error = 0;
  double absorption_absolute_error = kAbsoluteError;  // per unit s, ≥ kAbsoluteError
  double emission_absolute_error = kAbsoluteError;
  // All 8 corner values exactly zero (then the field is exactly zero along the segment and the
  // rules can return exact answers: I = 0, or T = 1).
  bool absorption_zero = false;
  bool emission_zero = false;
};

// Values of the trilinear interpolant of `corner` at the 8 corners of the box spanned by p0 and
// p1; box corner a + 2b + 4c takes x from (a ? p1 : p0), y from (b ? p1 : p0), z from (c ? p1 :
// p0). Inputs must be validated (non-negative, finite, points in [0,1]^3).
std::array<Ball, 8> box_corner_values(const std::array<double, 8>& corner,
                                      const Eigen::Vector3d& p0, const Eigen::Vector3d& p1);

// Certified Bernstein coefficients for the segment p0 → p1 of world length `length` (a ball, so
// a length computed with rounding, such as |p1 - p0|, is enclosed exactly).
SegmentPolynomials restrict_to_segment(const CellValues& cell, const Eigen::Vector3d& p0,
                                       const Eigen::Vector3d& p1, Ball length);

// The exact antiderivative τ(s) = ∫_0^s σ̂ in Bernstein form (degree 4): τ_k = (1/4) Σ_{j<k} b_j.
std::array<Ball, 5> optical_depth_bernstein(const std::array<double, 4>& absorption);

// |p1 - p0| as a ball (the Euclidean length in cell units, rounding included).
Ball euclidean_length(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1);

}  // namespace echo4d::render
