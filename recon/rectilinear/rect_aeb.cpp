#include "recon/rectilinear/rect_aeb.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>

#include "recon/rectilinear/rect_raycast.h"
#include "recon/rectilinear/rect_traversal.h"
#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/interval.h"
#include "render/image_driver.h"
#include "render/span_tree.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {
namespace {

using render::Composite;
using render::next_up;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Below this tolerance (relative to the segment's intensity bound, and absolute for its
// transparency, which is at most 1) an adaptive leaf asks for machine precision instead and is
// closed: the power series reaches ~2^-52 at little more cost than 2^-44.
constexpr double kMachineFloor = 0x1p-44;
// A revisited adaptive leaf asks for at least this much more precision than last time, so a
// leaf is integrated a handful of times at most.
constexpr double kRevisitFactor = 16;
// The transparency walk looks at stored nodes every kWalkEvery-th depth (see transparency_walk).
constexpr int kWalkEvery = 3;
// The walk takes a stored node's piece cell by cell (as a computed node's) when it crosses at
// most this many cells: the size of the bricks that are computed, not stored.
constexpr double kWalkCells = 8;
// Rays of a row that skip the mixed walk after it failed on their left neighbour.
constexpr int kMixedWalkWait = 7;
// A segment of several classes is walked only if its error estimate exceeds this many δ.
constexpr double kMixedWalkError = 8;

// The ray in grid coordinates: sample (i, j, k) at (i, j, k), point(t) = g0 + t·dg.
struct Line {
  Eigen::Vector3d g0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d dg = Eigen::Vector3d::Zero();
};

// An upper bound of the number of cells the ray's part [t0, t1] can cross: one plus the plane
// crossings, at most |Δg| + 1 per axis.
double cells_crossed_bound(const Line& line, double t0, double t1) {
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

  // PCB bounds of a segment from its node's intervals (exactly I = 0, T = 1 for an empty node).
  Composite bounds(const Segment& s, bool& empty) const {
    const FieldBounds f = h_.bounds(s.node, s.box);
    empty = f.empty();
    if (empty) return Composite{};
    Composite c;
    if (f.emission.upper == 0) {  // no emission: I = 0 exactly
      c.transparency = render::constant_transparency(f.sigma, s.t1 - s.t0);
    } else {
      c = render::constant_bounds(f.sigma, f.emission, s.t1 - s.t0);
    }
    // I and T are bounded separately, so a tighter T from the first-order model of σ can
    // replace PCB's T alone (PCB's I stays valid).
    if (first_order_ && f.sigma.upper > f.sigma.lower)
      tighten_transparency(s, f.sigma.upper - f.sigma.lower, c.transparency);
    // After T's tightening: the ratio bound is as tight as the T it uses. Not for bottom
    // segments (≤ 2^whole_levels cells) with inherited σ models: where they matter they get a
    // quadrature anyway, and the look-up there cost 3–5% at tight tolerances (measured in
    // interleaved runs). With their own models (implicit_models) their T can be tight, and the
    // ratio then spares quadratures.
    if (emission_ratio_ && (!s.bottom || own_models_) && f.emission.upper > 0 &&
        ratio_may_tighten(f, c))
      tighten_intensity(h_.emission_ratio(s.node), c);
    return c;
  }

  // Bounds of a segment without PCB's exponentials, for a ray expected to be walked at once
  // (the walk's result replaces them): T ∈ [0, 1] and I <= ∫ε <= ε_max·L (L with
  // constant_bounds's length margin), I = 0 where nothing emits.
  Composite loose_bounds(const Segment& s, bool& empty) const {
    const FieldBounds f = h_.bounds(s.node, s.box);
    empty = f.empty();
    if (empty) return Composite{};
    const double length = next_up((s.t1 - s.t0) * (1 + 0x1p-50));
    const double upper = next_up(f.emission.upper * length);
    Composite c;
    c.transparency = {0.0, 0.5, 1.0};
    c.intensity = {0.0, 0.5 * upper, upper};
    return c;
  }

  // Whether the ratio bounds can tighten c's intensity at all, judged from the field bounds
  // alone (a heuristic: it only skips the look-up, never changes a bound that is applied). At
  // the sample where ε = εmax, ε/σ >= εmax/σmax; where σ = σmin, ε/σ >= εmin/σmin; where
  // σ = σmax, ε/σ <= εmax/σmax; where ε = εmin, ε/σ <= εmin/σmin. So r_hi >= max(εmax/σmax,
  // εmin/σmin) and r_lo <= min of the two: if even those leave PCB's interval as it is, the
  // ratio cannot help (the density scene's shaded emission, where the look-up cost 2–9% in
  // interleaved runs).
  // (Multiplied out, q·(1 − T) < I as ε·(1 − T) < I·σ: no divisions on this per-segment path.)
  static bool ratio_may_tighten(const FieldBounds& f, const Composite& c) {
    if (!(f.sigma.upper > 0)) return false;  // σ = 0: no finite ratio
    const double absorbed_max = 1 - c.transparency.lower, absorbed_min = 1 - c.transparency.upper;
    const bool both = f.sigma.lower > 0;  // else εmin/σmin says nothing
    const bool upper =
        f.emission.upper * absorbed_max < c.intensity.upper * f.sigma.upper &&
        (!both || f.emission.lower * absorbed_max < c.intensity.upper * f.sigma.lower);
    const bool lower =
        f.emission.upper * absorbed_min > c.intensity.lower * f.sigma.upper &&
        (!both || f.emission.lower * absorbed_min > c.intensity.lower * f.sigma.lower);
    return upper || lower;
  }

  // lower·(1 − T) <= I <= upper·(1 − T) for the path's pieces in the node (RatioBound: pointwise
  // lower·σ <= ε <= upper·σ and ∫σ e^{−τ} = 1 − T for each cell piece as integrated, and the
  // pieces' composite telescopes: Σ T_front·r·(1 − T_i) = r·(1 − ΠT_i)), with T bounded by
  // c.transparency; intersected with c's intensity interval.
  static void tighten_intensity(const RatioBound& r, Composite& c) {
    render::Amended& i = c.intensity;
    const render::Amended& t = c.transparency;
    double lower = i.lower, upper = i.upper;
    if (r.upper < kInf) upper = std::min(upper, next_up(r.upper * next_up(1 - t.lower)));
    if (r.lower > 0 && r.lower < kInf)
      lower = std::max(lower, render::next_down(r.lower * render::next_down(1 - t.upper)));
    if (!(lower <= upper)) return;  // both enclose I, so this cannot happen; keep PCB's
    i.lower = lower;
    i.upper = upper;
    i.estimate = std::clamp(i.estimate, lower, upper);
  }

  // T = e^{−τ}, τ = ∫σ over the segment ∈ L·(a(m) ± ρ') for the node's affine model a of
  // deviation ρ (RectHierarchy::linear_sigma), m the segment's midpoint. Exact for the ideal
  // line: ∫a along a straight segment is L·a(midpoint) and |σ − a| <= ρ in the box. ρ' adds
  // what moves the certified path's value from that (see the header: each cell piece runs
  // between computed points clamped into its cell, within `pos` of the ideal line per
  // coordinate, with computed lengths that add up to L within the length margin) and the
  // rounding of evaluating a(m).
  // Skipped (PCB's T kept) unless the model's band 2ρ is under half of σ's range over the
  // node: otherwise it cannot tighten T much and only costs time (measured: 10–15% slower on
  // the bone and density scenes when always applied).
  void tighten_transparency(const Segment& s, double sigma_range, render::Amended& t) const {
    LinearBound lb = h_.linear_sigma(s.node);
    // implicit_models: a node below the stored depths fits its own model only where the
    // inherited one is too loose to be used (fitting costs two passes over its samples).
    if (own_models_ && lb.valid && !(4 * lb.deviation < sigma_range))
      lb = h_.linear_sigma(s.node, s.box);
    if (!lb.valid || !(4 * lb.deviation < sigma_range)) return;
    const DepthBound d = affine_depth(s, lb);
    const render::Interval e = render::exp(render::Interval(-d.upper, -d.lower));
    const double lower = std::max(t.lower, e.lo()), upper = std::min({t.upper, e.hi(), 1.0});
    if (!(lower <= upper)) return;  // both enclose T, so this cannot happen; keep PCB's
    t.lower = lower;
    t.upper = upper;
    t.estimate = std::clamp(std::exp(-d.estimate), t.lower, t.upper);
  }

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
                                       0x1p-50 * (node_magnitude + lb.deviation)));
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
    constexpr double kLengthMargin = 0x1p-50;  // as constant_bounds
    const double length = s.t1 - s.t0;
    const double length_lo = std::max(0.0, render::next_down(length * (1 - kLengthMargin)));
    const double length_hi = next_up(length * (1 + kLengthMargin));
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
    return {std::max(0.0, render::next_down(lower * length * (1 - 0x1p-50))),
            next_up(upper * length * (1 + 0x1p-50)), mean * length};
  }

  // What bounds a walk piece's intensity by its transparency: nothing emitted (I = 0), or ε/σ
  // bounds r_lo·σ <= ε <= r_hi·σ narrow enough to pin the albedo. Unknown until a stored node's
  // bounds (or a cell's corners) tell; a node's class holds in all its sub-boxes.
  struct WalkClass {
    bool known = false;
    bool dark = false;
    RatioBound ratio{0, 0};
  };

  // Ratio bounds narrow enough for the walk: the width, which the walk cannot refine, within
  // 2^-20 of the upper (the stored floats' rounding is 2^-23).
  static bool tight(const RatioBound& r) {
    return r.upper < kInf && r.upper - r.lower <= 0x1p-20 * r.upper;
  }

  // The class of a cell from its corners (each ε/σ one correctly rounded division, so one step
  // each way encloses it); unknown if some corner emits without absorbing or the albedo varies.
  static WalkClass cell_class(const render::CellValues& v) {
    WalkClass c;
    double lo = kInf, hi = 0;
    bool dark = true;
    for (int n = 0; n < 8; ++n) {
      const double sigma = v.sigma[static_cast<std::size_t>(n)];
      const double emission = v.emission[static_cast<std::size_t>(n)];
      dark = dark && emission == 0;
      if (sigma > 0) {
        const double q = emission / sigma;
        lo = std::min(lo, std::max(0.0, render::next_down(q)));
        hi = std::max(hi, next_up(q));
      } else if (emission != 0) {
        return c;  // ε > 0 = σ: no ratio
      }
    }
    if (dark) {
      c.known = c.dark = true;
    } else if (tight({lo, hi})) {
      c.known = true;
      c.ratio = {lo, hi};
    }
    return c;
  }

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
  bool transparency_walk(const Segment& s, const WalkClass& inherited, double tau_budget,
                         Composite& out, long& pieces, bool& exact) const {
    exact = true;
    // The budget is for pieces seen through the segment's front (transparency `front`); what
    // the walk has composited so far dims the pieces behind it, so their τ may be looser by
    // that much (updated per run: a heuristic for the work, not part of any bound).
    const double unit = tau_budget / (s.t1 - s.t0);
    double per_length = unit;
    struct Entry {
      Segment segment;
      WalkClass cls;
    };
    thread_local std::vector<Entry> stack;
    stack.clear();
    stack.push_back({s, inherited});
    Composite total;  // I = 0, T = 1
    WalkClass run;    // the current run's class (known once it has a piece)
    double tau_lo = 0, tau_hi = 0, tau_estimate = 0;
    long run_pieces = 0;
    const auto flush = [&] {
      if (run_pieces == 0) return;
      // Sums of non-negative bounds: n additions round by at most n·2^-53 of the sum.
      const double lo = run_pieces > 1
                            ? std::max(0.0, render::next_down(tau_lo * (1 - 0x1p-50 * run_pieces)))
                            : tau_lo;
      const double hi = run_pieces > 1 ? next_up(tau_hi * (1 + 0x1p-50 * run_pieces)) : tau_hi;
      total = render::over(total, run_composite(run, lo, hi, tau_estimate));
      per_length = unit / std::max(total.transparency.upper, 0x1p-20);
      tau_lo = tau_hi = tau_estimate = 0;
      run_pieces = 0;
    };
    const auto add_piece = [&](const WalkClass& cls, const DepthBound& d) {
      // A piece of another class ends the run (ratio runs merge while their hull stays tight).
      const bool joins = run_pieces > 0 && run.dark == cls.dark &&
                         (run.dark || tight({std::min(run.ratio.lower, cls.ratio.lower),
                                             std::max(run.ratio.upper, cls.ratio.upper)}));
      if (!joins) {
        flush();
        run = cls;
      } else if (!run.dark) {
        run.ratio = {std::min(run.ratio.lower, cls.ratio.lower),
                     std::max(run.ratio.upper, cls.ratio.upper)};
      }
      ++pieces;
      ++run_pieces;
      tau_lo += d.lower;
      tau_hi += d.upper;
      tau_estimate += d.estimate;
    };
    // The piece [t0, t1] of the ray in cell c, its end points clamped into the cell (as
    // integrate_cell): false if the cell has no class (then the walk gives up).
    const auto cell_piece = [&](const std::array<int, 3>& c, double t0, double t1, WalkClass& cls) {
      const render::CellValues values = h_.volume().cell_unchecked(c[0], c[1], c[2]);
      if (!cls.known) {
        cls = cell_class(values);
        if (!cls.known) return false;
      }
      double lowest = values.sigma[0], highest = values.sigma[0];
      for (double v : values.sigma) {
        lowest = std::min(lowest, v);
        highest = std::max(highest, v);
      }
      if (highest == 0) return true;  // τ = 0 exactly (and ε = 0 by the class)
      const double length = t1 - t0;
      if ((highest - lowest) * length <= per_length * length) {
        // The cell's range is narrow enough for the budget (exact where σ is constant).
        add_piece(cls, range_depth(lowest, highest, 0.5 * (lowest + highest), length));
        exact = exact && lowest == highest;
        return true;
      }
      const Eigen::Vector3d corner(c[0], c[1], c[2]);
      const Eigen::Vector3d from = (line_.g0 + t0 * line_.dg - corner).cwiseMax(0.0).cwiseMin(1.0);
      const Eigen::Vector3d to = (line_.g0 + t1 * line_.dg - corner).cwiseMax(0.0).cwiseMin(1.0);
      const render::Interval tau = render::segment_optical_depth(values, from, to, t1 - t0);
      add_piece(cls, {tau.lo(), tau.hi(), 0.5 * (tau.lo() + tau.hi())});
      return true;
    };
    while (!stack.empty()) {
      Entry top = stack.back();
      stack.pop_back();
      Segment& seg = top.segment;
      for (;;) {
        // Only stored nodes (every kWalkEvery-th depth, and the deepest) and cells are looked
        // at: an implicit node's σ model is its stored ancestor's (already tried) and its range
        // would cost a pass over its samples; the stored bounds' loads are what the walk waits
        // for, and descending a level further instead is cheap.
        const double length = seg.t1 - seg.t0;
        const double piece_budget = per_length * length;
        DepthBound d;
        bool done = false;
        if (seg.box.is_cell()) {
          if (!cell_piece(seg.box.lo, seg.t0, seg.t1, top.cls)) return false;
          break;
        }
        if (!h_.is_stored(seg.node)) {
          // A computed node (at most a brick): nothing below it is looked at but its cells, so
          // walk them in ray order directly (a DDA over the box, the same plane crossings as
          // the descent computes) instead of descending the sub-tree for each.
          // Each cell starts from the node's class (a class a cell finds is its own).
          if (!cells_in_ray_order(seg, [&](const std::array<int, 3>& c, double t0, double t1) {
                WalkClass cls = top.cls;
                return cell_piece(c, t0, t1, cls);
              }))
            return false;
          break;
        }
        const bool checked = h_.is_stored(seg.node) && (seg.node.depth % kWalkEvery == 0 ||
                                                        seg.node.depth == h_.stored_depths() - 1);
        if (checked) {
          const FieldBounds b = h_.bounds(seg.node, seg.box);
          if (!top.cls.known) {
            if (b.emission.upper == 0) {
              top.cls.known = top.cls.dark = true;
            } else if (emission_ratio_) {
              const RatioBound r = h_.emission_ratio(seg.node);
              if (tight(r)) {
                top.cls.known = true;
                top.cls.ratio = r;
              }
            }
          }
          if (b.sigma.upper == 0 && b.emission.upper == 0) break;  // empty
          if (top.cls.known) {
            if (b.sigma.upper == 0) break;         // τ = 0 exactly (ε = 0 by the class)
            if (b.sigma.lower == b.sigma.upper) {  // constant σ: exact
              LinearBound constant;
              constant.valid = true;
              constant.value = b.sigma.upper;
              for (int a = 0; a < 3; ++a)
                constant.centre[a] = 0.5 * (seg.box.lo[a] + seg.box.hi[a]);
              d = affine_depth(seg, constant);
              done = true;
            } else if ((b.sigma.upper - b.sigma.lower) * length <= piece_budget) {
              // The node's constant bounds are narrow enough for the budget.
              d = range_depth(b.sigma.lower, b.sigma.upper, b.sigma.mean, length);
              done = true;
              exact = false;
            } else if (first_order_) {
              // Or its multilinear model is (the hierarchy stores one for some layouts; it fits
              // whatever the affine one fits), else its affine model.
              const MultilinearBound mb = h_.multilinear_sigma(seg.node);
              if (mb.valid) {
                if (2 * mb.deviation * length <= piece_budget) {
                  d = multilinear_depth(seg, mb);
                  done = d.upper - d.lower <= piece_budget;
                }
              } else {
                const LinearBound lb = h_.linear_sigma(seg.node);
                if (lb.valid && 2 * lb.deviation * length <= piece_budget) {
                  d = affine_depth(seg, lb);
                  done = d.upper - d.lower <= piece_budget;
                }
              }
              if (done) exact = false;
            }
          }
        }
        if (done) {
          add_piece(top.cls, d);
          break;
        }
        // A stored node that could not bound its piece and whose piece crosses at most a
        // brick's worth of cells is walked like a computed node, cell by cell in ray order:
        // descending its sub-tree would mostly end at those cells anyway (measured on the
        // cloud scene's bars: the same pieces, 5% less time; bone 3% less).
        if (checked && top.cls.known && cells_crossed_bound(line_, seg.t0, seg.t1) <= kWalkCells) {
          if (!cells_in_ray_order(seg, [&](const std::array<int, 3>& c, double t0, double t1) {
                WalkClass cls = top.cls;
                return cell_piece(c, t0, t1, cls);
              }))
            return false;
          break;
        }
        const Straddle st = step(seg);
        if (st.straddles) {
          const auto [front, back] = cut(seg, st);
          stack.push_back({back, top.cls});
          seg = front;
        }
      }
    }
    flush();
    out = total;
    return true;
  }

  // τ ∈ L·(mean ± ρ') for the node's multilinear model m of deviation ρ (RectHierarchy::
  // multilinear_sigma): along the ideal line m is a cubic in t, so Simpson's rule on its values at
  // t0, the midpoint and t1 is its exact mean. ρ' adds what moves the certified path's value from
  // that, as in affine_depth: the pieces' points and the three evaluation points lie within
  // `pos` of the ideal line per coordinate, where m's slope along an axis is at most its largest
  // corner difference along that axis over the box's extent (2·G·pos for both), and the
  // evaluations' rounding (a few dozen operations on magnitudes up to Σ|corner|: 2^-44 of it),
  // and the pieces' length errors.
  DepthBound multilinear_depth(const Segment& s, const MultilinearBound& m) const {
    const double pos = position_error(s);
    std::array<double, 3> extent{};
    for (int a = 0; a < 3; ++a) extent[a] = m.box.hi[a] - m.box.lo[a];
    const auto at = [&](double t) {
      double u[3];
      for (int a = 0; a < 3; ++a) u[a] = (line_.g0[a] + t * line_.dg[a] - m.box.lo[a]) / extent[a];
      double value = 0;
      for (int corner = 0; corner < 8; ++corner) {
        double w = m.corner[static_cast<std::size_t>(corner)];
        for (int a = 0; a < 3; ++a) w *= (corner >> a) & 1 ? u[a] : 1 - u[a];
        value += w;
      }
      return value;
    };
    const double mean = (at(s.t0) + 4 * at(0.5 * (s.t0 + s.t1)) + at(s.t1)) / 6;
    double magnitude = 0, slope = 0;
    for (double c : m.corner) magnitude += std::fabs(c);
    for (int a = 0; a < 3; ++a) {
      double largest = 0;
      for (int corner = 0; corner < 8; ++corner)
        if (!((corner >> a) & 1))
          largest =
              std::max(largest, std::fabs(m.corner[static_cast<std::size_t>(corner | (1 << a))] -
                                          m.corner[static_cast<std::size_t>(corner)]));
      slope += largest / extent[a];
    }
    // As in affine_depth, the pieces' relative length errors weigh m's largest value in the
    // box (at most its largest corner: inside, m is a convex combination of the corners).
    double largest_value = 0;
    for (double c : m.corner) largest_value = std::max(largest_value, std::fabs(c));
    const double rho =
        next_up(next_up(m.deviation + next_up(2 * slope * pos) + 0x1p-44 * magnitude +
                        0x1p-50 * (largest_value + m.deviation)));
    return depth_from_mean(s, mean, rho);
  }

  // Calls piece(cell, t0, t1) for the cells of s.box that s crosses, front to back, cut at the
  // cells' planes by the same computed crossings (plane − g0)/dg as the descent (step) uses;
  // stops early (returning false) when piece does.
  template <class Piece>
  bool cells_in_ray_order(const Segment& s, Piece&& piece) const {
    std::array<int, 3> c{}, step{};
    std::array<double, 3> t_next{};
    const auto crossing = [&](int a) {
      if (line_.dg[a] == 0) return kInf;
      const int plane = step[a] > 0 ? c[a] + 1 : c[a];
      // The box's own faces end the segment (it lies in the box).
      if (plane <= s.box.lo[a] || plane >= s.box.hi[a]) return kInf;
      return (plane - line_.g0[a]) / line_.dg[a];
    };
    for (int a = 0; a < 3; ++a) {
      step[a] = line_.dg[a] > 0 ? 1 : -1;
      // The cell holding the segment's start: as the descent decides, a crossing at or before
      // t0 puts the start behind that plane. From the cell of the computed start point, moved
      // back while the plane behind it is crossed after t0 and then forward while the plane
      // ahead is crossed at or before (the crossings are monotone in the plane), so a wide box
      // costs no scan from its face.
      const double start = std::floor(line_.g0[a] + s.t0 * line_.dg[a]);
      c[a] = static_cast<int>(std::clamp(start, static_cast<double>(s.box.lo[a]),
                                         static_cast<double>(s.box.hi[a] - 1)));
      if (line_.dg[a] == 0) {
        c[a] = std::clamp(static_cast<int>(std::floor(line_.g0[a])), s.box.lo[a], s.box.hi[a] - 1);
        continue;
      }
      for (;;) {
        const int behind = step[a] > 0 ? c[a] : c[a] + 1;
        if (behind <= s.box.lo[a] || behind >= s.box.hi[a]) break;
        if ((behind - line_.g0[a]) / line_.dg[a] <= s.t0) break;
        c[a] -= step[a];
      }
      for (;;) {
        const double t = crossing(a);
        if (!(t <= s.t0)) break;
        c[a] += step[a];
      }
    }
    for (int a = 0; a < 3; ++a) t_next[a] = crossing(a);
    double t = s.t0;
    for (;;) {
      const double exit = std::min({s.t1, t_next[0], t_next[1], t_next[2]});
      if (exit > t && !piece(c, t, exit)) return false;
      if (!(exit < s.t1)) return true;
      for (int a = 0; a < 3; ++a)
        if (t_next[a] == exit) {
          c[a] += step[a];
          t_next[a] = crossing(a);
        }
      t = exit;
    }
  }

  // A run's composite from its class and the bounds of its summed optical depth.
  static Composite run_composite(const WalkClass& cls, double tau_lo, double tau_hi,
                                 double tau_estimate) {
    Composite c;
    const render::Interval t = render::exp(render::Interval(-tau_hi, -tau_lo));
    const double t_lo = std::max(0.0, t.lo()), t_hi = std::min(1.0, t.hi());
    c.transparency = {t_lo, std::clamp(std::exp(-tau_estimate), t_lo, t_hi), t_hi};
    if (cls.dark) {
      c.intensity = {0.0, 0.0, 0.0};
      return c;
    }
    const double absorbed_lo = std::max(0.0, render::next_down(1 - t_hi));
    const double absorbed_hi = std::min(1.0, next_up(1 - t_lo));
    const double lower = std::max(0.0, render::next_down(cls.ratio.lower * absorbed_lo));
    const double upper = next_up(cls.ratio.upper * absorbed_hi);
    c.intensity = {
        lower,
        std::clamp(0.5 * (cls.ratio.lower + cls.ratio.upper) * (1 - c.transparency.estimate), lower,
                   upper),
        upper};
    return c;
  }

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
  render::SegmentResult integrate_cell(const Segment& s, render::Rule rule,
                                       double tolerance) const {
    const std::array<int, 3>& c = s.box.lo;
    const render::CellValues values = h_.volume().cell_unchecked(c[0], c[1], c[2]);
    const Eigen::Vector3d corner(c[0], c[1], c[2]);
    const Eigen::Vector3d from = (line_.g0 + s.t0 * line_.dg - corner).cwiseMax(0.0).cwiseMin(1.0);
    const Eigen::Vector3d to = (line_.g0 + s.t1 * line_.dg - corner).cwiseMax(0.0).cwiseMin(1.0);
    return render::integrate_segment(values, from, to, s.t1 - s.t0, rule, tolerance);
  }

 private:
  const RectHierarchy& h_;
  Line line_;
  bool first_order_ = false;
  bool emission_ratio_ = false;
  bool own_models_ = false;
};

