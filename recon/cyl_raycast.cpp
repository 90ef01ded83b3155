#include "recon/cyl_raycast.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <functional>
#include <limits>
#include <numbers>
#include <vector>

#include "recon/cyl_traversal.h"
#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/interval.h"
#include "render/pixel_loop.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {
namespace {

using render::Composite;
using render::next_down;
using render::next_up;

constexpr double kU = std::numeric_limits<double>::epsilon() / 2;  // unit roundoff
constexpr double kInf = std::numeric_limits<double>::infinity();

// Relative rounding bound of one trilinear evaluation (7 lerps in three levels, each
// p + w·(q − p) within ~3u of max(|p|, |q|)) with a factor 2 of margin: 18u.
constexpr double kTrilinearMargin = 18 * kU;

}  // namespace

CylField::CylField(const grid::CylindricalVolume& volume) : volume_(&volume) {
  const int fs = volume.field_index("absorption"), fe = volume.field_index("emission");
  sigma_ = volume.field(fs).data();
  emission_ = volume.field(fe).data();
  const auto& g = volume.grid();
  auto check = [&](const float* v, const char* name, double& largest) {
    for (std::size_t n = 0; n < g.sample_count(); ++n) {
      if (!(std::isfinite(v[n]) && v[n] >= 0)) {
        const std::size_t i = n % g.nr, j = (n / g.nr) % g.ny, k = n / (g.nr * std::size_t(g.ny));
        throw InputError(std::string("field '") + name + "' sample (i=" + std::to_string(i) +
                         ", j=" + std::to_string(j) + ", k=" + std::to_string(k) + ") is " +
                         std::to_string(v[n]) + ": must be finite and >= 0");
      }
      largest = std::max(largest, static_cast<double>(v[n]));
    }
  };
  check(sigma_, "absorption", sigma_max_);
  check(emission_, "emission", emission_max_);
}

void CylField::sample(double ri, double yj, double pk, double& sigma, double& emission) const {
  const auto& g = volume_->grid();
  auto bracket = [](double x, int n, int& lo, double& w) {
    // Clamped into [0, n−1]; the cell below the last sample (w = 1 there).
    if (!(x > 0)) x = 0;
    if (x > n - 1) x = n - 1;
    lo = std::min(static_cast<int>(std::floor(x)), std::max(n - 2, 0));
    w = x - lo;  // exact (Sterbenz)
  };
  int i0, j0;
  double wr, wy;
  bracket(ri, g.nr, i0, wr);
  bracket(yj, g.ny, j0, wy);
  const double kf = std::floor(pk);
  const double wp = pk - kf;
  const int k0 = g.wrap_k(static_cast<int>(static_cast<long>(kf) % g.nphi));
  const int k1 = g.wrap_k(k0 + 1);
  const int i1 = std::min(i0 + 1, g.nr - 1), j1 = std::min(j0 + 1, g.ny - 1);
  auto lerp = [](double p, double q, double w) { return p + w * (q - p); };
  auto value = [&](const float* v) {
    auto at = [&](int i, int j, int k) { return static_cast<double>(v[g.index(i, j, k)]); };
    auto plane = [&](int k) {
      return lerp(lerp(at(i0, j0, k), at(i1, j0, k), wr), lerp(at(i0, j1, k), at(i1, j1, k), wr),
                  wy);
    };
    return lerp(plane(k0), plane(k1), wp);
  };
  sigma = value(sigma_);
  emission = value(emission_);
}

Eigen::AlignedBox3d cylindrical_bounds(const grid::CylindricalGrid& g) {
  const double R = g.r(g.nr - 1);
  return Eigen::AlignedBox3d(Eigen::Vector3d(-R, g.y(0), -R), Eigen::Vector3d(R, g.y(g.ny - 1), R));
}

