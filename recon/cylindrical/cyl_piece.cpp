#include "recon/cylindrical/cyl_piece.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <vector>

#include "render/ball.h"
#include "render/float_bits.h"
#include "render/interval.h"
#include "render/rules.h"
#include "render/trilinear_line.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

using render::Ball;
using render::Composite;
using render::Interval;
using render::next_down;
using render::next_up;

constexpr double kU = std::numeric_limits<double>::epsilon() / 2;  // unit roundoff
constexpr double kInf = std::numeric_limits<double>::infinity();

// Relative rounding bound of one trilinear evaluation (7 lerps in three levels, each
// p + w·(q − p) within ~3u of max(|p|, |q|)) with a factor 2 of margin: 18u.
constexpr double kTrilinearMargin = 18 * kU;

// Upper bound of a short sum of non-negative rounded terms (see ball_detail::up).
double up(double x) {
  return render::ball_detail::up(x);
}

double width(const render::Amended& a) {
  return next_up(a.upper - a.lower);
}

}  // namespace

CylRayGeometry::CylRayGeometry(const render::Ray& ray)
    : origin(ray.origin), direction(ray.direction) {
  a = direction.x() * direction.x() + direction.z() * direction.z();
  origin_scale = origin.cwiseAbs().maxCoeff();
  if (a > 0) {
    const double b = origin.x() * direction.x() + origin.z() * direction.z();
    t_star = -b / a;
    const double big_b =
        std::fabs(origin.x() * direction.x()) + std::fabs(origin.z() * direction.z());
    t_star_error = 8 * kU * (big_b / a + std::fabs(t_star));
  }
}

// ---- piecewise-constant bounds ----

namespace {

struct Point {
  double rho, y, p;  // radius, y, φ index (reduced)
};

Point point_at(const grid::CylindricalGrid& grid, const CylRayGeometry& ray, double t) {
  const Eigen::Vector3d q = ray.origin + t * ray.direction;
  return {std::hypot(q.x(), q.z()), q.y(), grid.to_index(0, grid.y0, std::atan2(q.z(), q.x())).z()};
}

// Points along one index axis where a multilinear-per-cell function can take its extremes over
// [lo, hi]: the ends and every grid line in between.
void axis_points(double lo, double hi, std::vector<double>& out) {
  out.clear();
  out.push_back(lo);
  for (double m = std::floor(lo) + 1; m < hi; m += 1) out.push_back(m);
  if (hi > lo) out.push_back(hi);
}

}  // namespace

CylPieceBounds cyl_piece_bounds(const CylField& field, const CylRayGeometry& ray, double ta,
                                double tb, CylPieceScratch* scratch) {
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

  std::optional<CylPieceScratch> local;
  if (!scratch) scratch = &local.emplace();
  std::vector<double>&rs = scratch->rs, &ys = scratch->ys, &ps = scratch->ps;
  axis_points(ri_lo, ri_hi, rs);
  axis_points(yj_lo, yj_hi, ys);
  if (full_turn) {
    ps.clear();
    for (int k = 0; k < grid.nphi; ++k) ps.push_back(k);
  } else {
    axis_points(p_lo, p_hi, ps);
  }
  double s_lo = kInf, s_hi = 0, e_lo = kInf, e_hi = 0;
  CylPieceBounds b;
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
  // Midpoint sample for the estimate (clamped into the certified range).
  if (b.sigma.upper > 0 || b.emission.upper > 0) {
    const Point m = point_at(grid, ray, 0.5 * (ta + tb));
    double s, e;
    field.sample(m.rho / grid.dr, (m.y - grid.y0) / grid.dy, m.p, s, e);
    ++b.evaluations;
    b.sigma.mean = std::clamp(s, b.sigma.lower, b.sigma.upper);
    b.emission.mean = std::clamp(e, b.emission.lower, b.emission.upper);
  }
  return b;
}

// ---- PCB bisection inside one piece ----

