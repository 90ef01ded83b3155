// INTERNAL to the rectilinear AEB and FTB casters (rect_aeb.cpp, rect_aeb_geometry_inline.h,
// rect_aeb_walk.cpp): not part of recon's public interface; include recon/rectilinear/rect_aeb.h.
// The per-ray geometry of refinement over a RectHierarchy, split from the refinement loop:
// - descent: a segment goes down the hierarchy while it lies in one child, and is cut where it
//   crosses its node's plane (inline here: it runs per level of every split);
// - segment bounds: PCB bounds of a segment from its node, tightened by the first-order σ model
//   and the ε/σ ratio bounds, and the one-cell quadrature (rect_aeb_geometry_inline.h);
// - the transparency walk (rect_aeb_walk.cpp).
// What each bound certifies is described in rect_aeb.h.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <utility>
#include <vector>

#include "recon/rectilinear/rect_hierarchy.h"
#include "render/compositing.h"
#include "render/float_bits.h"
#include "render/rounding_margins.h"
#include "render/segment.h"

namespace echo4d::recon::rect_aeb_detail {

using render::Composite;
using render::next_up;

inline constexpr double kInf = std::numeric_limits<double>::infinity();

// The ray in grid coordinates: sample (i, j, k) at (i, j, k), point(t) = g0 + t·dg.
struct Line {
  Eigen::Vector3d g0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d dg = Eigen::Vector3d::Zero();
};

// An upper bound of the number of cells the ray's part [t0, t1] can cross: one plus the plane
// crossings, at most |Δg| + 1 per axis.
inline double cells_crossed_bound(const Line& line, double t0, double t1) {
  double n = 1;
  for (int a = 0; a < 3; ++a) n += std::floor(std::fabs(line.dg[a]) * (t1 - t0)) + 1;
  return n;
}

// One segment [t0, t1] of the ray and the smallest node known to contain it.
struct Segment {
  double t0 = 0, t1 = 0;
  HierarchyNode node;
  CellBox box;
  bool bottom = false;           // a cell, or a node integrated whole (whole_levels)
  double last_tolerance = kInf;  // adaptive leaves: tolerance of the last quadrature
  bool walked = false;           // bounded by a transparency walk already
  bool walk_exhausted = false;   // its last walk was exact: no more walks
};

// Where a segment's node divides it, if it crosses the node's split plane.
struct Straddle {
  bool straddles = false;
  double t_split = 0;
  HierarchyNode front, back;
  CellBox front_box, back_box;
};

class Geometry {
 public:
  Geometry(const RectHierarchy& h, const Line& line, bool first_order = false,
           bool emission_ratio = false, bool own_models = false)
      : h_(h),
        line_(line),
        first_order_(first_order),
        emission_ratio_(emission_ratio),
        own_models_(own_models) {}

  const RectHierarchy& hierarchy() const { return h_; }
  const Line& line() const { return line_; }

  // Descends `s` into children while it lies in one child (no split needed), stopping at a
  // node of at most `bottom_cells` cells (marked bottom) or at a node whose plane it crosses
  // (returned).
  // `s.box` must be s.node's box (halves() and the callers' roots set it). The children's boxes
  // are the parent's cut at the plane (the layout's boxes are nested that way), which is
  // cheaper than recomputing them from the node per level.
  Straddle descend(Segment& s, long bottom_cells) const {
    while (!(s.box.is_cell() || s.box.cell_count() <= bottom_cells)) {
      const Straddle st = step(s);
      if (st.straddles) {
        s.bottom = false;
        return st;
      }
    }
    s.bottom = true;
    return {};
  }

  // The two parts of a straddling segment, at the plane (fresh segments: node and box set).
  static std::pair<Segment, Segment> cut(const Segment& s, const Straddle& st) {
    Segment f, b;
    f.t0 = s.t0;
    f.t1 = st.t_split;
    f.node = st.front;
    f.box = st.front_box;
    b.t0 = st.t_split;
    b.t1 = s.t1;
    b.node = st.back;
    b.box = st.back_box;
    return {f, b};
  }