namespace {

// The ray's fixed quantities for bounding pieces.
struct RayGeometry {
  Eigen::Vector3d o, d;
  double a = 0;       // d_x² + d_z²
  double t_star = 0;  // closest approach to the axis (when a > 0)
  double t_star_error = 0;
  double origin_scale = 0;  // max |o_c|
};

RayGeometry ray_geometry(const render::Ray& ray) {
  RayGeometry g;
  g.o = ray.origin;
  g.d = ray.direction;
  g.a = g.d.x() * g.d.x() + g.d.z() * g.d.z();
  g.origin_scale = g.o.cwiseAbs().maxCoeff();
  if (g.a > 0) {
    const double b = g.o.x() * g.d.x() + g.o.z() * g.d.z();
    g.t_star = -b / g.a;
    const double big_b = std::fabs(g.o.x() * g.d.x()) + std::fabs(g.o.z() * g.d.z());
    g.t_star_error = 8 * kU * (big_b / g.a + std::fabs(g.t_star));
  }
  return g;
}

struct Point {
  double rho, y, p;  // radius, y, φ index (reduced)
};

Point point_at(const grid::CylindricalGrid& grid, const RayGeometry& ray, double t) {
  const Eigen::Vector3d q = ray.o + t * ray.d;
  return {std::hypot(q.x(), q.z()), q.y(), grid.to_index(0, grid.y0, std::atan2(q.z(), q.x())).z()};
}

struct Bounds {
  render::ConstantRange sigma, emission;
  long evaluations = 0;
};

// Points along one index axis where a multilinear-per-cell function can take its extremes over
// [lo, hi]: the ends and every grid line in between.
void axis_points(double lo, double hi, std::vector<double>& out) {
  out.clear();
  out.push_back(lo);
  for (double m = std::floor(lo) + 1; m < hi; m += 1) out.push_back(m);
  if (hi > lo) out.push_back(hi);
}

// Certified σ, ε ranges over the exact points of the ray for t in [ta, tb].
Bounds piece_bounds(const CylField& field, const RayGeometry& ray, double ta, double tb) {
  const grid::CylindricalGrid& grid = field.grid();
  const Point pa = point_at(grid, ray, ta), pb = point_at(grid, ray, tb);
  // Rounding of a computed point o + t·d: at most ~2u per coordinate of |o| + |t|; 4× margin.
  const double position_error =
      8 * kU * (ray.origin_scale + std::max(std::fabs(ta), std::fabs(tb))) +
      std::numeric_limits<double>::denorm_min();
  double r_lo = std::min(pa.rho, pb.rho), r_hi = std::max(pa.rho, pb.rho);
  if (ray.a > 0 && ray.t_star >= ta - ray.t_star_error && ray.t_star <= tb + ray.t_star_error) {
    const double ts = std::clamp(ray.t_star, ta, tb);
    // ρ at a parameter off t* by δ exceeds ρ* by at most sqrt(a)·|δ|.
    const double rho = point_at(grid, ray, ts).rho - std::sqrt(ray.a) * ray.t_star_error;
    r_lo = std::min(r_lo, rho);
  }
  const double radial_error = position_error + 4 * kU * r_hi;
  r_lo = std::max(0.0, r_lo - radial_error);
  r_hi = r_hi + radial_error;
  const double y_lo = std::min(pa.y, pb.y) - position_error,
               y_hi = std::max(pa.y, pb.y) + position_error;

  // Index box (each division adds a relative rounding; 4u of margin each side).
  const double ri_lo = std::clamp(r_lo / grid.dr * (1 - 4 * kU), 0.0, grid.nr - 1.0);
  const double ri_hi = std::clamp(r_hi / grid.dr * (1 + 4 * kU), 0.0, grid.nr - 1.0);
  auto y_index = [&](double y, double sign) {
    const double v = (y - grid.y0) / grid.dy;
    return v + sign * 4 * kU * ((std::fabs(y) + std::fabs(grid.y0)) / grid.dy + std::fabs(v));
  };
  const double yj_lo = std::clamp(y_index(y_lo, -1), 0.0, grid.ny - 1.0);
  const double yj_hi = std::clamp(y_index(y_hi, +1), 0.0, grid.ny - 1.0);

  const double n = grid.nphi;
  bool full_turn = r_lo <= 1e3 * radial_error;  // at or near the axis φ is undetermined
  double p_lo = 0, p_hi = 0;
  if (!full_turn) {
    double sweep = std::fmod(pb.p - pa.p, n);  // in (−n, n)
    if (sweep > 0.5 * n) sweep -= n;
    if (sweep < -0.5 * n) sweep += n;
    // A sweep within rounding of half a turn has an ambiguous direction: take the whole turn.
    const double angle_error =
        (radial_error / r_lo + 8 * kU * (2 * std::numbers::pi + std::fabs(grid.phi0))) /
            grid.dphi() +
        8 * kU * n;
    full_turn = std::fabs(sweep) >= 0.5 * n - 2 * angle_error;
    p_lo = std::min(pa.p, pa.p + sweep) - angle_error;
    p_hi = std::max(pa.p, pa.p + sweep) + angle_error;
    if (p_hi - p_lo >= n) full_turn = true;
  }

  thread_local std::vector<double> rs, ys, ps;
  axis_points(ri_lo, ri_hi, rs);
  axis_points(yj_lo, yj_hi, ys);
  if (full_turn) {
    ps.clear();
    for (int k = 0; k < grid.nphi; ++k) ps.push_back(k);
  } else {
    axis_points(p_lo, p_hi, ps);
  }
  double s_lo = kInf, s_hi = 0, e_lo = kInf, e_hi = 0;
  Bounds b;
  for (double p : ps) {
    for (double y : ys) {
      for (double r : rs) {
        double s, e;
        field.sample(r, y, p, s, e);
        s_lo = std::min(s_lo, s);
        s_hi = std::max(s_hi, s);
        e_lo = std::min(e_lo, e);
        e_hi = std::max(e_hi, e);
        ++b.evaluations;
      }
    }
  }
  // Rounding of the evaluations: relative to the largest sample involved (<= the largest value
  // found over the box, plus its own rounding). All samples are >= 0, so are the exact values.
  auto widen = [](double lo, double hi, render::ConstantRange& out) {
    const double slack = kTrilinearMargin * hi * (1 + 4 * kTrilinearMargin);
    out.lower = std::max(0.0, next_down(lo - slack));
    out.upper = hi == 0 ? 0.0 : next_up(hi + slack);
  };
  widen(s_lo, s_hi, b.sigma);
  widen(e_lo, e_hi, b.emission);
  return b;
}

struct Piece {
  double ta = 0, tb = 0;
  Composite value;
  bool empty = false;  // σ = ε = 0 over the whole piece: I = 0, T = 1 exactly
};

Piece make_piece(const CylField& field, const RayGeometry& ray, double ta, double tb,
                 long& evaluations) {
  Piece piece;
  piece.ta = ta;
  piece.tb = tb;
  Bounds b = piece_bounds(field, ray, ta, tb);
  evaluations += b.evaluations;
  if (b.sigma.upper == 0 && b.emission.upper == 0) {
    piece.empty = true;
    return piece;  // Composite{} is the identity
  }
  // Midpoint sample for the estimate (clamped into the certified range).
  const Point m = point_at(field.grid(), ray, 0.5 * (ta + tb));
  double s, e;
  field.sample(m.rho / field.grid().dr, (m.y - field.grid().y0) / field.grid().dy, m.p, s, e);
  b.sigma.mean = std::clamp(s, b.sigma.lower, b.sigma.upper);
  b.emission.mean = std::clamp(e, b.emission.lower, b.emission.upper);
  piece.value = render::constant_bounds(b.sigma, b.emission, tb - ta);
  // No absorption anywhere on the piece: T = e^0 = 1 exactly (the outward-rounded exp would lose
  // a few ulps per piece, which add up over many pieces).
  if (b.sigma.upper == 0) piece.value.transparency = {1, 1, 1};
  return piece;
}

double width(const render::Amended& a) {
  return next_up(a.upper - a.lower);
}

}  // namespace