namespace {

// A piece split at `mid`, the halves integrated front first: the composite's intensity width is
// at most |I_f| + T̄_f·|I_b| + |T_f|·Ī_b (Ī_b >= I_b, an upper bound of the piece's intensity)
// and its transparency width T̄_f·|T_b| + T̄_b·|T_f| <= T̄_f·|T_b| + |T_f|. The front half asks
// for δ/2; the back half gets what the front left, (δ − max(|I_f| + |T_f|·Ī_b, |T_f|))/T̄_f, so
// the composite meets δ when both do (and a front that hides the back lets the back be coarse).
template <class Integrate>
Composite split_in_halves(Integrate&& integrate, double ta, double mid, double tb, double tolerance,
                          double intensity_upper) {
  Composite front = integrate(ta, mid, 0.5 * tolerance);
  const double used =
      next_up(width(front.intensity) + next_up(width(front.transparency) * intensity_upper));
  // The transparency width T̄_f·|T_b| + |T_f| must stay within δ too.
  double rest = next_down(tolerance - std::max(used, width(front.transparency)));
  if (!(rest > 0)) rest = 0.25 * tolerance;  // the front missed: best effort behind it
  double back_tolerance = front.transparency.upper > 0
                              ? next_down(rest / next_up(front.transparency.upper))
                              : std::numeric_limits<double>::max();
  if (!std::isfinite(back_tolerance)) back_tolerance = std::numeric_limits<double>::max();
  render::composite_behind(front, integrate(mid, tb, back_tolerance));
  return front;
}

struct PcbState {
  const CylField& field;
  const CylRayGeometry& ray;
  CylPieceScratch& scratch;
  long evaluations = 0;
  long pieces = 0;
};

constexpr long kMaxPcbPiecesPerCall = 1L << 16;

Composite pcb_bisect(PcbState& st, double ta, double tb, double tolerance) {
  const CylPieceBounds b = cyl_piece_bounds(st.field, st.ray, ta, tb, &st.scratch);
  st.evaluations += b.evaluations;
  ++st.pieces;
  if (b.sigma.upper == 0 && b.emission.upper == 0) return Composite{};  // exactly I = 0, T = 1
  Composite value = render::constant_bounds(b.sigma, b.emission, tb - ta);
  // No absorption anywhere on the piece: T = e^0 = 1 exactly.
  if (b.sigma.upper == 0) value.transparency = {1, 1, 1};
  const double mid = 0.5 * (ta + tb);
  if ((width(value.intensity) <= tolerance && width(value.transparency) <= tolerance) ||
      !(mid > ta && mid < tb) || st.pieces >= kMaxPcbPiecesPerCall)
    return value;
  return split_in_halves(
      [&](double from, double to, double tol) { return pcb_bisect(st, from, to, tol); }, ta, mid,
      tb, tolerance, value.intensity.upper);
}

render::SegmentResult as_result(const Composite& c, double tolerance, long evaluations) {
  render::SegmentResult r;
  r.intensity = c.intensity;
  r.transparency = c.transparency;
  r.intensity.estimate = std::clamp(r.intensity.estimate, r.intensity.lower, r.intensity.upper);
  r.transparency.estimate =
      std::clamp(r.transparency.estimate, r.transparency.lower, r.transparency.upper);
  r.met = width(r.intensity) <= tolerance && width(r.transparency) <= tolerance;
  r.evaluations = evaluations;
  return r;
}

}  // namespace

render::SegmentResult integrate_cyl_piece_pcb(const CylField& field, const CylRayGeometry& ray,
                                              double ta, double tb, double tolerance,
                                              CylPieceScratch* scratch) {
  ECHO4D_CHECK_MSG(std::isfinite(ta) && std::isfinite(tb) && ta <= tb,
                   "piece " << ta << ", " << tb);
  std::optional<CylPieceScratch> local;
  if (!scratch) scratch = &local.emplace();
  PcbState st{field, ray, *scratch};
  const Composite c = pcb_bisect(st, ta, tb, tolerance);
  return as_result(c, tolerance, st.evaluations);
}

// ---- Taylor models ----