Line line_of(const GridLine& line) {
  return {line.g0, line.dg};
}

// The geometry allowance of a ray (recon/rectilinear/rect_traversal.h), a priori since the partition is
// built as the ray is refined. Every piece end is clamp(fl(fl(g0 + fl(t·dg)) − corner)) at a
// split or clip parameter t, |t| <= T = max(|t_enter|, |t_exit|). Per axis, against the exact
// ray's point at t: the rounding of the point (u of each of three results, each <= M_a =
// |g0| + T·|dg| + n, n the axis's sample count), GridLine's errors (e0 + T·e_d), and the
// clamping, which moves the point at most as far as the exact point lies outside the cell: the
// piece lies, by the descent's comparisons, between the computed parameters of the cell's planes
// (or the clip's), where the exact coordinate is within 2u(1 + u)·|P − g0| + e0 + T·e_d of the
// plane P (fl((P − g0)/dg) is two roundings), and the coordinate is monotone in t (for dg = 0 it
// is g0 itself, compared exactly with the planes). In all <= 5.01u·M_a + 2(e0 + T·e_d) per axis;
// 2^-50·(1 + M_a) covers the first with margin. The pieces' computed lengths add up to at most
// the clip's length (1 + 2^-50), and the terms only grow when pieces are merged, so the whole
// path accounts as one piece. The root's bounds give σ̄, ε̄, and their ranges bound the
// Lipschitz constants (a neighbouring difference is at most max − min).
GeometryAllowance allowance_of(const RectHierarchy& h, const GridLine& line, const BoxClip& clip) {
  GeometryAllowance a;
  const FieldBounds root = h.bounds(h.root());
  a.limits = {root.sigma.upper, root.emission.upper, root.sigma.upper - root.sigma.lower,
              root.emission.upper - root.emission.lower};
  // (max − min rounded to nearest: one step up makes it a bound.)
  if (a.limits.sigma_lipschitz > 0) a.limits.sigma_lipschitz = next_up(a.limits.sigma_lipschitz);
  if (a.limits.emission_lipschitz > 0)
    a.limits.emission_lipschitz = next_up(a.limits.emission_lipschitz);
  a.slack = 2 * clip.t_error;
  if (!clip.hit) return a;
  const double reach = std::max(std::fabs(clip.t_enter), std::fabs(clip.t_exit));
  double eta = 0;
  for (int d = 0; d < 3; ++d) {
    const double magnitude =
        1 + std::fabs(line.g0[d]) + reach * std::fabs(line.dg[d]) + h.volume().dims()[d];
    eta += 0x1p-50 * magnitude + 2 * (line.g0_error[d] + reach * line.dg_error[d]);
  }
  a.add_piece(next_up((clip.t_exit - clip.t_enter) * (1 + 0x1p-50)), next_up(eta * 1.0001));
  return a;
}

