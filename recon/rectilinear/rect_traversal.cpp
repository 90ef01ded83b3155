#include "recon/rectilinear/rect_traversal.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/float_bits.h"
#include "render/interval.h"
#include "render/rounding_margins.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

using render::next_down;
using render::next_up;

// Outward factor on a computed bound (as in recon/grid/ray_clip.cpp).
constexpr double kSafety = 1 + 0x1p-48;
constexpr double kInf = std::numeric_limits<double>::infinity();

}  // namespace

double position_error(const GridLine& line, double t, const std::array<int, 3>& cell,
                      const Eigen::Vector3d& p) {
  // Per axis, the computed difference d = fl(fl(fl(g0 + fl(t·dg)) − cell) − p) plus every
  // rounding of it (each at most u(1 + 2u) of its result: 2^-52 covers twice that) plus
  // GridLine's own errors; summed over the axes.
  double eta = 0;
  for (int a = 0; a < 3; ++a) {
    const double v = t * line.dg[a], x = line.g0[a] + v, y = x - cell[a], d = y - p[a];
    eta += std::fabs(d) + 0x1p-52 * (std::fabs(v) + std::fabs(x) + std::fabs(y) + std::fabs(d)) +
           line.g0_error[a] + std::fabs(t) * line.dg_error[a];
  }
  return next_up(eta * kSafety);
}

namespace {

// The largest sample and, as the Lipschitz constant, the range max − min: a difference between
// neighbouring samples is at most that (and it is 0 for a constant field, where the allowance
// then has no position term at all). One pass, four independent min/max chains (the compiler
// does not vectorise the reduction without -ffast-math), about twice the cost of the emission
// maximum cp always took.
void scan_field(const std::vector<double>& f, double& largest, double& lipschitz) {
  const double* x = f.data();
  const std::size_t size = f.size();
  if (size == 0) {
    largest = lipschitz = 0;
    return;
  }
  double hi[4] = {x[0], x[0], x[0], x[0]}, lo[4] = {x[0], x[0], x[0], x[0]};
  std::size_t i = 0;
  for (; i + 4 <= size; i += 4)
    for (int k = 0; k < 4; ++k) {
      hi[k] = std::max(hi[k], x[i + k]);
      lo[k] = std::min(lo[k], x[i + k]);
    }
  for (; i < size; ++i) {
    hi[0] = std::max(hi[0], x[i]);
    lo[0] = std::min(lo[0], x[i]);
  }
  const double top = std::max({0.0, hi[0], hi[1], hi[2], hi[3]});
  const double bottom = std::min({lo[0], lo[1], lo[2], lo[3]});
  largest = top;
  // max − min rounded to nearest: one step up makes it a bound.
  lipschitz = top > bottom ? next_up(top - bottom) : 0.0;
}

}  // namespace

FieldLimits field_limits(const grid::RectVolume& volume) {
  FieldLimits limits;
  scan_field(volume.sigma_values(), limits.sigma_max, limits.sigma_lipschitz);
  scan_field(volume.emission_values(), limits.emission_max, limits.emission_lipschitz);
  return limits;
}

void GeometryAllowance::add_piece(double length, double eta, double front_transparency,
                                  double sigma_min) {
  const double l_eta = length * eta, w = std::clamp(front_transparency, 0.0, 1.0);
  // f = min(1, 1/c), c = (1 − 2^-52)·ℓ̃·(σ_min − L_σ·η), c rounded down and 1/c up (a NaN or
  // non-positive bound gives f = 1).
  double f = 1;
  const double sigma_m = sigma_min - render::up_nonnegative(limits.sigma_lipschitz * eta);
  if (sigma_m > 0 && length > 0) {
    const double c = render::down_nonnegative(render::down_nonnegative(length * (1 - 0x1p-52)) *
                                              render::down_nonnegative(sigma_m));
    if (c > 1) f = render::up_nonnegative(1 / c);
  }
  sum_l_ += length;
  sum_l_eta_ += l_eta;
  // w·f·ℓ·… rounded to nearest: within the 2^-30 relative margin widen() gives the sums.
  const double wf = w * f;
  weighted_l_ += wf * length;
  weighted_l_eta_ += wf * l_eta;
  weighted_l2_ += wf * length * length;
  weighted_l2_eta_ += wf * length * l_eta;
}