  // The two parts of a straddling segment, each descended as far as it goes.
  std::pair<Segment, Segment> halves(const Segment& s, const Straddle& st,
                                     long bottom_cells) const {
    auto [f, b] = cut(s, st);
    descend(f, bottom_cells);
    descend(b, bottom_cells);
    return {f, b};
  }

  // ---- Segment bounds (rect_aeb_geometry_inline.h) ----

  // PCB bounds of a segment from its node's intervals (exactly I = 0, T = 1 for an empty node).
  Composite bounds(const Segment& s, bool& empty) const;

  // Bounds of a segment without PCB's exponentials, for a ray expected to be walked at once
  // (the walk's result replaces them): T ∈ [0, 1] and I <= ∫ε <= ε_max·L (L with
  // constant_bounds's length margin), I = 0 where nothing emits.
  Composite loose_bounds(const Segment& s, bool& empty) const;

  // Whether the ratio bounds can tighten c's intensity at all, judged from the field bounds
  // alone (a heuristic: it only skips the look-up, never changes a bound that is applied). At
  // the sample where ε = εmax, ε/σ >= εmax/σmax; where σ = σmin, ε/σ >= εmin/σmin; where
  // σ = σmax, ε/σ <= εmax/σmax; where ε = εmin, ε/σ <= εmin/σmin. So r_hi >= max(εmax/σmax,
  // εmin/σmin) and r_lo <= min of the two: if even those leave PCB's interval as it is, the
  // ratio cannot help (the density scene's shaded emission, where the look-up cost 2–9% in
  // interleaved runs).
  // (Multiplied out, q·(1 − T) < I as ε·(1 − T) < I·σ: no divisions on this per-segment path.)
  static bool ratio_may_tighten(const FieldBounds& f, const Composite& c);

  // lower·(1 − T) <= I <= upper·(1 − T) for the path's pieces in the node (RatioBound: pointwise
  // lower·σ <= ε <= upper·σ and ∫σ e^{−τ} = 1 − T for each cell piece as integrated, and the
  // pieces' composite telescopes: Σ T_front·r·(1 − T_i) = r·(1 − ΠT_i)), with T bounded by
  // c.transparency; intersected with c's intensity interval.
  static void tighten_intensity(const RatioBound& r, Composite& c);

  // T = e^{−τ}, τ = ∫σ over the segment ∈ L·(a(m) ± ρ') for the node's affine model a of
  // deviation ρ (RectHierarchy::linear_sigma), m the segment's midpoint. Exact for the ideal
  // line: ∫a along a straight segment is L·a(midpoint) and |σ − a| <= ρ in the box. ρ' adds
  // what moves the certified path's value from that (see rect_aeb.h: each cell piece runs
  // between computed points clamped into its cell, within `pos` of the ideal line per
  // coordinate, with computed lengths that add up to L within the length margin) and the
  // rounding of evaluating a(m).
  // Skipped (PCB's T kept) unless the model's band 2ρ is under half of σ's range over the
  // node: otherwise it cannot tighten T much and only costs time (measured: 10–15% slower on
  // the bone and density scenes when always applied).
  void tighten_transparency(const Segment& s, double sigma_range, render::Amended& t) const;

  // Certified bounds of τ = ∫σ over the segment's certified path, and an estimate.
  struct DepthBound {
    double lower = 0, upper = 0, estimate = 0;
  };

  // τ ∈ L·(a(m) ± ρ') for the node's affine model a of deviation ρ (see tighten_transparency).
  DepthBound affine_depth(const Segment& s, const LinearBound& lb) const {
    const double t_mid = 0.5 * (s.t0 + s.t1);
    const double pos = position_error(s);
    double model = lb.value, evaluated = std::fabs(lb.value), node_magnitude = std::fabs(lb.value);
    double gradient_sum = 0;
    for (int a = 0; a < 3; ++a) {
      const double d = line_.g0[a] + t_mid * line_.dg[a] - lb.centre[a];
      const double term = lb.gradient[a] * d;
      model += term;
      evaluated += std::fabs(term);
      gradient_sum += std::fabs(lb.gradient[a]);
      node_magnitude += std::fabs(lb.gradient[a]) * std::max(std::fabs(s.box.lo[a] - lb.centre[a]),
                                                             std::fabs(s.box.hi[a] - lb.centre[a]));
    }
    // The model's spread over the node weights the pieces' relative length errors.
    const double rho = next_up(next_up(lb.deviation + gradient_sum * pos + 0x1p-48 * evaluated +
                                       render::kLengthMargin * (node_magnitude + lb.deviation)));
    return depth_from_mean(s, model, rho);
  }