// What the quadratures of a bottom segment gave.
struct Quadrature {
  Composite value;
  bool met = true;
  long calls = 0;
  long evaluations = 0;
};

// Integrates a bottom segment: one cell, or (whole_levels) every non-empty cell of its node
// along the segment, front to back, each at `tolerance`. The cells are found by splitting at
// the node planes, so the partition is the one full refinement would give.
Quadrature integrate_bottom(const Geometry& geo, const Segment& s, render::Rule rule,
                            double tolerance) {
  Quadrature q;
  if (s.box.is_cell()) {
    const render::SegmentResult r = geo.integrate_cell(s, rule, tolerance);
    q.value = Composite{r.intensity, r.transparency};
    q.met = r.met;
    q.calls = 1;
    q.evaluations = r.evaluations;
    return q;
  }
  thread_local std::vector<Segment> stack;
  stack.clear();
  stack.push_back(s);
  while (!stack.empty()) {
    Segment top = stack.back();
    stack.pop_back();
    const Straddle st = geo.descend(top, 1);
    if (st.straddles) {
      const auto [front, back] = geo.halves(top, st, 1);
      stack.push_back(back);
      stack.push_back(front);
      continue;
    }
    if (geo.hierarchy().bounds(top.node, top.box).empty()) continue;  // I = 0, T = 1 exactly
    const render::SegmentResult r = geo.integrate_cell(top, rule, tolerance);
    ++q.calls;
    q.evaluations += r.evaluations;
    q.met = q.met && r.met;
    q.value = render::over(q.value, Composite{r.intensity, r.transparency});
  }
  return q;
}