namespace {

// f(h) ∈ Σ_n c[n] h^n + [−rem, rem] for every h ∈ [−1/2, 1/2] (the piece's centred variable).
struct Tm {
  std::array<Ball, 4> c{};
  double rem = 0;
};

// Upper bound of |Σ c_n h^n| over |h| <= 1/2, without the remainder.
double poly_magnitude(const std::array<Ball, 4>& c) {
  return up(c[0].magnitude() + 0.5 * c[1].magnitude() + 0.25 * c[2].magnitude() +
            0.125 * c[3].magnitude());
}

Tm tm_add(const Tm& a, const Tm& b) {
  Tm r;
  for (int n = 0; n < 4; ++n) r.c[n] = a.c[n] + b.c[n];
  r.rem = up(a.rem + b.rem);
  return r;
}

Tm tm_scale(const Tm& a, Ball k) {
  Tm r;
  for (int n = 0; n < 4; ++n) r.c[n] = a.c[n] * k;
  r.rem = up(a.rem * k.magnitude());
  return r;
}

// Product truncated to a cubic: the terms of degree 4..6 (|h|^n <= 2^-n) and the remainders'
// cross terms go into the remainder.
// b_degree: the degree of b's polynomial part (1 for the linear y model: half the products).
Tm tm_mul(const Tm& a, const Tm& b, int b_degree = 3) {
  std::array<Ball, 7> p{};
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j <= b_degree; ++j) p[i + j] = render::fused_add_mul(p[i + j], a.c[i], b.c[j]);
  Tm r;
  for (int n = 0; n < 4; ++n) r.c[n] = p[n];
  const double high =
      up(0x1p-4 * p[4].magnitude() + 0x1p-5 * p[5].magnitude() + 0x1p-6 * p[6].magnitude());
  const double ma = poly_magnitude(a.c), mb = poly_magnitude(b.c);
  r.rem = up(high + a.rem * mb + b.rem * ma + a.rem * b.rem);
  return r;
}

// Range enclosure of a Taylor model over |h| <= 1/2: [lo, hi]. A cubic whose derivative keeps
// its sign there (|c1| > |c2| + (3/4)|c3|) is monotone, so its range is between its end values;
// otherwise the crude bound c0 ± Σ|c_n| 2^-n.
void tm_range(const Tm& a, double& lo, double& hi) {
  const double slack =
      up(a.rem + a.c[0].rad + 0.5 * a.c[1].rad + 0.25 * a.c[2].rad + 0.125 * a.c[3].rad);
  const double c1 = std::fabs(a.c[1].mid), c2 = std::fabs(a.c[2].mid), c3 = std::fabs(a.c[3].mid);
  if (c1 > next_up(c2 + 0.75 * c3) * (1 + 4 * kU)) {
    auto at = [&](double h) {
      return ((a.c[3].mid * h + a.c[2].mid) * h + a.c[1].mid) * h + a.c[0].mid;
    };
    const double p0 = at(-0.5), p1 = at(0.5);
    // Horner in double: within 8u of Σ|c_n| 2^-n.
    const double rounding = 8 * kU * (std::fabs(a.c[0].mid) + 0.5 * c1 + 0.25 * c2 + 0.125 * c3);
    lo = next_down(std::min(p0, p1) - up(slack + rounding));
    hi = next_up(std::max(p0, p1) + up(slack + rounding));
    return;
  }
  const double spread = up(0.5 * c1 + 0.25 * c2 + 0.125 * c3 + slack);
  lo = next_down(a.c[0].mid - spread);
  hi = next_up(a.c[0].mid + spread);
}

// 1/b for a ball not containing 0.
Ball inverse(Ball b) {
  const double m = std::fabs(b.mid);
  const double gap = next_down(m - b.rad);
  const double q = 1 / b.mid;
  return {q, up(b.rad / next_down(next_down(gap * m)) * (1 + 4 * kU) + kU * std::fabs(q))};
}

// sqrt of a ball of positive numbers.
Ball ball_sqrt(Ball b) {
  const double r = std::sqrt(b.mid);
  const double root_lo = next_down(std::sqrt(next_down(b.mid - b.rad)));
  return {r, up(b.rad / root_lo * (1 + 4 * kU) + kU * r)};
}

