// Snyder–Barr incremental traversal of a ray through the cells of a rectilinear volume (method
// notes §4): the ray is clipped to the volume's box once, then each step moves to the neighbour
// across the nearest of the three next grid planes. Per axis the state is the parameter of the
// next crossing and the (constant) parameter increment between crossings; the loop only
// compares and adds: no divisions.
//
// Conventions (they make every ray's cell sequence unique and the integral independent of ties):
// - The ray is origin + t·direction, direction of unit world length, t >= 0; t is world length.
// - A direction component that is exactly zero never crosses a plane along that axis (its next
//   crossing is +inf; nothing is divided by it).
// - A ray lying exactly in a grid plane (zero component, coordinate on an integer plane) is
//   assigned the cell on the plane's upper side, except on the volume's last plane, where it is
//   the cell below. Both neighbours give the same integral (σ and ε are continuous).
// - When two or three planes are crossed at the same t (through an edge or a corner), the
//   crossings are taken in axis order x, y, z; the zero-length segments in between are skipped.
// - Segments shorter than rounding (t_exit <= t_enter) are skipped.
//
// Entry and exit points are in the cell's own coordinates [0,1]^3. On the crossed face the
// coordinate is exactly 0 or 1, and each segment starts exactly where the previous one ended, so
// the segments form one continuous path (in world space) whatever the rounding of the others.
//
// That path is not the exact ray: its points differ from origin + t·direction by rounding (the
// world-to-grid conversion, the accumulated crossings, clamping into the cell), and the clip's
// t_enter, t_exit differ from the exact box crossings. GridLine (recon/grid/ray_clip.h) and
// position_error bound the first, BoxClip::t_error (ray_clip.h) the second, and GeometryAllowance
// turns both into a widening of a certified interval of the path's integral, so that it contains
// the exact ray's (see there).
#pragma once

#include <Eigen/Core>
#include <array>
#include <limits>
#include <type_traits>

#include "recon/grid/ray_clip.h"
#include "recon/grid/rect_volume.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/compositing.h"
#include "render/rounding_margins.h"

namespace echo4d::recon {

// A rigorous bound (grid units, summed over the axes: the l1 distance) of the distance between
// the point cell + p and the exact ray's point g0* + t·dg* (the computed g(t), the rounding of
// computing it, and GridLine's errors). p is in cell coordinates.
double position_error(const GridLine& line, double t, const std::array<int, 3>& cell,
                      const Eigen::Vector3d& p);

// position_error for the many points of one ray's traversal, cheaper: the terms that do not
// depend on the point (GridLine's errors, and the rounding of computing g(t), each at most u of
// a result bounded by |g0| + R·|dg| + n for |t| <= R and cells of a volume of n samples per axis)
// are bounded once per ray, leaving per point the computed difference itself.
class PositionErrors {
 public:
  PositionErrors(const GridLine& line, double reach, const std::array<int, 3>& dims);
  double operator()(double t, const std::array<int, 3>& cell, const Eigen::Vector3d& p) const {
    double sum = 0;
    for (int a = 0; a < 3; ++a)
      sum += std::fabs(((line_.g0[a] + t * line_.dg[a]) - cell[a]) - p[a]);
    // (1 + 2^-50) covers u of the last difference and the sum's own rounding.
    return sum * (1 + render::kSumMargin) + constant_;
  }