  // Generous: 2^8 times the rounding of g0 + t·dg and of the plane crossings, per coordinate.
  double position_error(const Segment& s) const {
    return 0x1p-44 * (1 + line_.g0.cwiseAbs().maxCoeff() +
                      std::max(std::fabs(s.t0), std::fabs(s.t1)) * line_.dg.cwiseAbs().maxCoeff());
  }

  // τ ∈ L·(mean ± ρ) rounded outward, L within constant_bounds's length margin of the pieces'
  // total length (ρ covers every error of the mean value along the certified path).
  static DepthBound depth_from_mean(const Segment& s, double mean, double rho) {
    const double length = s.t1 - s.t0;
    const double length_lo = std::max(0.0, render::next_down(length * (1 - render::kLengthMargin)));
    const double length_hi = next_up(length * (1 + render::kLengthMargin));
    const double low = render::next_down(mean - rho);
    DepthBound d;
    d.lower = low > 0 ? std::max(0.0, render::next_down(low * length_lo)) : 0.0;
    d.upper = next_up(next_up(mean + rho) * length_hi);
    d.estimate = std::max(0.0, mean) * length;
    return d;
  }

  // τ ∈ L·[lower, upper] for σ within [lower, upper] along a piece of length L, rounded outward
  // with constant_bounds's length margin; estimate L·mean.
  static DepthBound range_depth(double lower, double upper, double mean, double length) {
    return {std::max(0.0, render::next_down(lower * length * (1 - render::kLengthMargin))),
            next_up(upper * length * (1 + render::kLengthMargin)), mean * length};
  }

  // ---- The transparency walk (rect_aeb_walk.cpp) ----

  // What bounds a walk piece's intensity by its transparency: nothing emitted (I = 0), or ε/σ
  // bounds r_lo·σ <= ε <= r_hi·σ narrow enough to pin the albedo. Unknown until a stored node's
  // bounds (or a cell's corners) tell; a node's class holds in all its sub-boxes.
  struct WalkClass {
    bool known = false;
    bool dark = false;
    RatioBound ratio{0, 0};
  };

  // One entry of the walk's stack: a piece still to look at and the class it inherits.
  struct WalkEntry {
    Segment segment;
    WalkClass cls;
  };

  // Ratio bounds narrow enough for the walk: the width, which the walk cannot refine, within
  // 2^-20 of the upper (the stored floats' rounding is 2^-23).
  static bool tight(const RatioBound& r) {
    return r.upper < kInf && r.upper - r.lower <= 0x1p-20 * r.upper;
  }

  // The class of a cell from its corners (each ε/σ one correctly rounded division, so one step
  // each way encloses it); unknown if some corner emits without absorbing or the albedo varies.
  static WalkClass cell_class(const render::CellValues& v);

  // The transparency walk (beyond the thesis: a refinement tool between a split and a
  // quadrature). Cuts the segment at its descendants' planes, as refinement would, but keeps
  // only each piece's certified optical depth: a node whose σ is constant, or whose constant or
  // affine bounds (LinearBound, τ = L·a(m) ± ρ') are narrow enough for the budget, gives its τ
  // whole, a cell L·[min, max] of its corners if that fits the budget (exact where σ is
  // constant, the cloud's bar cores) else the exact integral of its cubic
  // (render::segment_optical_depth), a node without σ nothing. The cells of a computed node, or
  // of a stored one that bounds nothing and whose piece crosses at most kWalkCells cells, are
  // visited in ray order by a DDA over its box (cells_in_ray_order). Consecutive pieces of one
  // class (`WalkClass`: dark, or one pinned albedo) make a run with T = e^{−Στ} and, from the ratio
  // bounds (valid in every sub-box of the node that gave them), I ∈ [r_lo(1 − T_hi), r_hi(1 −
  // T_lo)] by the telescoping of tighten_intensity (I = 0 for a dark run); runs are composited
  // front to back. So a run costs two exponentials, a piece a descent and a few flops. `inherited`:
  // the segment's own class if known. Returns false (nothing to use) if some part of the segment
  // has no class down to its cells (emission without absorption, or a varying albedo): then the
  // segment is refined as usual. `exact`: only exact pieces were used (no budget spent).
  // `stack`: working memory (the caller's, reused across rays).
  bool transparency_walk(const Segment& s, const WalkClass& inherited, double tau_budget,
                         Composite& out, long& pieces, bool& exact,
                         std::vector<WalkEntry>& stack) const;