// Taylor coefficients 0..3 at h = 0 of sqrt(q) and of ∫ K/q (without the constant term) where
// q(h) = q0 + q1 h + q2 h² (given as 1/q0 and r0 = sqrt(q0)). Recurrences: r² = q gives
// r_n = (q_n − Σ_{m=1}^{n−1} r_m r_{n−m})/(2 r_0); g = 1/q gives g_n = −(q1 g_{n−1} + q2
// g_{n−2})/q0; φ' = K g gives φ_n = K g_{n−1}/n.
void sqrt_atan_coefficients(Ball q1, Ball q2, Ball K, Ball inv_q0, Ball r0, std::array<Ball, 4>& r,
                            std::array<Ball, 4>& phi) {
  const Ball inv_2r0 = inv_q0 * r0 * 0.5;  // 1/(2 r0) = r0/(2 q0)
  r[0] = r0;
  r[1] = q1 * inv_2r0;
  r[2] = (q2 - r[1] * r[1]) * inv_2r0;
  r[3] = -(r[1] * r[2] * 2.0) * inv_2r0;
  std::array<Ball, 3> g;
  g[0] = inv_q0;
  g[1] = -(q1 * g[0]) * inv_q0;
  g[2] = -(q1 * g[1] + q2 * g[0]) * inv_q0;
  phi[0] = Ball(0.0);
  phi[1] = K * g[0];
  phi[2] = K * g[1] * 0.5;
  phi[3] = K * g[2] / 3.0;
}

// The Taylor models of the local cell coordinates u (radial), v (y), w (φ) along a piece, and the
// L (piece length) ball. `ok` false when the piece is too close to the axis for the expansion
// (q not certainly positive over the piece, or the centre's angle undetermined).
// Beyond this distance outside the cell (index units) the Lipschitz term would dominate: PCB.
constexpr double kMaxExcess = 0.25;

struct LocalModels {
  bool ok = false;
  Tm u, v, w;
  Ball length;
  double excess = 0;  // 1-norm distance of the models' range outside the cell (index units)
  bool on_axis = false;
};