// Per piece, with dl = 2^-52·ℓ̃ (>= |fl(t1 − t0) − (t1 − t0)|) and l = ℓ̃ + dl (>= ℓ*):
// Δτ = dl·σ̄ + l·L_σ·η and ΔI = dl·ε̄ + l·L_ε·η + l·ε̄·Δτ; summed over the pieces these are the
// expressions below.
double GeometryAllowance::depth() const {
  const FieldLimits& f = limits;
  return 0x1p-52 * f.sigma_max * sum_l_ + (1 + 0x1p-52) * f.sigma_lipschitz * sum_l_eta_;
}

double GeometryAllowance::intensity() const {
  const FieldLimits& f = limits;
  const double inner =
      0x1p-52 * f.sigma_max * weighted_l2_ + (1 + 0x1p-52) * f.sigma_lipschitz * weighted_l2_eta_;
  return 0x1p-52 * f.emission_max * weighted_l_ +
         (1 + 0x1p-52) * f.emission_lipschitz * weighted_l_eta_ +
         (1 + 0x1p-52) * f.emission_max * inner;
}

PositionErrors::PositionErrors(const GridLine& line, double reach, const std::array<int, 3>& dims)
    : line_(line) {
  // Per axis |v| = |t·dg| <= R·|dg|, |x| = |g0 + v| <= |g0| + R·|dg|, |y| = |x − cell| <=
  // |x| + n (each within a factor 1 + u of these), and the four roundings of position_error
  // are each at most u(1 + 2u) of those; 2^-52 covers twice that.
  double c = 0;
  for (int a = 0; a < 3; ++a) {
    const double reach_a = std::fabs(line.g0[a]) + reach * std::fabs(line.dg[a]);
    c += 0x1p-52 * (3 * reach_a + dims[a] + 2) + line.g0_error[a] + reach * line.dg_error[a];
  }
  constant_ = next_up(c * kSafety * (1 + render::kSumMargin));
}

namespace {

// a·b without 0·∞ = NaN (a zero bound or a zero length contributes nothing).
double product(double a, double b) {
  return a == 0 || b == 0 ? 0.0 : a * b;
}

}  // namespace

double GeometryAllowance::width_estimate(double intensity_upper) const {
  const double a = intensity();
  const double d = depth() + product(limits.sigma_max, slack);
  const double extra = a + product(limits.emission_max, slack);
  return 2 * extra + product(intensity_upper + a, std::expm1(d) - std::expm1(-d));
}

double GeometryAllowance::budget(double tolerance, double intensity_upper) const {
  if (intensity() == 0 && depth() == 0 && slack == 0) return tolerance;
  const double scale = intensity_upper + tolerance;
  // widen rounds each end outward at most three times: 2^-46 of the scale covers it.
  const double reserve = width_estimate(scale) + 0x1p-46 * scale;
  return reserve < 0.5 * tolerance ? tolerance - reserve : tolerance;
}

render::Composite GeometryAllowance::widen(const render::Composite& c) const {
  // A and B were summed in floating point (relative error < 2^-30 for fewer than 2^20 pieces).
  const double intensity_term = intensity(), depth_term = depth();
  const double a = intensity_term == 0 ? 0.0 : next_up(intensity_term * (1 + 0x1p-30));
  const double b = depth_term == 0 ? 0.0 : next_up(depth_term * (1 + 0x1p-30));
  const double sigma_max = limits.sigma_max, emission_max = limits.emission_max;
  const double clip_depth = product(sigma_max, slack);
  const double d = clip_depth == 0 ? b : next_up(b + next_up(clip_depth));
  const double extra = product(emission_max, slack) == 0 ? 0.0 : next_up(emission_max * slack);
  // Factors of exactly 1 and terms of exactly 0 change nothing (and must not round outward).
  const double grow = d == 0 ? 1.0 : render::exp(render::Interval(d)).hi();
  const double shrink = d == 0 ? 1.0 : render::exp(render::Interval(-d)).lo();
  render::Composite out = c;
  render::Amended& i = out.intensity;
  render::Amended& t = out.transparency;
  if (a > 0) {
    i.upper = next_up(i.upper + a);
    i.lower = std::max(0.0, next_down(i.lower - a));
  }
  if (grow != 1) {
    i.upper = std::isfinite(grow) ? next_up(product(i.upper, grow)) : kInf;
    t.upper = std::isfinite(grow) ? std::min(1.0, next_up(product(t.upper, grow))) : 1.0;
  }
  if (shrink != 1) {
    i.lower = std::max(0.0, next_down(i.lower * shrink));
    t.lower = std::max(0.0, next_down(t.lower * shrink));
  }
  if (extra > 0) {
    i.upper = next_up(i.upper + extra);
    i.lower = std::max(0.0, next_down(i.lower - extra));
  }
  // Where the factors are large (a long ill-conditioned sliver), the crude bound is tighter:
  // the exact ray's part in the box is at most the path and the slack long (Σℓ̃ is within
  // 2^-30 of the pieces' exact lengths).
  if (a > 0 || grow != 1 || extra > 0) {
    const double reach = next_up(next_up(length() * (1 + 0x1p-30)) + slack);
    const double cap = product(emission_max, reach) == 0 ? 0.0 : next_up(emission_max * reach);
    if (cap < i.upper) i.upper = std::max(cap, i.lower);
  }
  i.estimate = std::clamp(i.estimate, i.lower, i.upper);
  t.estimate = std::clamp(t.estimate, t.lower, t.upper);
  return out;
}

