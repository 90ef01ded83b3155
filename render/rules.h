// The four controlled-precision rules for one segment inside one trilinear cell (method notes §3,
// thesis §4.1), each returning certified [lower, estimate, upper] for the intensity I and the
// transparency T, plus the automatic choice among them.
//
// Shared structure: the segment (s ∈ [0,1], coefficients from trilinear_line.h) is cut into
// pieces of equal power-of-two length h, small enough that the optical depth across a piece is at
// most a rule-specific amount (so exponentials never cancel catastrophically and local derivative
// bounds carry the local attenuation). Each piece is integrated in its own unit variable
// u ∈ [0,1] (expansion about the piece start) and weighted by the ball enclosure of the
// transparency in front of it; the truncation budget of a piece is relaxed by that transparency
// (thesis §4.2). Once the transparency times the largest emission left is below a share of the
// tolerance, the rest of the segment is bounded by [0, that product] and skipped. T is always
// exp(-τ(1)) with τ the exact quartic optical depth, so its interval is tight for every rule.
//
// Rounding: every quantity is a Ball (render/ball.h), or, in the power rule's hot path, a plain
// double with an a-priori rounding bound (render/series_double.h), so the returned bounds
// contain the exact integral of the interpolated data including all floating-point error. `met` is
// false only when the requested tolerance is below what the rounding (or, for pcb and trapezoid, a
// work cap: see kMaxPcbPieces, kMaxTrapezoidPanels) allows.
#pragma once

#include "render/interval.h"
#include "render/segment.h"
#include "render/trilinear_line.h"

namespace echo4d::render {

// Work caps of the low-order rules (first and second order: reaching 2^-50 would take ~10^15
// pieces or ~10^8 panels). Beyond them the rule returns its valid but wider bounds, met = false.
inline constexpr long kMaxPcbPieces = 1L << 18;
inline constexpr long kMaxTrapezoidPanels = 1L << 20;
inline constexpr long kMaxSimpsonPanels = 1L << 16;
// Work cap of one segment, every rule: once its pieces have taken this many evaluations, the rest
// of the segment is bounded by [0, transparency in front × ε_max × length left] and the result is
// unmet. Without it, a segment of many pieces (σ·L ~ 1e305 makes ~1e305 pieces of optical depth 2)
// at a tolerance whose tail bound never falls below it (tolerance 0) would never end.
inline constexpr long kMaxSegmentEvaluations = 1L << 22;
// Largest Bernstein coefficient (σ or ε times the segment length) the rules integrate: beyond,
// the monomial conversions and their error bounds could overflow to inf or NaN, so the rules
// answer the a-priori bounds I ∈ [0, ∫ε] (or [0, +inf)), T ∈ [0, 1] (the exact one where σ is in
// range), unmet. 2^960 ≈ 1e289: far beyond any physical value, far below where sums of a few
// coefficients times small constants overflow.
inline constexpr double kMaxRuleCoefficient = 0x1p960;

SegmentResult integrate_pcb(const SegmentPolynomials& segment, double tolerance);
SegmentResult integrate_trapezoid(const SegmentPolynomials& segment, double tolerance);
SegmentResult integrate_simpson(const SegmentPolynomials& segment, double tolerance);
SegmentResult integrate_power(const SegmentPolynomials& segment, double tolerance);
// The power rule with a ball per operation throughout (what integrate_power falls back to per
// piece when its plain-double rounding bound does not fit the tolerance): kept callable so the
// tests can compare the two and the bench can measure what the double path saves.
SegmentResult integrate_power_balls(const SegmentPolynomials& segment, double tolerance);

// The rule `automatic` uses for an absolute tolerance (crossovers measured by bench/rules_bench).
Rule automatic_rule(double tolerance);

// The certified optical depth τ = ∫σ over the segment: the exact integral of its cubic
// (the Bernstein mean), widened by the coefficients' rounding, so lower <= exact <= upper, lower
// >= 0. What every rule's T is exp(−·) of; alone it serves refinements that need only the
// transparency (AEB's transparency walk, recon/rectilinear/rect_aeb.cpp).
Interval optical_depth(const SegmentPolynomials& segment);

// Dispatch (Rule::automatic resolved by automatic_rule).
SegmentResult integrate_polynomials(const SegmentPolynomials& segment, Rule rule, double tolerance);

}  // namespace echo4d::render