LocalModels local_models(const grid::CylindricalGrid& grid, const CylRayGeometry& ray,
                         const CylCell& cell, double ta, double tb) {
  LocalModels m;
  const Ball tc = (Ball(ta) + Ball(tb)) * 0.5;
  const Ball L = Ball(tb) - Ball(ta);
  m.length = L;
  const Eigen::Vector3d& o = ray.origin;
  const Eigen::Vector3d& d = ray.direction;
  const Ball xc = render::fused_add_mul(Ball(o.x()), tc, d.x());
  const Ball yc = render::fused_add_mul(Ball(o.y()), tc, d.y());
  const Ball zc = render::fused_add_mul(Ball(o.z()), tc, d.z());
  const Ball lx = L * d.x(), ly = L * d.y(), lz = L * d.z();
  const Ball q0 = xc * xc + zc * zc;
  const Ball q1 = (xc * lx + zc * lz) * 2.0;
  const Ball q2 = lx * lx + lz * lz;
  const Ball K = xc * lz - zc * lx;
  if (o.x() == 0 && o.z() == 0 && d.x() == 0 && d.z() == 0) {
    // On the axis: ri = 0 exactly and φ undetermined, so w is only known to lie in [0, 1]; the
    // caller uses these models only where the cell's axis samples agree for k and k + 1 (then w
    // multiplies exact zeros).
    m.on_axis = true;
    m.u.c[0] = Ball(-static_cast<double>(cell[0]));
    m.w.c[0] = Ball(0.5);
    m.w.rem = 0.5;
    const double inv_dy = 1 / grid.dy;
    const Ball inv_dy_b(inv_dy, 2 * kU * inv_dy);
    m.v.c[0] = (yc - Ball(grid.y0)) * inv_dy_b - Ball(static_cast<double>(cell[1]));
    m.v.c[1] = ly * inv_dy_b;
    double lo, hi;
    tm_range(m.v, lo, hi);
    m.excess = up(std::max({0.0, -lo, hi - 1}) + static_cast<double>(cell[0]));
    m.ok = true;
    return m;
  }
  // A lower bound of q = ρ² over the piece (h ∈ [−1/2, 1/2]). q is convex (q2 >= 0), so
  // q >= q0 − |q1|/2 there; q >= D = min over all h = K²/q2 (Lagrange's identity
  // 4 q0 q2 − q1² = 4K²); and when the minimum h* = −q1/(2 q2) is outside the piece, q >= its
  // values at the ends.
  double q_min = next_down(q0.lo() - 0.5 * q1.magnitude());
  if (q2.mid > 4 * q2.rad) {
    const Ball inv_q2 = inverse(q2);
    q_min = std::max(q_min, (K * K * inv_q2).lo());
    const Ball h_star = -(q1 * inv_q2) * 0.5;
    if (h_star.lo() > 0.5 || h_star.hi() < -0.5) {
      const Ball ends[2] = {q0 - q1 * 0.5 + q2 * 0.25, q0 + q1 * 0.5 + q2 * 0.25};
      q_min = std::max(q_min, std::min(ends[0].lo(), ends[1].lo()));
    }
  }
  if (!(q_min > 0) || !(q0.mid > 4 * q0.rad)) return m;
  const double rho_min = next_down(std::sqrt(q_min));

  // Centre's angle: the ball (xc, zc) subtends at most asin(δ/ρ) <= (π/2)(δ/ρ) of angle.
  const double rho_c = std::hypot(xc.mid, zc.mid);
  const double delta = up(xc.rad + zc.rad);
  if (!(rho_c > 8 * delta)) return m;
  const double phi_c = std::atan2(zc.mid, xc.mid);
  // glibc atan2: within 1 ulp; 4u·(|φ| + 4) covers it with a margin.
  const Ball phi_center(
      phi_c, up(1.6 * delta / next_down(rho_c * (1 - 4 * kU)) + 4 * kU * (std::fabs(phi_c) + 4)));

  std::array<Ball, 4> rb, pb;
  sqrt_atan_coefficients(q1, q2, K, inverse(q0), ball_sqrt(q0), rb, pb);
  // Lagrange remainders |f_4(ξ)|·|h|⁴ <= |f_4(ξ)|/16 from closed forms. With q = A x² + D
  // (x = h − h*, A = q2, D = K²/A): ρ'''' = −3A²D(D − 4Ax²)/ρ⁷ and |D − 4Ax²| <= 4ρ², so
  // |ρ_4| <= A²D/(2ρ⁵) = A K²/(2ρ⁵). φ = atan(A x/K) + const and
  // |atan^(n)(y)| <= (n−1)!/(1 + y²)^{n/2} give |φ_4| <= A²/(4ρ⁴) (1 + y² = Aρ²/K²).
  const double A = q2.magnitude(), k_mag = K.magnitude();
  double rem_r = 0, rem_p = 0;
  if (k_mag > 0) {
    const double ratio = next_up(k_mag / rho_min);
    rem_r = next_up(next_up(A * next_up(ratio * ratio)) /
                    next_down(2 * next_down(rho_min * next_down(rho_min * rho_min))));
  }
  if (A > 0) {
    const double rho2 = next_down(rho_min * rho_min);
    rem_p = next_up(next_up(A * A) / next_down(4 * next_down(rho2 * rho2)));
    // Away from the closest approach a bound that vanishes with K (φ constant on a line through
    // the axis): 1/q = (1/(x − iβ) − 1/(x + iβ))/(2iβA), β² = D/A, and the mean value theorem
    // on z^{−4} between x ∓ iβ give |(1/q)_3| <= 4/(A|x|⁵), so |φ_4| <= |K|/(A|x|⁵)
    // = |K|·A^{3/2}/X⁵ with X² = A x² >= q_min − D.
    if (q2.mid > 4 * q2.rad) {
      const double d_hi = (K * K * inverse(q2)).hi();
      const double x2 = next_down(q_min - d_hi);
      if (x2 > 0) {
        const double X = next_down(std::sqrt(x2));
        const double a32 = next_up(A * next_up(std::sqrt(A)));
        const double x5 = next_down(next_down(x2 * x2) * X);
        rem_p = std::min(rem_p, next_up(next_up(k_mag * a32) / x5));
      }
    }
  }
  rem_r = up(rem_r * 0x1p-4);
  rem_p = up(rem_p * 0x1p-4);
  if (!std::isfinite(rem_r) || !std::isfinite(rem_p)) return m;

  // Index units: ri = ρ/dr − i; pk = (φ − φ0)·nphi/(2π) − k − (whole turns).
  const double inv_dr = 1 / grid.dr;
  const Ball inv_dr_b(inv_dr, 2 * kU * inv_dr);
  const double inv_dphi = grid.nphi / (2 * std::numbers::pi);
  const Ball inv_dphi_b(inv_dphi, 3 * kU * inv_dphi);
  for (int n = 0; n < 4; ++n) {
    m.u.c[n] = rb[n] * inv_dr_b;
    m.w.c[n] = (n == 0 ? phi_center - Ball(grid.phi0) : pb[n]) * inv_dphi_b;
  }
  m.u.c[0] = m.u.c[0] - Ball(static_cast<double>(cell[0]));
  m.u.rem = up(rem_r * inv_dr_b.magnitude());
  m.w.rem = up(rem_p * inv_dphi_b.magnitude());
  // Reduce w's constant term by whole turns to the cell's k (the nearest representative).
  const double turns = std::round((m.w.c[0].mid - cell[2] - 0.5) / grid.nphi);
  m.w.c[0] = m.w.c[0] - Ball(cell[2] + turns * grid.nphi);
  const double inv_dy = 1 / grid.dy;
  const Ball inv_dy_b(inv_dy, 2 * kU * inv_dy);
  m.v.c[0] = (yc - Ball(grid.y0)) * inv_dy_b - Ball(static_cast<double>(cell[1]));
  m.v.c[1] = ly * inv_dy_b;

  double excess = 0;
  for (const Tm* t : {&m.u, &m.v, &m.w}) {
    double lo, hi;
    tm_range(*t, lo, hi);
    excess += std::max({0.0, -lo, hi - 1});
  }
  m.excess = up(excess);
  m.ok = std::isfinite(m.excess);
  return m;
}