// Refinement. Expanding the composited interval one factor at a time (all terms >= 0), the
// width of the ray's intensity interval is at most Σ_p T̄_front(p)·(|I_p| + |T_p|·R̄_back(p)),
// T̄_front the certified upper bound of the transparency in front of piece p and R̄_back that of
// the intensity behind it. Each sweep computes these contributions and bisects every piece whose
// contribution exceeds δ/N (N pieces): while the width exceeds δ some piece does, so every sweep
// makes progress, and the widest contributions are refined first. Pieces whose midpoint rounds
// to an end cannot be split (the budget runs out only on pathological rays).
CylCpResult cast_cylcp(const CylField& field, const render::Ray& ray, const CylCpOptions& options) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  CylCpResult result;
  CylTraversal walk(field.grid(), ray);
  const CylClip clip = walk.clip();
  // The clip's parameters may be off by t_error at either end: the exact ray may hold up to
  // 2·t_error more or less of the volume than the pieces (outside, σ = ε = 0).
  const double length_slack = 2 * clip.t_error;
  const double sigma_max = field.sigma_max(), emission_max = field.emission_max();
  if (!clip.hit) {
    // (0·inf would be NaN: no emission anywhere means no intensity whatever the length.)
    result.intensity = {
        0, 0, length_slack == 0 || emission_max == 0 ? 0.0 : next_up(emission_max * length_slack)};
    const double t_lo =
        length_slack == 0 || sigma_max == 0
            ? 1.0
            : render::exp(render::Interval(-next_up(sigma_max * length_slack))).lo();
    result.transparency = {t_lo, 1, 1};
    result.met = width(result.intensity) <= options.tolerance || result.intensity.upper == 0;
    return result;
  }

  const RayGeometry geometry = ray_geometry(ray);
  thread_local std::vector<Piece> pieces, next;
  thread_local std::vector<double> front_upper, back_upper;
  pieces.clear();
  CylSegment segment;
  while (walk.next(segment)) {
    ++result.segments;
    pieces.push_back(
        make_piece(field, geometry, segment.t_enter, segment.t_exit, result.box_evaluations));
  }

  // The clip margin (below) takes part of the tolerance.
  const double margin_estimate =
      emission_max == 0 ? 0.0
                        : emission_max * length_slack +
                              (sigma_max == 0 ? 0.0 : std::expm1(sigma_max * length_slack)) *
                                  emission_max * (clip.t_exit - clip.t_enter + length_slack);
  const double target = options.tolerance * (1 - 1e-9) - 2 * margin_estimate;

  Composite total;
  for (;;) {
    const std::size_t count = pieces.size();
    front_upper.resize(count);
    back_upper.resize(count + 1);
    total = Composite{};
    for (std::size_t p = 0; p < count; ++p) {
      front_upper[p] = total.transparency.upper;
      if (!pieces[p].empty) render::composite_behind(total, pieces[p].value);
    }
    // target <= 0: the clip's own uncertainty exceeds the tolerance; refining cannot help.
    if (width(total.intensity) <= target || !(target > 0)) break;
    back_upper[count] = 0;
    for (std::size_t p = count; p-- > 0;) {
      const Composite& v = pieces[p].value;
      back_upper[p] =
          pieces[p].empty
              ? back_upper[p + 1]
              : next_up(v.intensity.upper + next_up(v.transparency.upper * back_upper[p + 1]));
    }
    const double threshold = target / static_cast<double>(count);
    next.clear();
    bool split_any = false;
    for (std::size_t p = 0; p < count; ++p) {
      const Piece& piece = pieces[p];
      const double contribution =
          piece.empty ? 0.0
                      : front_upper[p] * (width(piece.value.intensity) +
                                          width(piece.value.transparency) * back_upper[p + 1]);
      const double mid = 0.5 * (piece.ta + piece.tb);
      const bool can_split = mid > piece.ta && mid < piece.tb &&
                             static_cast<long>(count + next.size() - p) < options.max_pieces;
      if (contribution > threshold && can_split) {
        next.push_back(make_piece(field, geometry, piece.ta, mid, result.box_evaluations));
        next.push_back(make_piece(field, geometry, mid, piece.tb, result.box_evaluations));
        split_any = true;
      } else {
        next.push_back(piece);
      }
    }
    pieces.swap(next);
    if (!split_any) break;
  }
  result.pieces = static_cast<long>(pieces.size());

  // Widen by the clip uncertainty: a front or back sliver of length <= length_slack adds at most
  // ε_max·length_slack and changes the attenuation of the rest by a factor within
  // e^{±σ_max·length_slack}.
  render::Amended intensity = total.intensity, transparency = total.transparency;
  if (length_slack > 0) {
    const double depth = sigma_max == 0 ? 0.0 : next_up(sigma_max * length_slack);
    // e^{±depth}, outward; exactly 1 without absorption.
    const double grow = depth == 0 ? 1.0 : render::exp(render::Interval(depth)).hi();
    const double shrink = depth == 0 ? 1.0 : render::exp(render::Interval(-depth)).lo();
    const double extra = emission_max == 0 ? 0.0 : next_up(emission_max * length_slack);
    intensity.upper = next_up(next_up(intensity.upper * grow) + extra);
    intensity.lower = std::max(0.0, next_down(next_down(intensity.lower * shrink) - extra));
    transparency.upper = std::min(1.0, next_up(transparency.upper * grow));
    transparency.lower = std::max(0.0, next_down(transparency.lower * shrink));
  }
  intensity.estimate = std::clamp(intensity.estimate, intensity.lower, intensity.upper);
  transparency.estimate = std::clamp(transparency.estimate, transparency.lower, transparency.upper);
  result.intensity = intensity;
  result.transparency = transparency;
  result.met = intensity.upper - intensity.lower <= options.tolerance;
  return result;
}

