#include "recon/grid/ray_clip.h"

#include <algorithm>
#include <cmath>
#include <initializer_list>
#include <limits>

#include "render/float_bits.h"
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

namespace {

// grid_line for a frame of origin `vo` and spacing `sp`; with `dims`, the slab test along axes
// the ray does not move along (none without: the world frame of clip_to_region).
GridLine grid_line_in(const Eigen::Vector3d& vo_all, const Eigen::Vector3d& sp,
                      const std::array<int, 3>* dims, const render::Ray& ray) {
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
    const double o = ray.origin[a], vo = vo_all[a], s = sp[a];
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
    if (dg == 0 && dims) {
      const double top = (*dims)[a] - 1;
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

}  // namespace

GridLine grid_line(const grid::RectVolume& volume, const render::Ray& ray) {
  return grid_line_in(volume.origin(), volume.spacing(), &volume.dims(), ray);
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

  GridPlane(const render::ClipPlane& plane, const Eigen::Vector3d& origin,
            const Eigen::Vector3d& spacing) {
    double dot = 0;
    c_magnitude = std::fabs(plane.offset);
    for (int a = 0; a < 3; ++a) {
      m[a] = plane.normal[a] * spacing[a];
      const double p = plane.normal[a] * origin[a];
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

namespace {

// The slab test's state: t_enter*, t_exit* of the exact ray lie in [enter_lo, enter_hi] and
// [exit_lo, exit_hi]; t_enter, t_exit are the computed ends.
struct Brackets {
  double t_enter = 0, t_exit = kInf;
  double enter_lo = 0, enter_hi = 0, exit_lo = kInf, exit_hi = kInf;

  // One more constraint t >= t0 (within e0 of the exact) and t <= t1 (within e1); swapped when
  // given the other way round.
  void face(double t0, double e0, double t1, double e1) {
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

  BoxClip result() const {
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
};

// The frame's box faces per axis, g = 0 and g = top (none in the world frame: top < 0).
struct Frame {
  Eigen::Vector3d origin, spacing;
  std::array<double, 3> top{-1, -1, -1};
};

// Narrows `b` by the region (clip_to_volume's header says how). `line` is the ray in `frame`'s
// coordinates. False: the kept part is certainly empty.
bool narrow_to_region(const Frame& frame, const GridLine& line, const render::Ray& ray,
                      const render::ClipRegion& region, Brackets& b) {
  const Eigen::Vector3d& g0 = line.g0;
  const Eigen::Vector3d& dg = line.dg;
  if (region.crop) {
    for (int a = 0; a < 3; ++a) {
      const double lo = region.crop->min()[a], hi = region.crop->max()[a];
      ECHO4D_CHECK_MSG(std::isfinite(lo) && std::isfinite(hi), "crop box axis " << a);
      const double vo = frame.origin[a], s = frame.spacing[a], top = frame.top[a];
      const bool box = top >= 0;
      if (!(lo <= hi) || (box && (sign_against_plane(hi, vo, s, 0) < 0 ||
                                  sign_against_plane(lo, vo, s, top) > 0)))
        return false;  // the crop slab certainly misses the frame's
      if (dg[a] == 0) {
        // Exactly: d = 0 along this axis, the exact ray's coordinate is the origin's.
        if (ray.origin[a] < lo || ray.origin[a] > hi) return false;
        continue;
      }
      // A face at or outside the frame's own (exactly) is not used: the frame's binds.
      const bool use_lo = !box || sign_against_plane(lo, vo, s, 0) > 0;
      const bool use_hi = !box || sign_against_plane(hi, vo, s, top) < 0;
      if (!use_lo && !use_hi) continue;
      double b_lo = 0, b_hi = 0, e_lo = 0, e_hi = 0;
      to_grid_coordinate(lo, vo, s, b_lo, e_lo);
      to_grid_coordinate(hi, vo, s, b_hi, e_hi);
      const double t_lo = (b_lo - g0[a]) / dg[a], t_hi = (b_hi - g0[a]) / dg[a];
      const double err_lo = crossing_error(line, a, t_lo, b_lo, e_lo);
      const double err_hi = crossing_error(line, a, t_hi, b_hi, e_hi);
      // The ray enters the slab at the lower face when it moves up the axis, else at the upper.
      const bool up = dg[a] > 0;
      const double enter = up ? t_lo : t_hi, exit = up ? t_hi : t_lo;
      const double enter_error = up ? err_lo : err_hi, exit_error = up ? err_hi : err_lo;
      const bool use_enter = up ? use_lo : use_hi, use_exit = up ? use_hi : use_lo;
      // A face not used never binds: -∞ (entry) or +∞ (exit), with no error.
      b.face(use_enter ? enter : -kInf, use_enter ? enter_error : 0, use_exit ? exit : kInf,
             use_exit ? exit_error : 0);
    }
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
      return sign_of_dot(plane.normal, ray.origin, -plane.offset) <= 0;
    }
    const GridPlane p(plane, frame.origin, frame.spacing);
    // f* is increasing (direction > 0: the plane bounds the exit) or decreasing (the entry);
    // [t_enter*, t_exit*] ⊂ [enter_lo, exit_hi] (enter_lo >= 0).
    const auto certainly_kept = [&](double t) {
      return std::isfinite(t) && p.value(line, t) + p.rounding(line, t) <= 0;
    };
    const auto certainly_removed = [&](double t) {
      return std::isfinite(t) && p.value(line, t) - p.rounding(line, t) > 0;
    };
    const double first = b.enter_lo, last = b.exit_hi;
    const bool kept_whole = direction > 0 ? certainly_kept(last) : certainly_kept(first);
    const bool removed_whole = direction > 0 ? certainly_removed(first) : certainly_removed(last);
    if (removed_whole) return false;
    if (kept_whole) return true;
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
    // (An unknown crossing leaves the computed end where it is, its bracket unbounded.)
    if (direction > 0) {
      b.face(-kInf, 0, std::isfinite(t_p) ? t_p : b.t_exit, e);
    } else {
      b.face(std::isfinite(t_p) ? t_p : b.t_enter, e, kInf, 0);
    }
  }
  return true;
}

}  // namespace

BoxClip clip_to_volume(const grid::RectVolume& volume, const GridLine& line,
                       const render::Ray& ray, const render::ClipRegion& region) {
  // In grid coordinates the box is [0, n-1] per axis: the slab test, divisions allowed here
  // (once per ray), never by a zero component.
  const Eigen::Vector3d& g0 = line.g0;
  const Eigen::Vector3d& dg = line.dg;
  if (line.outside) return {};  // certainly outside a slab it runs parallel to
  // The exact t_enter* = max(0, max_a t0*_a) lies between the maxima of the crossings less and
  // plus their errors (likewise t_exit* between minima): an axis whose crossing is far from
  // binding does not count, however ill-conditioned (a ray nearly parallel to its planes).
  Brackets b;
  Frame frame{volume.origin(), volume.spacing()};
  for (int a = 0; a < 3; ++a) {
    const double top = volume.dims()[a] - 1;
    frame.top[a] = top;
    if (dg[a] == 0) continue;  // inside this slab (grid_line decided it exactly)
    const double t0 = (0 - g0[a]) / dg[a], t1 = (top - g0[a]) / dg[a];
    b.face(t0, crossing_error(line, a, t0, 0), t1, crossing_error(line, a, t1, top));
  }
  if (region.active() && !narrow_to_region(frame, line, ray, region, b)) return {};
  return b.result();
}

BoxClip clip_to_region(const render::Ray& ray, const render::ClipRegion& region,
                       const BoxClip& clip) {
  if (!region.active() || !clip.hit) return clip;
  const Frame frame{Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones()};
  const GridLine line = grid_line_in(frame.origin, frame.spacing, nullptr, ray);
  Brackets b;
  b.face(clip.t_enter, clip.t_error, clip.t_exit, clip.t_error);
  const Brackets before = b;
  if (!narrow_to_region(frame, line, ray, region, b)) return {};
  // Where the region binds nowhere, the clip is the caster's own, bit for bit (the brackets'
  // outward rounding would add an ulp to t_error).
  if (b.t_enter == before.t_enter && b.t_exit == before.t_exit &&
      b.enter_lo == before.enter_lo && b.enter_hi == before.enter_hi &&
      b.exit_lo == before.exit_lo && b.exit_hi == before.exit_hi)
    return clip;
  return b.result();
}

BoxClip clip_to_volume_uncertified(const grid::RectVolume& volume, const render::Ray& ray,
                                   const render::ClipRegion& region) {
  BoxClip clip = clip_to_volume_uncertified(volume, ray);
  if (!clip.hit || !region.active()) return clip;
  if (!render::clip_range(region, ray, clip.t_enter, clip.t_exit)) return {};
  return clip;
}

}  // namespace echo4d::recon
