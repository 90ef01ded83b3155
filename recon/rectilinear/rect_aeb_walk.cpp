// The transparency walk of the rectilinear AEB refinement (see rect_aeb_geometry.h, internal,
// and AebOptions::transparency_walk in rect_aeb.h).
#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "recon/rectilinear/rect_aeb_geometry.h"
#include "render/float_bits.h"
#include "render/interval.h"
#include "render/rounding_margins.h"
#include "render/segment.h"

namespace echo4d::recon::rect_aeb_detail {
namespace {

// The transparency walk looks at stored nodes every kWalkEvery-th depth (see transparency_walk).
constexpr int kWalkEvery = 3;
// The walk takes a stored node's piece cell by cell (as a computed node's) when it crosses at
// most this many cells: the size of the bricks that are computed, not stored.
constexpr double kWalkCells = 8;

}  // namespace

Geometry::WalkClass Geometry::cell_class(const render::CellValues& v) {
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

Composite Geometry::run_composite(const WalkClass& cls, double tau_lo, double tau_hi,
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

Geometry::DepthBound Geometry::multilinear_depth(const Segment& s,
                                                 const MultilinearBound& m) const {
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
  const double rho = next_up(next_up(m.deviation + next_up(2 * slope * pos) + 0x1p-44 * magnitude +
                                     render::kLengthMargin * (largest_value + m.deviation)));
  return depth_from_mean(s, mean, rho);
}

template <class Piece>
bool Geometry::cells_in_ray_order(const Segment& s, Piece&& piece) const {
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
    c[a] = static_cast<int>(
        std::clamp(start, static_cast<double>(s.box.lo[a]), static_cast<double>(s.box.hi[a] - 1)));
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

bool Geometry::transparency_walk(const Segment& s, const WalkClass& inherited, double tau_budget,
                                 Composite& out, long& pieces, bool& exact,
                                 std::vector<WalkEntry>& stack) const {
  // The budget is for pieces seen through the segment's front (transparency `front`); what
  // the walk has composited so far dims the pieces behind it, so their τ may be looser by
  // that much (updated per run: a heuristic for the work, not part of any bound).
  const double unit = tau_budget / (s.t1 - s.t0);
  double per_length = unit;
  stack.clear();
  stack.push_back({s, inherited});
  Composite total;  // I = 0, T = 1
  WalkClass run;    // the current run's class (known once it has a piece)
  double tau_lo = 0, tau_hi = 0, tau_estimate = 0;
  long run_pieces = 0;
  const auto flush = [&] {
    if (run_pieces == 0) return;
    // Sums of non-negative bounds: n additions round by at most n·2^-53 of the sum.
    const double lo =
        run_pieces > 1
            ? std::max(0.0, render::next_down(tau_lo * (1 - render::kSumMargin *
                                                                static_cast<double>(run_pieces))))
            : tau_lo;
    const double hi =
        run_pieces > 1
            ? next_up(tau_hi * (1 + render::kSumMargin * static_cast<double>(run_pieces)))
            : tau_hi;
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
    WalkEntry top = stack.back();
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
            for (int a = 0; a < 3; ++a) constant.centre[a] = 0.5 * (seg.box.lo[a] + seg.box.hi[a]);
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

}  // namespace echo4d::recon::rect_aeb_detail
