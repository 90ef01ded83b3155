#include "recon/rectilinear/rect_traversal.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>

#include "render/float_bits.h"
#include "render/interval.h"
#include "render/rounding_margins.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

using render::next_down;
using render::next_up;

constexpr double kInf = std::numeric_limits<double>::infinity();

// Unit roundoff of double, u = 2^-53: |fl(x ∘ y) − x ∘ y| <= u·|fl(x ∘ y)|·(1 + 2u). The bounds
// below use 2^-51 (or 2^-52 for one operation) where a few u suffice, and a final factor
// (1 + 2^-48) for the rounding of evaluating the bound itself.
constexpr double kSafety = 1 + 0x1p-48;

// |t − t*| for a computed crossing t of the plane g = b along axis a (dg[a] != 0): the exact
// ray's coordinate at t is within R of b, and it moves at speed >= |dg| − dg_error across it.
// `b_error` bounds |b − b*| for a plane known only to rounding (a crop face).
double crossing_error(const GridLine& line, int a, double t, double b, double b_error = 0) {
  if (!std::isfinite(t)) return kInf;
  const double v = t * line.dg[a], x = line.g0[a] + v, r = x - b;
  const double reach = std::fabs(r) + 0x1p-51 * (std::fabs(v) + std::fabs(x) + std::fabs(r)) +
                       line.g0_error[a] + std::fabs(t) * line.dg_error[a] + b_error;
  const double speed = next_down(std::fabs(line.dg[a]) - line.dg_error[a]);
  if (!(speed > 0)) return kInf;
  return next_up(next_up(reach / speed) * kSafety);
}

// The exact sign of a + b + c + d (doubles). Shewchuk's Grow-Expansion: adding one double at a
// time by error-free two-sums keeps a nonoverlapping expansion of the exact sum (smallest
// component first), whose sign is that of its largest nonzero component.
int sign_of_sum(double a, double b, double c, double d) {
  std::array<double, 4> e{a, 0, 0, 0};
  int size = 1;
  for (const double x : {b, c, d}) {
    double q = x;
    for (int i = 0; i < size; ++i) {
      const double sum = q + e[i];
      const double virtual_b = sum - q;
      const double error = (q - (sum - virtual_b)) + (e[i] - virtual_b);
      e[i] = error;
      q = sum;
    }
    e[size++] = q;
  }
  for (int i = size - 1; i >= 0; --i)
    if (e[i] != 0) return e[i] > 0 ? 1 : -1;
  return 0;
}

// The exact sign of a sum of up to 8 doubles (Grow-Expansion as above).
int sign_of_sum(std::initializer_list<double> terms) {
  std::array<double, 8> e{};
  int size = 0;
  for (const double x : terms) {
    double q = x;
    for (int i = 0; i < size; ++i) {
      const double sum = q + e[i];
      const double virtual_b = sum - q;
      const double error = (q - (sum - virtual_b)) + (e[i] - virtual_b);
      e[i] = error;
      q = sum;
    }
    e[size++] = q;
  }
  for (int i = size - 1; i >= 0; --i)
    if (e[i] != 0) return e[i] > 0 ? 1 : -1;
  return 0;
}

// The exact sign of x − (vo + top·s) (top·s by its fma residual, all exact).
int sign_against_plane(double x, double vo, double s, double top) {
  const double p = top * s;
  return sign_of_sum({x, -vo, -p, -std::fma(top, s, -p)});
}

// The exact sign of a·b + c·e + f·g + h (products split by fma: exact).
int sign_of_dot(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double h) {
  double p[3], r[3];
  for (int k = 0; k < 3; ++k) {
    p[k] = a[k] * b[k];
    r[k] = std::fma(a[k], b[k], -p[k]);
  }
  return sign_of_sum({p[0], r[0], p[1], r[1], p[2], r[2], h});
}

// A world coordinate x as a grid coordinate b = fl(fl(x − vo)/s), and a bound of |b − b*| (0
// when exact, checked by error-free transformations, as GridLine's g0).
void to_grid_coordinate(double x, double vo, double s, double& b, double& error) {
  const double diff = x - vo;
  const double back = diff - x;
  const double sum_error = (x - (diff - back)) + (-vo - back);
  b = diff / s;
  const bool exact = sum_error == 0 && std::fma(b, s, -diff) == 0;
  error = exact ? 0.0
                : next_up(0x1p-52 * (1 + 0x1p-40) * std::fabs(b) +
                          std::numeric_limits<double>::denorm_min());
}

// Whether the exact (o − vo)/s lies in [0, top] (s > 0): o >= vo, and o − vo − top·s <= 0 with
// o − vo = diff + its two-sum error and top·s = p + its fma residual, all exact.
bool exactly_in_slab(double o, double vo, double s, double top) {
  if (o < vo) return false;
  const double diff = o - vo;
  const double back = diff - o;
  const double diff_error = (o - (diff - back)) + (-vo - back);
  const double p = top * s;
  const double p_error = std::fma(top, s, -p);
  return sign_of_sum(diff, diff_error, -p, -p_error) <= 0;
}

}  // namespace

