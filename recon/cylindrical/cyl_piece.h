// Certified integration of one piece of a ray inside one cylindrical cell (issue 6, method 3c):
// the per-piece numerics behind cylcp (recon/cylindrical/cyl_raycast.h) and cylaeb
// (recon/cylindrical/cyl_aeb.h).
//
// The exact ray is p(t) = o + t·d with the doubles of the render::Ray taken as exact. Along it
// the exact fields are the grid's interpolant (trilinear in the index coordinates
// (r/dr, (y − y0)/dy, (φ − φ0)/(2π/nphi)), φ wrapping, r and y clamped into the grid) evaluated
// in real arithmetic at the exact points. Both functions below certify that exact quantity:
// every rounding (of the points o + t·d, of the radius sqrt(x² + z²), of atan2 and of the index
// conversions, of the interpolant's own evaluation, of the integration) is inside the bounds.
//
// - cyl_piece_bounds: σ and ε ranges over the points of t ∈ [ta, tb] from the extreme values of
//   the interpolant over the piece's (r, y, φ) index box (radius from the end points and the
//   closest approach to the axis, φ along the arc swept, the whole turn at the axis), each box
//   widened by bounds on the rounding of positions, radii and angles. Valid for any ta <= tb,
//   whatever cells the piece crosses. The basis of piecewise-constant bounds (PCB).
// - integrate_cyl_piece: certified I = ∫ ε e^{−∫σ} and T = e^{−∫σ} over [ta, tb] for a piece
//   inside one cell. Along the piece (s ∈ [0, 1], h = s − 1/2) the index coordinates are
//   ri(h) = sqrt(q(h))/dr with q a quadratic, yj(h) linear and pk(h) from atan2, so σ(h), ε(h)
//   are not polynomials. Cubic Taylor models (ball coefficients at h = 0 from the Taylor
//   recurrences of sqrt and atan; Lagrange remainders from closed-form bounds of the 4th Taylor
//   coefficients of sqrt(A x² + D) and of atan over the whole piece, given a certified lower
//   bound of the radius there) of ri and pk are composed with the cell's multilinear function,
//   products truncated to cubics with the dropped terms and all remainders bounded, and the
//   cubics go to the certified rules (render/rules.h, Rule::automatic) as SegmentPolynomials with
//   an absolute error. Where the remainder takes too much of the tolerance (near the axis, where
//   sqrt(q) is nearly singular) the piece is bisected, front half first, the back half getting
//   what the front left; after 40 levels or 2048 model builds, PCB bisection (at most 1024
//   pieces) finishes it. A ray exactly on the axis uses ri = 0 where the cell's axis samples
//   agree across k. The estimate is the rules' (or PCB's) estimate, composited.
//   The cell is a hint: the exact points of the piece may leave it by rounding of the crossing
//   parameters (or by more, if the caller's cell is wrong). The interpolant is Lipschitz in the
//   index coordinates with constant max(field) per coordinate, so outside the cell it differs
//   from the cell's multilinear extension by at most 2.01·max(field)·(distance outside, 1-norm);
//   that is added to the absolute error (the distance bounded from the models' ranges, so it also
//   carries their remainders), and pieces more than 1/4 outside go to PCB.
#pragma once

#include <Eigen/Core>
#include <array>
#include <vector>

#include "recon/cylindrical/cyl_field.h"
#include "render/camera.h"
#include "render/constant_bounds.h"
#include "render/segment.h"
#include "render/trilinear_line.h"

namespace echo4d::recon {

// The ray's fixed quantities for bounding pieces (computed once per ray).
struct CylRayGeometry {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction = Eigen::Vector3d::UnitX();
  double a = 0;             // d_x² + d_z² (rounded)
  double t_star = 0;        // closest approach to the axis (when a > 0), within t_star_error
  double t_star_error = 0;  // of the exact −(o_x d_x + o_z d_z)/(d_x² + d_z²)
  double origin_scale = 0;  // max |o_c|

  CylRayGeometry() = default;
  explicit CylRayGeometry(const render::Ray& ray);
};

// (i, j, k) as in CylSegment::cell: i in [0, nr−2], j in [0, ny−2], k in [0, nphi).
using CylCell = std::array<int, 3>;

struct CylPieceBounds {
  // lower <= exact σ(t), ε(t) <= upper for every t in [ta, tb]; `mean` is the interpolant at the
  // piece's midpoint, clamped into the range (an estimate, uncertified).
  render::ConstantRange sigma, emission;
  long evaluations = 0;  // interpolant evaluations spent
};

// Working memory of cyl_piece_bounds (the sample coordinates of a piece's index box), reused
// across pieces and rays: its capacity is the point. One per thread; the casters that call the
// functions below keep one in their own scratch and pass it on. Null: a local one for the call.
struct CylPieceScratch {
  std::vector<double> rs, ys, ps;
};

// Requires ta <= tb, both finite.
CylPieceBounds cyl_piece_bounds(const CylField& field, const CylRayGeometry& ray, double ta,
                                double tb, CylPieceScratch* scratch = nullptr);

// Certified I and T of the piece [ta, tb] (ta < tb, finite) of a ray that lies in cell `cell`
// (see above for what happens when it does not). `met` when both widths are <= tolerance;
// otherwise (tolerance below what double precision or the work caps allow) the bounds are still
// valid. `evaluations` counts Taylor-model builds, rule evaluations and PCB box evaluations.
render::SegmentResult integrate_cyl_piece(const CylField& field, const CylRayGeometry& ray,
                                          const CylCell& cell, double ta, double tb,
                                          double tolerance, CylPieceScratch* scratch = nullptr);

// The models behind integrate_cyl_piece, exposed for tests and for callers that want the
// polynomial form. For h = s − 1/2 ∈ [−1/2, 1/2] (t = ta + s·(tb − ta)), each local cell
// coordinate of the exact point satisfies |exact(h) − Σ mid[n] h^n| <= Σ rad[n] |h|^n + remainder.
struct CylCoordinateModel {
  std::array<double, 4> mid{}, rad{};
  double remainder = 0;
};
struct CylPieceModels {
  bool ok = false;  // false near the axis, where the expansion does not apply
  // ri − i, yj − j and pk − k − m·nphi (m the whole turns that bring the centre nearest the cell).
  CylCoordinateModel u, v, w;
  double excess = 0;  // how far (1-norm, index units) the models' ranges leave [0, 1]³
  // L·σ(s), L·ε(s) on s ∈ [0, 1] with their absolute errors (relative errors 0); filled when ok
  // and excess <= 1/4.
  bool has_polynomials = false;
  render::SegmentPolynomials polynomials;
};
CylPieceModels cyl_piece_models(const CylField& field, const CylRayGeometry& ray,
                                const CylCell& cell, double ta, double tb);

// The same by PCB bisection only (the first-order method: the baseline for benchmarks and the
// fallback near the axis).
render::SegmentResult integrate_cyl_piece_pcb(const CylField& field, const CylRayGeometry& ray,
                                              double ta, double tb, double tolerance,
                                              CylPieceScratch* scratch = nullptr);

}  // namespace echo4d::recon