// Bernstein coefficients on s ∈ [0, 1] (h = s − 1/2) of L·f, as nominal doubles >= 0 with an
// absolute error per unit s; `extra` is an absolute error of f itself (per unit length).
void to_bernstein(const Tm& f, Ball length, double extra, std::array<double, 4>& nominal,
                  double& absolute_error) {
  // Monomials in s: a_m = Σ_{n>=m} c_n C(n, m) (−1/2)^{n−m} (exact doubles as factors).
  const auto& c = f.c;
  const Ball a0 = c[0] + c[1] * -0.5 + c[2] * 0.25 + c[3] * -0.125;
  const Ball a1 = c[1] + c[2] * -1.0 + c[3] * 0.75;
  const Ball a2 = c[2] + c[3] * -1.5;
  const Ball a3 = c[3];
  std::array<Ball, 4> b = {a0, a0 + a1 / 3.0, a0 + (a1 * 2.0 + a2) / 3.0, a0 + a1 + a2 + a3};
  double err = 0;
  double lowest = 0;
  for (int n = 0; n < 4; ++n) {
    const Ball v = b[n] * length;
    nominal[n] = v.mid;
    err = std::max(err, v.rad);
    lowest = std::min(lowest, v.mid);
  }
  err = up(err + (f.rem + extra) * length.magnitude());
  if (lowest < 0) {
    // Shift up so the nominal coefficients are >= 0: exact = nominal − c + α, so the error grows
    // by c and by the rounding of the shifted coefficients (u each, relative).
    const double shift = -lowest;
    double largest = 0;
    for (double& v : nominal) {
      v = std::max(0.0, v + shift);
      largest = std::max(largest, v);
    }
    err = up(err + shift + kU * largest);
  }
  absolute_error = std::max(err, render::SegmentPolynomials::kAbsoluteError);
}

CylCoordinateModel exported(const Tm& t) {
  CylCoordinateModel m;
  for (int n = 0; n < 4; ++n) {
    m.mid[n] = t.c[n].mid;
    m.rad[n] = t.c[n].rad;
  }
  m.remainder = t.rem;
  return m;
}