GridLine grid_line(const grid::RectVolume& volume, const render::Ray& ray) {
  ECHO4D_CHECK_MSG(
      ray.origin.allFinite() && ray.direction.allFinite() && ray.direction.squaredNorm() > 0,
      "ray origin " << ray.origin.transpose() << " direction " << ray.direction.transpose());
  GridLine line;
  // ν >= |1/|d| − 1|. |d|² = n2 + its residual to within 2^-100·n2 (exact squares by fma,
  // two-sums), so |d|² − 1 is known to within 2^-50 of itself plus that; and at the exact
  // x = |d|², |1 − 1/√x| = |x − 1| / (√x·(√x + 1)).
  double n2 = 0, residual = 0;
  for (int a = 0; a < 3; ++a) {
    const double d = ray.direction[a], square = d * d;
    residual += std::fma(d, d, -square);
    const double sum = n2 + square, back = sum - n2;
    residual += (n2 - (sum - back)) + (square - back);
    n2 = sum;
  }
  const double deviation =
      next_up(std::fabs((n2 - 1) + residual) * (1 + render::kRoundingMargin) + 0x1p-100 * n2);
  const double x_low = next_down(n2 * (1 - render::kRoundingMargin));
  const double root_low = x_low > 0 ? next_down(std::sqrt(x_low)) : 0;
  const double denominator = next_down(root_low * next_down(root_low + 1));
  const double nu = denominator > 0 ? next_up(next_up(deviation / denominator) * kSafety) : kInf;
  for (int a = 0; a < 3; ++a) {
    const double o = ray.origin[a], vo = volume.origin()[a], s = volume.spacing()[a];
    const double d = ray.direction[a];
    // g0 = fl(fl(o − vo)/s): exact when the subtraction is (two-sum error 0) and the quotient
    // is (fma residual 0); else within 2u(1 + 5u)·|g0|.
    const double diff = o - vo;
    const double back = diff - o;
    const double sum_error = (o - (diff - back)) + (-vo - back);
    const double g0 = diff / s;
    line.g0[a] = g0;
    const bool exact = sum_error == 0 && std::fma(g0, s, -diff) == 0;
    line.g0_error[a] = exact ? 0.0
                             : next_up(0x1p-52 * (1 + 0x1p-40) * std::fabs(g0) +
                                       std::numeric_limits<double>::denorm_min());
    // dg = fl(d/s) is within u(1 + 2u)·|dg| of d/s, itself within ν(1 + 2u)·|dg| of d/(|d|·s).
    const double dg = d / s;
    ECHO4D_CHECK_MSG(dg != 0 || d == 0, "ray direction " << ray.direction.transpose()
                                                         << " underflows in grid coordinates");
    line.dg[a] = dg;
    if (dg == 0) {
      const double top = volume.dims()[a] - 1;
      if (exactly_in_slab(o, vo, s, top)) {
        line.g0[a] = std::clamp(g0, 0.0, top);
      } else {
        line.outside = true;
      }
    }
    line.dg_error[a] =
        d == 0 ? 0.0 : next_up(next_up(0x1p-53 + nu) * (1 + 0x1p-40) * std::fabs(dg));
  }
  return line;
}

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

BoxClip clip_to_volume(const grid::RectVolume& volume, const render::Ray& ray) {
  return clip_to_volume(volume, grid_line(volume, ray));
}

BoxClip clip_to_volume_uncertified(const grid::RectVolume& volume, const render::Ray& ray) {
  ECHO4D_CHECK_MSG(
      ray.origin.allFinite() && ray.direction.allFinite() && ray.direction.squaredNorm() > 0,
      "ray origin " << ray.origin.transpose() << " direction " << ray.direction.transpose());
  const Eigen::Vector3d g0 = volume.to_grid(ray.origin);
  const Eigen::Vector3d dg = (ray.direction.array() / volume.spacing().array()).matrix();
  double t_enter = 0, t_exit = kInf;
  for (int a = 0; a < 3; ++a) {
    const double top = volume.dims()[a] - 1;
    if (dg[a] == 0) {
      if (g0[a] < 0 || g0[a] > top) return {};
      continue;
    }
    double t0 = (0 - g0[a]) / dg[a], t1 = (top - g0[a]) / dg[a];
    if (t0 > t1) std::swap(t0, t1);
    t_enter = std::max(t_enter, t0);
    t_exit = std::min(t_exit, t1);
  }
  if (!(t_enter < t_exit)) return {};
  return {true, t_enter, t_exit, 0};
}