PcResult cast_cylpc(const CylField& field, const render::Ray& ray, const PcOptions& options) {
  ECHO4D_CHECK_MSG(std::isfinite(options.step) && options.step > 0, "step " << options.step);
  PcResult result;
  const grid::CylindricalGrid& grid = field.grid();
  const CylClip clip = clip_to_cylinder(grid, ray);
  if (!clip.hit) return result;
  return march_piecewise_constant(
      clip.t_enter, clip.t_exit, options.step, [&](double t, double& sigma, double& emission) {
        const Eigen::Vector3d cyl =
            grid::cylindrical_from_cartesian(ray.origin + t * ray.direction);
        const Eigen::Vector3d index = grid.to_index(cyl.x(), cyl.y(), cyl.z());
        field.sample(index.x(), index.y(), index.z(), sigma, emission);
      });
}

render::Image render_cylcp(const CylField& field, const render::Camera& camera, int width,
                           int height, const CylCpOptions& options, RenderStats* stats,
                           bool show_progress) {
  render::Image image(width, height);
  render::CertifiedLayers layers(image);
  std::vector<CylCpResult> results(image.pixel_count());
  render::for_each_pixel(width, height, show_progress, "cylcp render", [&](int x, int y) {
    results[image.index(x, y)] = cast_cylcp(field, camera.pixel_ray(x, y, width, height), options);
  });
  RenderStats s;
  for (std::size_t n = 0; n < results.size(); ++n) {
    const CylCpResult& r = results[n];
    layers.store(n, r.intensity);
    s.add(r.pieces, r.segments, r.met, r.intensity);
  }
  if (stats) *stats = s;
  return image;
}

render::Image render_cylpc(const CylField& field, const render::Camera& camera, int width,
                           int height, const PcOptions& options, bool show_progress) {
  render::Image image(width, height);
  auto& estimate = image.add_layer("estimate");
  auto& transparency = image.add_layer("transparency");
  render::for_each_pixel(width, height, show_progress, "cylpc render", [&](int x, int y) {
    const PcResult r = cast_cylpc(field, camera.pixel_ray(x, y, width, height), options);
    estimate[image.index(x, y)] = static_cast<float>(r.intensity);
    transparency[image.index(x, y)] = static_cast<float>(r.transparency);
  });
  return image;
}

}  // namespace echo4d::recon