Composite miss() {
  return Composite{};
}

// What one ray's refinement needs to continue later: its segments (span-tree payloads index
// them), the span tree, and the work counted so far.
struct RayState {
  std::vector<Segment> segments;
  render::SpanTree tree;
  render::CertifiedRay result;
  std::size_t memory_bytes() const {
    return sizeof(RayState) + segments.capacity() * sizeof(Segment) + tree.memory_bytes();
  }
};

// The per-ray AEB refinement over a RayState: a fresh one (start) or one left by an earlier,
// looser call (resume: the same ray, a new tolerance).
class AebRay {
 public:
  // loose_root: the root segment starts from Geometry::loose_bounds (see
  // RefinementPattern::root_walked).
  AebRay(const RectHierarchy& h, const Line& line, const AebOptions& options, double t_enter,
         double t_exit, RayState& state, bool resume, bool loose_root = false)
      : geo_(h, line, options.first_order, options.emission_ratio, options.implicit_models),
        options_(options),
        bottom_cells_(1L << std::clamp(options.whole_levels, 0, 30)),
        share_(options.tolerance / cells_crossed_bound(line, t_enter, t_exit)),
        segments_(state.segments),
        tree_(state.tree),
        result_(state.result) {
    if (resume) return;
    result_ = render::CertifiedRay{};
    segments_.clear();
    Segment root;
    root.t0 = t_enter;
    root.t1 = t_exit;
    root.node = h.root();
    root.box = h.box(root.node);
    geo_.descend(root, bottom_cells_);
    segments_.push_back(root);
    const render::SpanTree::Part part = make_part(0, loose_root);
    tree_.reset(part.value, 0, part.open, part.weight);
  }