// The polynomial form of the piece (has_polynomials false when the models fail near the axis or
// the piece leaves the cell by more than rounding).
CylPieceModels build_models(const CylField& field, const CylRayGeometry& ray, const CylCell& cell,
                            double ta, double tb) {
  CylPieceModels out;
  const LocalModels m = local_models(field.grid(), ray, cell, ta, tb);
  out.ok = m.ok;
  if (!m.ok) return out;
  out.u = exported(m.u);
  out.v = exported(m.v);
  out.w = exported(m.w);
  out.excess = m.excess;
  if (m.excess > kMaxExcess) return out;
  render::SegmentPolynomials& seg = out.polynomials;
  const render::CellValues corners = field.cell_values(cell[0], cell[1], cell[2]);
  if (m.on_axis) {
    auto unified = [](const std::array<double, 8>& v) { return v[0] == v[4] && v[2] == v[6]; };
    if (cell[0] != 0 || !unified(corners.sigma) || !unified(corners.emission)) {
      out.ok = false;
      return out;
    }
  }
  // Products shared by both fields; f = Σ β_abc u^a v^b w^c with β from corner differences.
  // v is linear (its cubic and quadratic coefficients are exact zeros).
  const Tm uv = tm_mul(m.u, m.v, 1), uw = tm_mul(m.u, m.w), vw = tm_mul(m.w, m.v, 1);
  const Tm uvw = tm_mul(uv, m.w);
  auto field_model = [&](const std::array<double, 8>& v) {
    auto at = [&](int n) { return Ball(v[n]); };
    const Ball b0 = at(0);
    const Ball bu = at(1) - at(0), bv = at(2) - at(0), bw = at(4) - at(0);
    const Ball buv = (at(3) - at(2)) - (at(1) - at(0));
    const Ball buw = (at(5) - at(4)) - (at(1) - at(0));
    const Ball bvw = (at(6) - at(4)) - (at(2) - at(0));
    const Ball buvw = ((at(7) - at(6)) - (at(5) - at(4))) - ((at(3) - at(2)) - (at(1) - at(0)));
    Tm f = tm_add(tm_add(tm_scale(m.u, bu), tm_scale(m.v, bv)),
                  tm_add(tm_scale(m.w, bw), tm_scale(uv, buv)));
    f = tm_add(f, tm_add(tm_add(tm_scale(uw, buw), tm_scale(vw, bvw)), tm_scale(uvw, buvw)));
    f.c[0] = f.c[0] + b0;
    return f;
  };
  // Outside the cell the interpolant is within 2.01·max(field)·excess of the cell's extension.
  const Tm sigma = field_model(corners.sigma), emission = field_model(corners.emission);
  const double sigma_extra = m.excess > 0 ? up(2.01 * field.sigma_max() * m.excess) : 0.0;
  const double emission_extra = m.excess > 0 ? up(2.01 * field.emission_max() * m.excess) : 0.0;
  to_bernstein(sigma, m.length, sigma_extra, seg.absorption, seg.absorption_absolute_error);
  to_bernstein(emission, m.length, emission_extra, seg.emission, seg.emission_absolute_error);
  auto all_zero = [](const std::array<double, 8>& v) {
    return std::all_of(v.begin(), v.end(), [](double x) { return x == 0; });
  };
  seg.absorption_zero = all_zero(corners.sigma) && m.excess == 0;
  seg.emission_zero = all_zero(corners.emission) && m.excess == 0;
  if (seg.absorption_zero) {
    seg.absorption = {0, 0, 0, 0};
    seg.absorption_absolute_error = render::SegmentPolynomials::kAbsoluteError;
  }
  if (seg.emission_zero) {
    seg.emission = {0, 0, 0, 0};
    seg.emission_absolute_error = render::SegmentPolynomials::kAbsoluteError;
  }
  out.has_polynomials = true;
  return out;
}

// Upper bounds of a piece's I and T from its polynomial form: with Ê >= L·ε(s) and
// Ŝ <= L·σ(s) over s (the Bernstein coefficients bound their polynomial, the absolute errors the
// rest), I = ∫ L·ε e^{−τ} ds <= Ê·reach and T <= e^{−Ŝ}, reach = min(1, 1/Ŝ) >= ∫ e^{−Ŝs} ds.
struct PieceUpper {
  double reach = 1, intensity = 0, transparency = 1;
};