 private:
  GridLine line_;
  double constant_ = 0;
};

// What the geometry allowance needs to know of the data: bounds of σ and ε over the volume, and
// Lipschitz constants per grid unit in the l1 norm, |f(x) − f(y)| ≤ L·Σ_a |x_a − y_a|. For the
// piecewise trilinear field any bound of the differences between neighbouring samples will do
// (the derivative along an axis interpolates the cell's edge differences); points just outside
// the box see the field extended by clamping onto it, which keeps both.
struct FieldLimits {
  double sigma_max = 0, emission_max = 0;
  double sigma_lipschitz = 0, emission_lipschitz = 0;
};

// From the samples (one pass over the volume; samples are >= 0): the largest samples, and the
// ranges max − min as Lipschitz constants.
FieldLimits field_limits(const grid::RectVolume& volume);

// What separates a certified interval of the integral along a computed path from the exact
// ray's. The path is a chain of straight pieces, each in one cell, piece k integrated over
// parameter length ℓ̃_k = fl(t1 − t0) from a point within η_k (l1, grid units) of the exact ray's
// point at t0 to one within η_k of the exact point at t1. With ℓ* = t1 − t0 (|ℓ̃ − ℓ*| ≤ Δℓ =
// 2^-52·ℓ̃) and both paths parametrised by the fraction λ ∈ [0,1] (the two points at λ are within
// η: each path is affine in λ and a norm is convex), σ̄, ε̄, L_σ, L_ε the FieldLimits:
//   τ = ℓ·∫σ dλ:             |τ̃ − τ*| ≤ Δτ = Δℓ·σ̄ + ℓ*·L_σ·η, and likewise for every prefix;
//   I = ℓ·∫ε·e^{−τ(λ)} dλ:  |Ĩ − I*| ≤ ΔI = Δℓ·ε̄ + ℓ*·L_ε·η + ℓ*·ε̄·Δτ
// (splitting ℓ̃∫ε̃ẽ − ℓ*∫εe into (ℓ̃−ℓ*)∫ε̃ẽ + ℓ*∫(ε̃−ε)ẽ + ℓ*∫ε(ẽ−e), |ẽ−e| ≤ |τ̃−τ| as
// e^{−x} is 1-Lipschitz on x >= 0). Over the ray, with B = ΣΔτ_k, every front transparency of
// the exact ray is within e^{±B} of the path's: T*_k ∈ T̃_k·e^{±B}, T̃_k the path's transparency
// in front of piece k. As I* = Σ T*_k·I*_k and I*_k ∈ Ĩ_k ± ΔI_k,
//   I* <= e^{B}·Σ T̃_k·(Ĩ_k + ΔI_k) = e^{B}·(Ĩ + A),  I* >= e^{−B}·(Ĩ − A),  A = Σ w_k·ΔI_k
// for any w_k >= T̃_k: the error of a piece counts only as much as the path in front lets it
// through. With w_k = 1 (no knowledge of the front) A is the plain sum, and behind opaque
// matter it is what kept the width of a ray through σ ≈ 300 at 2.3e-10 whatever the tolerance;
// cp passes each piece the product of the corner-minimum transparency bounds in front of it.
// Inside a piece the same holds: where σ >= σ_m on the piece (σ_m its corners' minimum less
// L_σ·η for the exact ray, which may lie up to η outside the cell), both depths at λ are at
// least c·λ with c = (1 − 2^-52)·ℓ̃·σ_m, so ẽ <= e^{−cλ} and |ẽ − e| <= |τ̃ − τ|·e^{−cλ} (the
// mean value theorem; e^{−x} has slope at most e^{−min} between the two). Each of the three
// terms of ΔI then carries ∫₀¹ e^{−cλ} dλ <= f = min(1, 1/c) instead of 1: ΔI_k·f_k. So
//   I* ∈ [(I_lo − A)·e^{−B}, (I_hi + A)·e^{B}],  T* ∈ [T_lo·e^{−B}, T_hi·e^{B}].
// The clip: the exact ray's part in the box may be longer or shorter than the path's by front
// and back slivers of total length s (`slack`); a sliver adds at most ε̄·s and changes the
// attenuation of the rest by a factor within e^{±σ̄·s}, so also
//   I* ∈ [I_lo·e^{−σ̄s} − ε̄s, I_hi·e^{σ̄s} + ε̄s],  T* ∈ [T_lo·e^{−σ̄s}, T_hi·e^{σ̄s}].
// widen() applies both. For rays a few ulps off their path all terms are ~1e-15 of the ray's
// intensity scale, and exactly 0 where there is nothing to widen (an empty volume stays exactly
// I = 0, T = 1).
class GeometryAllowance {
 public:
  FieldLimits limits;
  double slack = 0;  // s

  // Accounts for one piece of computed length `length` whose end points are within `eta` of
  // the exact ray's (position_error), behind a path whose transparency is at most
  // `front_transparency` (w_k, in [0, 1]). The terms only grow when pieces are merged (ΔI has
  // ℓ·Δτ(ℓ)) under the largest of their weights, so one call for a whole path of total length
  // Σℓ̃, a common η and weight 1 covers any partition of it (also with a σ lower bound common to
  // the whole path: allowance_of in rect_aeb.cpp says why).
  // `sigma_min` (default 0: unknown) is a lower bound of σ on the piece's cells (their corners'
  // minimum, or a hierarchy node's lower bound).
  void add_piece(double length, double eta, double front_transparency = 1, double sigma_min = 0);
  // How much widen() can add to the width of an intensity interval whose upper end is at most
  // `intensity_upper` (not rounded: for budgets, which keep their own margin).
  double width_estimate(double intensity_upper) const;
  // The part of `tolerance` an integration may use so that widen() keeps the interval within
  // it: tolerance less width_estimate (at intensity_upper + tolerance) and widen's own rounding;
  // all of it where widen changes nothing, and also where the allowance would take over half
  // (a clip too uncertain for the tolerance: it cannot be met either way).
  double budget(double tolerance, double intensity_upper) const;
  render::Composite widen(const render::Composite& c) const;