  render::SpanTree& tree() { return tree_; }
  render::CertifiedRay& result() { return result_; }
  // At most one walk of a segment that is neither dark nor of one albedo (it classifies its
  // pieces on the way down, and fails where a cell has no class) is tried per ray, if allowed.
  void allow_mixed_walk(bool allowed) { mixed_walk_allowed_ = allowed; }
  bool mixed_walk_failed() const { return mixed_walk_failed_; }

  // Splits the nodes listed in `pattern` (the neighbour's splits), front to back, no selection.
  // Starts from every current leaf, so a resumed ray also catches up with its neighbour.
  void presplit(const RefinementPattern& pattern) {
    thread_local std::vector<int> todo;
    todo.clear();
    for (int n = tree_.size() - 1; n >= 0; --n)
      if (tree_.is_leaf(n)) todo.push_back(n);
    bool any = false;
    while (!todo.empty()) {
      const int leaf = todo.back();
      todo.pop_back();
      const Segment& s = segments_[tree_.node(leaf).payload];
      if (s.bottom || !tree_.node(leaf).open) continue;
      const std::uint64_t id = geo_.hierarchy().node_id(s.node);
      if (!std::binary_search(pattern.split_nodes.begin(), pattern.split_nodes.end(), id)) continue;
      const auto [f, b] = split_leaf(leaf, false);
      todo.push_back(b);
      todo.push_back(f);
      any = true;
    }
    if (any) tree_.recompute_all();
  }