RectTraversal::RectTraversal(const grid::RectVolume& volume, const render::Ray& ray)
    : RectTraversal(volume, ray, render::ClipRegion{}) {}

RectTraversal::RectTraversal(const grid::RectVolume& volume, const render::Ray& ray,
                             const render::ClipRegion& region)
    : line_(grid_line(volume, ray)), clip_(clip_to_volume(volume, line_, ray, region)) {
  if (!clip_.hit) return;
  done_ = false;
  const auto cells = volume.cells();
  for (int a = 0; a < 3; ++a) last_cell_[a] = cells[a] - 1;
  start_at(clip_.t_enter);
}

bool RectTraversal::skip_to(double t) {
  if (!clip_.hit || !(t < clip_.t_exit)) {
    done_ = true;
    return false;
  }
  // Also after a traversal that ended where rounding stepped its cell out of the box a hair
  // before the exit: the restart clamps into the box and covers the rest.
  if (t > t_) {
    done_ = false;
    start_at(t);
  }
  return !done_;
}

void RectTraversal::start_at(double t) {
  t_ = t;
  const Eigen::Vector3d entry = line_.g0 + t_ * line_.dg;
  for (int a = 0; a < 3; ++a) {
    const double d = line_.dg[a];
    // The cell the ray goes into: on a plane, the side it moves towards (upper side if it
    // moves along the plane).
    const double c = d < 0 ? std::ceil(entry[a]) - 1 : std::floor(entry[a]);
    cell_[a] = static_cast<int>(std::clamp(c, 0.0, static_cast<double>(last_cell_[a])));
    if (d > 0) {
      step_[a] = 1;
      t_delta_[a] = 1 / d;
      t_next_[a] = (cell_[a] + 1 - line_.g0[a]) / d;
    } else if (d < 0) {
      step_[a] = -1;
      t_delta_[a] = -1 / d;
      t_next_[a] = (cell_[a] - line_.g0[a]) / d;
    } else {
      step_[a] = 0;
      t_delta_[a] = kInf;
      t_next_[a] = kInf;
    }
    from_[a] = std::clamp(entry[a] - cell_[a], 0.0, 1.0);
  }
}

bool RectTraversal::next(CellSegment& segment) {
  while (!done_) {
    // Nearest crossing; ties go to the lowest axis (the documented order).
    int axis = 0;
    if (t_next_[1] < t_next_[axis]) axis = 1;
    if (t_next_[2] < t_next_[axis]) axis = 2;
    const bool leaves = t_next_[axis] >= clip_.t_exit;
    const double t_end = leaves ? clip_.t_exit : t_next_[axis];

    Eigen::Vector3d to;
    for (int a = 0; a < 3; ++a)
      to[a] = std::clamp(line_.g0[a] + t_end * line_.dg[a] - cell_[a], 0.0, 1.0);
    if (!leaves) to[axis] = step_[axis] > 0 ? 1.0 : 0.0;

    const bool non_empty = t_end > t_;
    if (non_empty) {
      segment.cell = cell_;
      segment.t_enter = t_;
      segment.t_exit = t_end;
      segment.from = from_;
      segment.to = to;
    }

    if (leaves) {
      done_ = true;
    } else {
      cell_[axis] += step_[axis];
      if (cell_[axis] < 0 || cell_[axis] > last_cell_[axis]) {
        // Rounding put this crossing a hair before the box exit: the ray has left.
        done_ = true;
      } else {
        t_next_[axis] += t_delta_[axis];
        // The next cell starts where this one ended; on an empty segment the crossing point is
        // the entry point itself, so only the crossed coordinate flips.
        if (non_empty) from_ = to;
        from_[axis] = step_[axis] > 0 ? 0.0 : 1.0;
      }
    }
    // (Also when the walk ends: skip_to then knows how far it got.)
    t_ = std::max(t_, t_end);
    if (non_empty) return true;
  }
  return false;
}

}  // namespace echo4d::recon