PieceUpper piece_upper_bounds(const render::SegmentPolynomials& seg) {
  double e_hi = 0, s_lo = kInf;
  for (double v : seg.emission) e_hi = std::max(e_hi, v);
  for (double v : seg.absorption) s_lo = std::min(s_lo, v);
  s_lo = std::max(0.0, next_down(s_lo - seg.absorption_absolute_error));
  PieceUpper u;
  if (s_lo > 1) u.reach = next_up(1 / s_lo);
  u.intensity = next_up(up(e_hi + seg.emission_absolute_error) * u.reach);
  u.transparency = std::min(1.0, render::exp(Interval(-s_lo)).hi());
  return u;
}

struct PieceState {
  const CylField& field;
  const CylRayGeometry& ray;
  const CylCell& cell;
  long evaluations = 0;
  long builds = 0;
  PcbState pcb;  // shared by all fallbacks of one piece, so the PCB budget is per call
};

// Bisection toward the axis halves the distance to the near-singularity per level: 40 levels
// take a piece of 1 mm to 1e-12 mm. The build budget stops pathological requests (a tolerance
// below what double precision allows everywhere) from bisecting exponentially.
constexpr int kMaxTaylorDepth = 40;
constexpr long kMaxBuilds = 2048;
constexpr long kMaxFallbackPcbPieces = 1024;

Composite integrate_recursive(PieceState& st, double ta, double tb, double tolerance, int depth) {
  const CylPieceModels p = build_models(st.field, st.ray, st.cell, ta, tb);
  ++st.evaluations;
  ++st.builds;
  double intensity_upper = next_up(st.field.emission_max() * next_up(tb - ta));
  const double mid = 0.5 * (ta + tb);
  const bool can_split = depth > 0 && mid > ta && mid < tb && st.builds < kMaxBuilds;
  if (p.has_polynomials) {
    const render::SegmentPolynomials& seg = p.polynomials;
    const PieceUpper bound = piece_upper_bounds(seg);
    intensity_upper = std::min(intensity_upper, bound.intensity);
    // The absolute errors widen I by about 2·α_ε·reach + 2·α_σ·I and T by 2·α_σ·T: worth
    // integrating only when that leaves the rule most of the tolerance.
    const double cost = seg.emission_absolute_error * bound.reach +
                        seg.absorption_absolute_error * (bound.intensity + bound.transparency);
    if (cost <= 0.125 * tolerance) {
      const render::SegmentResult r =
          render::integrate_polynomials(seg, render::Rule::automatic, tolerance);
      st.evaluations += r.evaluations;
      // Not met (the remainders' share of the width, or precision): the halves may do better.
      if (r.met || !can_split) return Composite{r.intensity, r.transparency};
    }
  }
  if (!can_split) return pcb_bisect(st.pcb, ta, tb, tolerance);
  return split_in_halves(
      [&](double a, double b, double tol) { return integrate_recursive(st, a, b, tol, depth - 1); },
      ta, mid, tb, tolerance, intensity_upper);
}

}  // namespace

CylPieceModels cyl_piece_models(const CylField& field, const CylRayGeometry& ray,
                                const CylCell& cell, double ta, double tb) {
  ECHO4D_CHECK_MSG(std::isfinite(ta) && std::isfinite(tb) && ta <= tb,
                   "piece " << ta << ", " << tb);
  return build_models(field, ray, cell, ta, tb);
}

render::SegmentResult integrate_cyl_piece(const CylField& field, const CylRayGeometry& ray,
                                          const CylCell& cell, double ta, double tb,
                                          double tolerance, CylPieceScratch* scratch) {
  ECHO4D_CHECK_MSG(std::isfinite(ta) && std::isfinite(tb) && ta <= tb,
                   "piece " << ta << ", " << tb);
  ECHO4D_CHECK_MSG(std::isfinite(tolerance) && tolerance > 0, "tolerance " << tolerance);
  if (!(tb > ta)) return as_result(Composite{}, tolerance, 0);
  std::optional<CylPieceScratch> local;
  if (!scratch) scratch = &local.emplace();
  PieceState st{field, ray, cell, 0, 0, PcbState{field, ray, *scratch}};
  st.pcb.pieces = kMaxPcbPiecesPerCall - kMaxFallbackPcbPieces;
  const Composite c = integrate_recursive(st, ta, tb, tolerance, kMaxTaylorDepth);
  return as_result(c, tolerance, st.evaluations + st.pcb.evaluations);
}

}  // namespace echo4d::recon