  void record(RefinementPattern& pattern) const {
    pattern.split_nodes.clear();
    for (int n = 0; n < tree_.size(); ++n)
      if (!tree_.is_leaf(n))
        pattern.split_nodes.push_back(
            geo_.hierarchy().node_id(segments_[tree_.node(n).payload].node));
    std::sort(pattern.split_nodes.begin(), pattern.split_nodes.end());
  }

  void refine(const render::SpanTree::Selection& sel) {
    ++result_.refinements;
    const Segment& s = segments_[tree_.node(sel.leaf).payload];
    if (options_.transparency_walk && !s.walk_exhausted && try_walk(sel)) return;
    if (!s.bottom) {
      split_leaf(sel.leaf, true);
      return;
    }
    quadrature(sel);
  }

 private:
  render::SpanTree::Part make_part(std::uint32_t index, bool loose = false) const {
    const Segment& s = segments_[index];
    render::SpanTree::Part p;
    bool empty = false;
    p.value = loose ? geo_.loose_bounds(s, empty) : geo_.bounds(s, empty);
    p.payload = index;
    p.open = !empty;
    // Only cost-aware selection reads the weights (skipping the division when it is off).
    p.weight = s.bottom && options_.cost_aware
                   ? static_cast<float>(
                         1 / (options_.quadrature_cost * static_cast<double>(s.box.cell_count())))
                   : 1.0f;
    return p;
  }

  std::pair<int, int> split_leaf(int leaf, bool propagate) {
    Segment s = segments_[tree_.node(leaf).payload];
    const Straddle st = geo_.descend(s, bottom_cells_);
    ECHO4D_CHECK_MSG(st.straddles, "AEB split of a segment that does not cross its node plane");
    const auto [front, back] = geo_.halves(s, st, bottom_cells_);
    const auto fi = static_cast<std::uint32_t>(segments_.size());
    segments_.push_back(front);
    segments_.push_back(back);
    ++result_.splits;
    return tree_.split(leaf, make_part(fi), make_part(fi + 1), propagate);
  }

  // The transparency walk as this leaf's refinement, if it applies (Geometry::transparency_walk):
  // the node emits nothing, or its ε/σ bounds are narrow enough that their own width (which the
  // walk does not refine) fits the leaf's share of δ (share_ per cell it can cross, as
  // quadratures get it). The budget for τ's error is that share over what an error of τ costs
  // the ray, T̄_front·(r̄ + Ī_back): the segment's intensity (≤ r̄·(1 − T)) and everything behind
  // it scale with its T. A revisit asks for 16× less. The result replaces the leaf's bounds
  // (intersected with them: both enclose the value). Once a walk used only exact pieces the
  // leaf is walked no more: closed if that left it at machine precision, else refined as usual.
  bool try_walk(const render::SpanTree::Selection& sel) {
    Segment& s = segments_[tree_.node(sel.leaf).payload];
    const FieldBounds f = geo_.hierarchy().bounds(s.node, s.box);
    if (f.empty() || !(f.sigma.upper > 0)) return false;
    Geometry::WalkClass cls;
    RatioBound r{0, 0};  // bounds every piece's ratio
    if (f.emission.upper == 0) {
      cls.known = cls.dark = true;
    } else {
      if (!options_.emission_ratio) return false;
      r = geo_.hierarchy().emission_ratio(s.node);
      if (!(r.upper < kInf)) return false;
      if (Geometry::tight(r)) {
        cls.known = true;
        cls.ratio = r;
      } else if (!mixed_walk_allowed_ ||
                 !(sel.error_estimate > kMixedWalkError * options_.tolerance)) {
        // A mixed walk descends until every piece has a class, whatever the tolerance: near
        // the tolerance a few splits cost less.
        return false;
      }
    }
    // The pieces' ratio widths (at most 2^-20 of r_hi each) are not refined by the walk.
    const double share = share_ * cells_crossed_bound(geo_.line(), s.t0, s.t1);
    const double ratio_width = cls.known ? r.upper - r.lower : 0x1p-20 * r.upper;
    if (next_up(sel.front_transparency_upper * next_up(ratio_width)) > 0.5 * share) return false;
    const double weight =
        next_up(sel.front_transparency_upper * next_up(r.upper + sel.back_intensity_upper));
    double budget = weight > 0 ? 0.5 * share / weight : kInf;
    if (s.walked) budget = std::min(budget, s.last_tolerance / kRevisitFactor);
    long pieces = 0;
    bool exact = false;
    Composite c;
    const bool ok = geo_.transparency_walk(s, cls, budget, c, pieces, exact);
    result_.walked += pieces;
    if (!cls.known) {
      mixed_walk_allowed_ = false;  // one attempt per ray
      mixed_walk_failed_ = !ok;
    }
    if (!ok) return false;
    s.walked = true;
    s.walk_exhausted = exact;
    s.last_tolerance = budget;
    const Composite& current = tree_.node(sel.leaf).value;
    const auto intersect = [](render::Amended& a, const render::Amended& b) {
      const double lower = std::max(a.lower, b.lower), upper = std::min(a.upper, b.upper);
      if (!(lower <= upper)) return;  // both enclose the value, so this cannot happen
      a.lower = lower;
      a.upper = upper;
      a.estimate = std::clamp(a.estimate, lower, upper);
    };
    intersect(c.intensity, current.intensity);
    intersect(c.transparency, current.transparency);
    const bool at_floor =
        c.intensity.upper - c.intensity.lower <= kMachineFloor * std::max(1.0, c.intensity.upper) &&
        c.transparency.upper - c.transparency.lower <= kMachineFloor;
    tree_.update(sel.leaf, c, !(exact && at_floor), tree_.node(sel.leaf).weight);
    return true;
  }