namespace {

// The clip plane in grid coordinates: f(t) = m·(g0 + t·dg) − c, its rounding bound R(t), and the
// speed bounds (rect_traversal.h, clip_to_volume with a region, says why these hold).
struct GridPlane {
  Eigen::Vector3d m;
  double c = 0;
  double c_magnitude = 0;  // |d| + Σ|n_a·vo_a|: c's rounding is a few u of it

  GridPlane(const render::ClipPlane& plane, const grid::RectVolume& volume) {
    double dot = 0;
    c_magnitude = std::fabs(plane.offset);
    for (int a = 0; a < 3; ++a) {
      m[a] = plane.normal[a] * volume.spacing()[a];
      const double p = plane.normal[a] * volume.origin()[a];
      dot += p;
      c_magnitude += std::fabs(p);
    }
    c = plane.offset - dot;
  }
  double value(const GridLine& line, double t) const {
    double f = -c;
    for (int a = 0; a < 3; ++a) f += m[a] * (line.g0[a] + t * line.dg[a]);
    return f;
  }
  // >= |f̃(t) − f*(t)|: every rounding (m's, c's, the evaluation's: each a few u of a term
  // bounded by the magnitude M, 2^-48 = 32u covers them) and GridLine's errors times |m|.
  double rounding(const GridLine& line, double t) const {
    double magnitude = std::fabs(c) + c_magnitude, line_error = 0;
    for (int a = 0; a < 3; ++a) {
      const double ma = std::fabs(m[a]);
      magnitude += ma * (std::fabs(line.g0[a]) + std::fabs(t) * std::fabs(line.dg[a]));
      line_error += ma * (line.g0_error[a] + std::fabs(t) * line.dg_error[a]);
    }
    return next_up((0x1p-48 * magnitude + (1 + 0x1p-40) * line_error) * kSafety);
  }
  // fl(m·dg) and a lower bound of the exact |n·u|/|u| (<= 0: unknown).
  void speed(const GridLine& line, double& computed, double& lower) const {
    double s = 0, magnitude = 0, error = 0;
    for (int a = 0; a < 3; ++a) {
      s += m[a] * line.dg[a];
      magnitude += std::fabs(m[a] * line.dg[a]);
      error += std::fabs(m[a]) * line.dg_error[a];
    }
    computed = s;
    lower =
        next_down(std::fabs(s) - next_up((0x1p-48 * magnitude + (1 + 0x1p-40) * error) * kSafety));
  }
};

}  // namespace

BoxClip clip_to_volume(const grid::RectVolume& volume, const GridLine& line) {
  return clip_to_volume(volume, line, render::Ray{}, render::ClipRegion{});
}