  double intensity() const;  // A (before widen's margin for its own summation)
  double depth() const;      // B
  double length() const { return sum_l_; }

 private:
  // B is linear in Σℓ̃ and Σℓ̃η over the pieces (ℓ̃, η each piece's), A in the same sums and
  // Σℓ̃², Σℓ̃²η, each term weighted by its piece's w·f; a piece costs six additions. Σℓ̃ also caps
  // the result: I* <= ε̄·(Σℓ̃ + s).
  double sum_l_ = 0, sum_l_eta_ = 0;
  double weighted_l_ = 0, weighted_l_eta_ = 0, weighted_l2_ = 0, weighted_l2_eta_ = 0;
};

struct CellSegment {
  std::array<int, 3> cell{0, 0, 0};
  double t_enter = 0;
  double t_exit = 0;
  Eigen::Vector3d from = Eigen::Vector3d::Zero();  // cell coordinates at t_enter
  Eigen::Vector3d to = Eigen::Vector3d::Zero();    // cell coordinates at t_exit
  double length() const { return t_exit - t_enter; }
};

// Iterator form, for consumers that pause a ray (slab queues) or stop early:
//   RectTraversal walk(volume, ray);
//   CellSegment s;
//   while (walk.next(s)) { ... }
// Holds no heap memory.
class RectTraversal {
 public:
  RectTraversal(const grid::RectVolume& volume, const render::Ray& ray);
  // Walks only the part a cut-away keeps (clip_to_volume with the region).
  RectTraversal(const grid::RectVolume& volume, const render::Ray& ray,
                const render::ClipRegion& region);

  bool hit() const { return clip_.hit; }
  const BoxClip& clip() const { return clip_; }
  const GridLine& line() const { return line_; }
  // Fills the next non-empty segment; false when the ray has left the volume.
  bool next(CellSegment& segment);
  // Jumps ahead: when t is past where the next segment would start, the next segment starts at
  // parameter t instead, in the cell holding the computed point g(t) (the constructor's
  // conventions). The part jumped over yields no segment, so the path is continuous except there
  // (a caller that skips must account for that part itself: cp skips only exactly empty space).
  // Returns false (and ends the traversal) when t is at or beyond the box exit, or when the walk
  // has ended and t is not past its last segment.
  bool skip_to(double t);

 private:
  void start_at(double t);  // cell, crossings and entry point from g(t)

  GridLine line_;
  BoxClip clip_;
  bool done_ = true;
  double t_ = 0;                    // where the next segment starts
  std::array<int, 3> cell_{};       // current cell
  std::array<int, 3> step_{};       // +1, -1 or 0 per axis
  std::array<int, 3> last_cell_{};  // cells()-1 per axis
  Eigen::Vector3d t_next_;          // t of the next plane crossing per axis (+inf if none)
  Eigen::Vector3d t_delta_;         // t between successive crossings per axis (+inf if none)
  Eigen::Vector3d from_;            // entry point of the current cell (cell coordinates)
};

// Callback form: consume(const CellSegment&) for each segment, front to back. If the consumer
// returns bool, returning false stops the traversal. Returns the number of segments visited.
template <class Consumer>
long traverse(const grid::RectVolume& volume, const render::Ray& ray, Consumer&& consume) {
  RectTraversal walk(volume, ray);
  CellSegment segment;
  long count = 0;
  while (walk.next(segment)) {
    ++count;
    if constexpr (std::is_same_v<std::invoke_result_t<Consumer&, const CellSegment&>, bool>) {
      if (!consume(static_cast<const CellSegment&>(segment))) break;
    } else {
      consume(static_cast<const CellSegment&>(segment));
    }
  }
  return count;
}

}  // namespace echo4d::recon