  void quadrature(const render::SpanTree::Selection& sel) {
    Segment& s = segments_[tree_.node(sel.leaf).payload];
    const render::Composite& current = tree_.node(sel.leaf).value;
    render::Rule rule = options_.rule;
    double tolerance = 0;
    if (options_.leaf_precision == LeafPrecision::adaptive) {
      // The leaf's share of δ, relaxed by what is in front of it and tightened by what is
      // behind (the transparency's width multiplies the intensity behind), as cp allots it.
      const double weight =
          next_up(sel.front_transparency_upper *
                  next_up(1 + sel.back_intensity_upper + current.intensity.upper));
      tolerance = share_ / weight;
      if (s.last_tolerance < kInf)
        tolerance = std::min(tolerance, s.last_tolerance / kRevisitFactor);
      if (tolerance < kMachineFloor * std::max(1.0, current.intensity.upper)) tolerance = 0;
    }
    if (tolerance == 0) rule = render::Rule::power;
    const Quadrature q = integrate_bottom(geo_, s, rule, tolerance);
    s.last_tolerance = tolerance;
    result_.quadratures += q.calls;
    result_.evaluations += q.evaluations;
    // Closed when integrated to machine precision, or when the rule could not meet its
    // tolerance (rounding is the limit; asking again would not help).
    const bool open = tolerance > 0 && q.met;
    tree_.update(sel.leaf, q.value, open, static_cast<float>(1 / options_.quadrature_cost));
  }

  Geometry geo_;
  const AebOptions& options_;
  long bottom_cells_;
  double share_;
  std::vector<Segment>& segments_;
  render::SpanTree& tree_;
  render::CertifiedRay& result_;
  bool mixed_walk_allowed_ = false;  // a walk of a segment of no single class may be tried
  bool mixed_walk_failed_ = false;
};

// cast_aeb on `storage`: from scratch, or (resume) continuing the refinement left in it by an
// earlier call for the same ray at a looser tolerance (then the neighbour's pattern splits the
// current leaves that it lists).
render::CertifiedRay run_aeb(const RectHierarchy& hierarchy, const render::Ray& ray,
                      const AebOptions& options, const BracketObserver* observer,
                      RefinementPattern* pattern, RayState& storage, bool resume) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  render::CertifiedRay none;
  const GridLine line = grid_line(hierarchy.volume(), ray);
  const BoxClip clip = clip_to_volume(hierarchy.volume(), line);
  // The refinement certifies the computed path; the allowance makes it the exact ray's.
  const GeometryAllowance allowance = allowance_of(hierarchy, line, clip);
  if (!clip.hit) {
    if (pattern) {
      pattern->split_nodes.clear();
      pattern->root_walked = false;
    }
    // Nothing certainly inside; a sliver of at most the clip's slack may be.
    const Composite c = allowance.widen(miss());
    if (observer) (*observer)(c);
    finish_bracket(none, c, options.tolerance);
    none.met = none.met || c.intensity.upper == 0;
    return none;
  }
  // Rows are coherent: a ray whose left neighbour was finished by one walk of its root is
  // likely to be too, so PCB's root bounds (two expm1 and an exp) would only be replaced.
  const bool loose_root = pattern && pattern->root_walked && options.transparency_walk && !resume;
  AebRay state(hierarchy, line_of(line), options, clip.t_enter, clip.t_exit, storage, resume,
               loose_root);
  render::SpanTree& tree = state.tree();
  // Rows are coherent: after a failed mixed walk the next few rays of the row do not try one.
  const bool wait = pattern && pattern->mixed_walk_wait > 0;
  if (wait) --pattern->mixed_walk_wait;
  state.allow_mixed_walk(options.transparency_walk && !wait);
  if (pattern && options.reuse_pattern && !pattern->split_nodes.empty()) state.presplit(*pattern);
  if (observer) (*observer)(allowance.widen(tree.total()));
  const double target = allowance.budget(options.tolerance, tree.total().intensity.upper);
  while (!(tree.total().intensity.upper - tree.total().intensity.lower <= target) &&
         tree.any_open()) {
    const render::SpanTree::Selection sel = tree.select(options.cost_aware);
    state.refine(sel);
    if (observer) (*observer)(allowance.widen(tree.total()));
  }
  render::CertifiedRay r = state.result();
  finish_bracket(r, allowance.widen(tree.total()), options.tolerance);
  int leaves = 0;
  for (int n = 0; n < tree.size(); ++n) leaves += tree.is_leaf(n) ? 1 : 0;
  r.leaves = leaves;
  r.span_depth = tree.depth();
  if (pattern) {
    state.record(*pattern);
    if (state.mixed_walk_failed()) pattern->mixed_walk_wait = kMixedWalkWait;
    pattern->root_walked = r.refinements == 1 && r.walked > 0 && r.met;
  }
  return r;
}

}  // namespace

render::CertifiedRay cast_aeb(const RectHierarchy& hierarchy, const render::Ray& ray,
                       const AebOptions& options, const BracketObserver* observer,
                       RefinementPattern* pattern) {
  thread_local RayState scratch;  // capacity reused across rays
  return run_aeb(hierarchy, ray, options, observer, pattern, scratch, false);
}

namespace {

// FTB's stack entry: a segment and the composite of it and everything behind it, bounded by
// PCB (the "largest possible contribution of the unprocessed rest" is rest.intensity.upper).
struct FtbEntry {
  Segment segment;
  Composite rest;
};

}  // namespace

render::CertifiedRay cast_ftb(const RectHierarchy& hierarchy, const render::Ray& ray,
                       const FtbOptions& options, const BracketObserver* observer) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  render::CertifiedRay r;
  const GridLine line = grid_line(hierarchy.volume(), ray);
  const BoxClip clip = clip_to_volume(hierarchy.volume(), line);
  const GeometryAllowance allowance = allowance_of(hierarchy, line, clip);
  if (!clip.hit) {
    const Composite c = allowance.widen(miss());
    if (observer) (*observer)(c);
    finish_bracket(r, c, options.tolerance);
    r.met = r.met || c.intensity.upper == 0;
    return r;
  }
  const Geometry geo(hierarchy, line_of(line), options.first_order);
  thread_local std::vector<FtbEntry> stack;
  stack.clear();
  const auto push = [&](const Segment& s) {
    bool empty = false;
    const Composite own = geo.bounds(s, empty);
    if (empty) return;  // skipped: I = 0, T = 1 exactly
    const Composite behind = stack.empty() ? Composite{} : stack.back().rest;
    stack.push_back({s, render::over(own, behind)});
  };
  Segment root;
  root.t0 = clip.t_enter;
  root.t1 = clip.t_exit;
  root.node = hierarchy.root();
  root.box = hierarchy.box(root.node);
  geo.descend(root, 1);
  push(root);

  Composite front;  // what has been integrated, I = 0, T = 1 to start
  const auto current = [&] {
    return stack.empty() ? front : render::over(front, stack.back().rest);
  };
  if (observer) (*observer)(allowance.widen(current()));
  const double target = allowance.budget(options.tolerance, current().intensity.upper);
  while (!stack.empty()) {
    // The rest can add at most T̄_front · Ī_rest: stop once that fits in what is left of δ.
    const double rest_bound = next_up(front.transparency.upper * stack.back().rest.intensity.upper);
    if (next_up(front.intensity.upper - front.intensity.lower + rest_bound) <= target) break;
    FtbEntry top = stack.back();
    stack.pop_back();
    ++r.refinements;
    const Straddle st = geo.descend(top.segment, 1);
    if (st.straddles) {
      const auto [f, b] = geo.halves(top.segment, st, 1);
      ++r.splits;
      push(b);
      push(f);
    } else {
      const render::SegmentResult q = geo.integrate_cell(top.segment, render::Rule::power, 0);
      ++r.quadratures;
      r.evaluations += q.evaluations;
      front = render::over(front, Composite{q.intensity, q.transparency});
    }
    if (observer) (*observer)(allowance.widen(current()));
  }
  finish_bracket(r, allowance.widen(current()), options.tolerance);
  return r;
}