BoxClip clip_to_volume(const grid::RectVolume& volume, const GridLine& line, const render::Ray& ray,
                       const render::ClipRegion& region) {
  // In grid coordinates the box is [0, n-1] per axis: the slab test, divisions allowed here
  // (once per ray), never by a zero component.
  const Eigen::Vector3d& g0 = line.g0;
  const Eigen::Vector3d& dg = line.dg;
  if (line.outside) return {};  // certainly outside a slab it runs parallel to
  // The exact t_enter* = max(0, max_a t0*_a) lies between the maxima of the crossings less and
  // plus their errors (likewise t_exit* between minima): an axis whose crossing is far from
  // binding does not count, however ill-conditioned (a ray nearly parallel to its planes).
  double t_enter = 0, t_exit = kInf;
  double enter_lo = 0, enter_hi = 0, exit_lo = kInf, exit_hi = kInf;
  for (int a = 0; a < 3; ++a) {
    const double top = volume.dims()[a] - 1;
    // The slab's faces: the volume's, or the crop box's where it lies strictly inside.
    double b_lo = 0, b_hi = top, e_lo = 0, e_hi = 0;
    if (region.crop) {
      const double lo = region.crop->min()[a], hi = region.crop->max()[a];
      ECHO4D_CHECK_MSG(std::isfinite(lo) && std::isfinite(hi), "crop box axis " << a);
      const double vo = volume.origin()[a], s = volume.spacing()[a];
      if (!(lo <= hi) || sign_against_plane(hi, vo, s, 0) < 0 ||
          sign_against_plane(lo, vo, s, top) > 0)
        return {};  // the crop slab certainly misses the volume's
      if (dg[a] == 0 && (ray.origin[a] < lo || ray.origin[a] > hi)) return {};
      if (sign_against_plane(lo, vo, s, 0) > 0) to_grid_coordinate(lo, vo, s, b_lo, e_lo);
      if (sign_against_plane(hi, vo, s, top) < 0) to_grid_coordinate(hi, vo, s, b_hi, e_hi);
    }
    if (dg[a] == 0) continue;  // inside this slab (grid_line decided it exactly)
    double t0 = (b_lo - g0[a]) / dg[a], t1 = (b_hi - g0[a]) / dg[a];
    double e0 = crossing_error(line, a, t0, b_lo, e_lo),
           e1 = crossing_error(line, a, t1, b_hi, e_hi);
    if (t0 > t1) {
      std::swap(t0, t1);
      std::swap(e0, e1);
    }
    t_enter = std::max(t_enter, t0);
    t_exit = std::min(t_exit, t1);
    // (An unbounded error leaves the ends unbounded: no ∞ − ∞.)
    enter_lo = std::max(enter_lo, std::isfinite(e0) ? next_down(t0 - e0) : -kInf);
    enter_hi = std::max(enter_hi, std::isfinite(e0) ? next_up(t0 + e0) : kInf);
    exit_lo = std::min(exit_lo, std::isfinite(e1) ? next_down(t1 - e1) : -kInf);
    exit_hi = std::min(exit_hi, std::isfinite(e1) ? next_up(t1 + e1) : kInf);
  }
  if (region.plane) {
    const render::ClipPlane& plane = *region.plane;
    ECHO4D_CHECK_MSG(plane.normal.allFinite() && std::isfinite(plane.offset) &&
                         plane.normal.cwiseAbs().maxCoeff() <= 1e100 &&
                         std::fabs(plane.offset) <= 1e100 && plane.normal.squaredNorm() > 0,
                     "clip plane " << plane.normal.transpose() << " " << plane.offset);
    // sign(n·u*) = sign(n·u): exact.
    const int direction = sign_of_dot(plane.normal, ray.direction, 0);
    if (direction == 0) {
      // Parallel: kept or removed whole by the exact sign of n·o − d.
      if (sign_of_dot(plane.normal, ray.origin, -plane.offset) > 0) return {};
    } else {
      const GridPlane p(plane, volume);
      // f* is increasing (direction > 0: the plane bounds the exit) or decreasing (the entry);
      // [t_enter*, t_exit*] ⊂ [enter_lo, exit_hi] (enter_lo >= 0).
      const auto certainly_kept = [&](double t) {
        return std::isfinite(t) && p.value(line, t) + p.rounding(line, t) <= 0;
      };
      const auto certainly_removed = [&](double t) {
        return std::isfinite(t) && p.value(line, t) - p.rounding(line, t) > 0;
      };
      const double first = enter_lo, last = exit_hi;
      const bool kept_whole = direction > 0 ? certainly_kept(last) : certainly_kept(first);
      const bool removed_whole = direction > 0 ? certainly_removed(first) : certainly_removed(last);
      if (removed_whole) return {};
      if (!kept_whole) {
        double computed = 0, lower = 0;
        p.speed(line, computed, lower);
        double t_p = kInf, e = kInf;
        if (lower > 0) {
          t_p = -p.value(line, 0) / computed;
          if (std::isfinite(t_p)) {
            const double reach = std::fabs(p.value(line, t_p)) + p.rounding(line, t_p);
            e = next_up(next_up(reach / lower) * kSafety);
          }
        }
        if (direction > 0) {
          if (std::isfinite(t_p)) t_exit = std::min(t_exit, t_p);
          exit_lo = std::min(exit_lo, std::isfinite(e) ? next_down(t_p - e) : -kInf);
          exit_hi = std::min(exit_hi, std::isfinite(e) ? next_up(t_p + e) : kInf);
        } else {
          if (std::isfinite(t_p)) t_enter = std::max(t_enter, t_p);
          enter_lo = std::max(enter_lo, std::isfinite(e) ? next_down(t_p - e) : -kInf);
          enter_hi = std::max(enter_hi, std::isfinite(e) ? next_up(t_p + e) : kInf);
        }
      }
    }
  }
  const double error = std::max({next_up(t_enter - enter_lo), next_up(enter_hi - t_enter),
                                 next_up(t_exit - exit_lo), next_up(exit_hi - t_exit)});
  BoxClip clip;
  if (t_enter < t_exit) {
    clip.hit = true;
    clip.t_enter = t_enter;
    clip.t_exit = t_exit;
    clip.t_error = error;
    return clip;
  }
  // A miss; the exact part inside is [t_enter*, t_exit*] ⊂ [enter_lo, exit_hi], if not empty.
  const double possible = next_up(exit_hi - enter_lo);
  if (!(possible > 0)) return clip;
  clip.t_error = std::isnan(possible) ? kInf : possible;
  return clip;
}

BoxClip clip_to_volume_uncertified(const grid::RectVolume& volume, const render::Ray& ray,
                                   const render::ClipRegion& region) {
  BoxClip clip = clip_to_volume_uncertified(volume, ray);
  if (!clip.hit || !region.active()) return clip;
  if (!render::clip_range(region, ray, clip.t_enter, clip.t_exit)) return {};
  return clip;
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