  // τ ∈ L·(mean ± ρ') for the node's multilinear model m of deviation ρ (RectHierarchy::
  // multilinear_sigma): along the ideal line m is a cubic in t, so Simpson's rule on its values at
  // t0, the midpoint and t1 is its exact mean. ρ' adds what moves the certified path's value from
  // that, as in affine_depth: the pieces' points and the three evaluation points lie within
  // `pos` of the ideal line per coordinate, where m's slope along an axis is at most its largest
  // corner difference along that axis over the box's extent (2·G·pos for both), and the
  // evaluations' rounding (a few dozen operations on magnitudes up to Σ|corner|: 2^-44 of it),
  // and the pieces' length errors.
  DepthBound multilinear_depth(const Segment& s, const MultilinearBound& m) const;

  // Calls piece(cell, t0, t1) for the cells of s.box that s crosses, front to back, cut at the
  // cells' planes by the same computed crossings (plane − g0)/dg as the descent (step) uses;
  // stops early (returning false) when piece does.
  template <class Piece>
  bool cells_in_ray_order(const Segment& s, Piece&& piece) const;

  // A run's composite from its class and the bounds of its summed optical depth.
  static Composite run_composite(const WalkClass& cls, double tau_lo, double tau_hi,
                                 double tau_estimate);

  // ---- Descent, one level ----

  // One level of descent: into the child holding the segment, or where it crosses the plane.
  // `s.box` must be s.node's box; the children's boxes are the parent's cut at the plane (the
  // layout's boxes are nested that way), cheaper than recomputing them from the node.
  Straddle step(Segment& s) const {
    const RectHierarchy::Split split = h_.split(s.node);
    const int a = split.axis;
    CellBox low = s.box, high = s.box;
    low.hi[a] = std::min(low.hi[a], split.plane);
    high.lo[a] = split.plane;
    if (!split.has_high) {
      s.node = split.low;
      s.box = low;
      return {};
    }
    if (line_.dg[a] == 0) {
      // Parallel to the plane: wholly on one side (on the plane itself the field is in both
      // children's ranges, so either is valid).
      const bool below = line_.g0[a] < split.plane;
      s.node = below ? split.low : split.high;
      s.box = below ? low : high;
      return {};
    }
    const double t = (split.plane - line_.g0[a]) / line_.dg[a];
    const bool up = line_.dg[a] > 0;
    const HierarchyNode& front = up ? split.low : split.high;
    const HierarchyNode& back = up ? split.high : split.low;
    const CellBox& front_box = up ? low : high;
    const CellBox& back_box = up ? high : low;
    if (t <= s.t0) {
      s.node = back;
      s.box = back_box;
      return {};
    }
    if (t >= s.t1) {
      s.node = front;
      s.box = front_box;
      return {};
    }
    return {true, t, front, back, front_box, back_box};
  }

  // Certified integral of a one-cell segment; its end points are clamped into the cell.
  render::SegmentResult integrate_cell(const Segment& s, render::Rule rule, double tolerance) const;

 private:
  const RectHierarchy& h_;
  Line line_;
  bool first_order_ = false;
  bool emission_ratio_ = false;
  bool own_models_ = false;
};

}  // namespace echo4d::recon::rect_aeb_detail

#include "recon/rectilinear/rect_aeb_geometry_inline.h"