render::Image render_aeb(const RectHierarchy& hierarchy, const render::Camera& camera, int width,
                         int height, const AebOptions& options, render::RenderStats* stats,
                         const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                     static_cast<std::size_t>(height));
  // Each row's pixels in order by one thread, so reuse_pattern only links pixels of the same row.
  render::for_each_row<render::NoScratch>(
      height, control.labelled("aeb render"), [&](int y, render::NoScratch&) {
        RefinementPattern pattern;
        for (int x = 0; x < width; ++x)
          results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                  static_cast<std::size_t>(x)] =
              cast_aeb(hierarchy, camera.pixel_ray(x, y, width, height), options, nullptr,
                       options.reuse_pattern ? &pattern : nullptr);
      });
  return render::certified_image(width, height, results, stats, true);
}

render::Image render_ftb(const RectHierarchy& hierarchy, const render::Camera& camera, int width,
                         int height, const FtbOptions& options, render::RenderStats* stats,
                         const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                     static_cast<std::size_t>(height));
  render::for_each_pixel(width, height, control.labelled("ftb render"), [&](int x, int y) {
    results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
            static_cast<std::size_t>(x)] =
        cast_ftb(hierarchy, camera.pixel_ray(x, y, width, height), options);
  });
  return render::certified_image(width, height, results, stats, true);
}

render::Image render_progressive(const RectHierarchy& hierarchy, const render::Camera& camera,
                                 int width, int height, const ProgressiveOptions& options,
                                 const PassCallback& on_pass, const render::RenderControl& control) {
  ECHO4D_CHECK_MSG(
      options.relative > 0 && options.start_relative >= options.relative && options.factor > 1,
      "progressive relative " << options.relative << " start " << options.start_relative
                              << " factor " << options.factor);
  // δ anchored on a certified lower bound of the brightest pixel; 0 means no pixel is
  // certifiably bright, and then the absolute tolerance of options.aeb is used throughout.
  const double unit =
      relative_tolerance(hierarchy.volume(), camera, width, height, 1.0, options.aeb.rule);
  const double target = unit > 0 ? options.relative * unit : options.aeb.tolerance;
  double tolerance = unit > 0 ? options.start_relative * unit : target;
  const std::size_t pixels = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  std::vector<render::CertifiedRay> results(pixels);
  std::vector<char> done(pixels, 0);
  std::vector<std::unique_ptr<RayState>> kept(pixels);
  const std::size_t row_budget = options.resume_memory / static_cast<std::size_t>(height);
  render::Image image;
  for (int pass = 0;; ++pass) {
    AebOptions aeb = options.aeb;
    aeb.tolerance = tolerance;
    render::RenderStats pass_stats;
    long recomputed = 0, resumed = 0, quadratures = 0, refinements = 0;
    // Per-row work counters, summed after the loop (the same sums whatever the thread count).
    std::vector<long> row_recomputed(static_cast<std::size_t>(height), 0),
        row_resumed(static_cast<std::size_t>(height), 0),
        row_quadratures(static_cast<std::size_t>(height), 0),
        row_refinements(static_cast<std::size_t>(height), 0);
    render::for_each_row<RayState>(height, control.labelled("aeb pass"), [&](int y,
                                                                             RayState& scratch) {
      RefinementPattern pattern;
      std::size_t row_used = 0;  // kept bytes of this row's pixels before x
      const std::size_t row = static_cast<std::size_t>(y);
      for (int x = 0; x < width; ++x) {
        const std::size_t n = static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                              static_cast<std::size_t>(x);
        std::unique_ptr<RayState>& state = kept[n];
        const render::CertifiedRay& old = results[n];
        if (done[n] && old.intensity.upper - old.intensity.lower <= tolerance) {
          if (state) row_used += state->memory_bytes();
          continue;
        }
        const bool resume = state != nullptr;
        RayState& storage = resume ? *state : scratch;
        const long q0 = resume ? storage.result.quadratures : 0;
        const long r0 = resume ? storage.result.refinements : 0;
        results[n] = run_aeb(hierarchy, camera.pixel_ray(x, y, width, height), aeb, nullptr,
                             aeb.reuse_pattern ? &pattern : nullptr, storage, resume);
        done[n] = 1;
        ++row_recomputed[row];
        row_resumed[row] += resume ? 1 : 0;
        row_quadratures[row] += results[n].quadratures - q0;
        row_refinements[row] += results[n].refinements - r0;
        // Keep the refinement while a later pass may need it (wider than the target and still
        // refinable; a missed ray has width 0) and the row's share of the budget allows.
        const bool more = results[n].intensity.upper - results[n].intensity.lower > target &&
                          storage.tree.any_open();
        if (more && !resume) state = std::make_unique<RayState>(scratch);
        if (more && row_used + state->memory_bytes() <= row_budget) {
          row_used += state->memory_bytes();
        } else {
          state.reset();
        }
      }
    });
    for (int y = 0; y < height; ++y) {
      const std::size_t row = static_cast<std::size_t>(y);
      recomputed += row_recomputed[row];
      resumed += row_resumed[row];
      quadratures += row_quadratures[row];
      refinements += row_refinements[row];
    }
    image = render::certified_image(width, height, results, &pass_stats, true);
    // This pass's work (the image's statistics describe the current results).
    pass_stats.rays = recomputed;
    pass_stats.resumed = resumed;
    pass_stats.quadratures = quadratures;
    pass_stats.refinements = refinements;
    pass_stats.unmet_pixels = 0;
    for (const render::CertifiedRay& r : results)
      pass_stats.unmet_pixels += r.intensity.upper - r.intensity.lower <= tolerance ? 0 : 1;
    const bool last = tolerance <= target;
    if (on_pass && !on_pass(image, pass, tolerance, pass_stats)) break;
    if (last) break;
    tolerance = std::max(target, tolerance / options.factor);
  }
  return image;
}

}  // namespace echo4d::recon
