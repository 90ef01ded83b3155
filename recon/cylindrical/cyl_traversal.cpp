#include "recon/cylindrical/cyl_traversal.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "recon/grid/ray_clip.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kUlp = std::numeric_limits<double>::epsilon();  // 2u

struct Span {
  double lo = -kInf, hi = kInf;
  double error = 0;  // bound of the rounding of lo and hi
  bool empty = false;
};

// The t range inside the slab y_lo <= y <= y_hi.
Span y_slab(double y_lo, double y_hi, double oy, double dy) {
  Span s;
  if (dy == 0) {
    s.empty = !(oy >= y_lo && oy <= y_hi);
    return s;
  }
  const double t1 = (y_lo - oy) / dy, t2 = (y_hi - oy) / dy;
  s.lo = std::min(t1, t2);
  s.hi = std::max(t1, t2);
  // Each t is one subtraction and one division: relative rounding of the numerator's operands
  // and of the quotient, with a factor 2 of margin.
  s.error = 4 * kUlp *
            ((std::fabs(y_lo) + std::fabs(y_hi) + std::fabs(oy)) / std::fabs(dy) +
             std::max(std::fabs(t1), std::fabs(t2)));
  return s;
}

// The t range inside the solid cylinder x² + z² <= R²: roots of a t² + 2 b t + (c − R²).
// `error` also bounds the parameter shift when the discriminant is within rounding of 0.
Span solid_cylinder(double radius, double ox, double oz, double dx, double dz) {
  Span s;
  const double a = dx * dx + dz * dz;
  const double c = ox * ox + oz * oz;
  const double r2 = radius * radius;
  if (a == 0) {
    s.empty = !(c <= r2);
    return s;
  }
  const double b = ox * dx + oz * dz;
  const double big_b = std::fabs(ox * dx) + std::fabs(oz * dz);
  const double disc = b * b - a * (c - r2);
  // |computed − exact| of the discriminant (each product and sum rounds; b, c and R² carry
  // their own rounding), with margin.
  const double disc_error = 8 * kUlp * (big_b * big_b + a * c + a * r2);
  if (disc < -disc_error) {
    s.empty = true;
    return s;
  }
  const double sq = std::sqrt(std::max(disc, 0.0));
  double t1, t2;
  const double q = -(b + std::copysign(sq, b));
  if (q == 0) {
    t1 = t2 = 0;
  } else {
    t1 = q / a;
    t2 = (c - r2) / q;
  }
  s.lo = std::min(t1, t2);
  s.hi = std::max(t1, t2);
  const double cancellation = q == 0 ? kInf : 4 * kUlp * (c + r2) / std::fabs(q);
  // |sqrt(D̂) − sqrt(D)| = |D̂ − D| / (sqrt(D̂) + sqrt(D)) <= min(sqrt(e), e / sqrt(D̂)).
  const double root_error =
      sq > 0 ? std::min(std::sqrt(disc_error), disc_error / sq) : std::sqrt(disc_error);
  s.error = 2 * ((root_error + 4 * kUlp * (big_b + sq)) / a + cancellation +
                 4 * kUlp * (std::fabs(t1) + std::fabs(t2)));
  // A discriminant within rounding of 0 may be exactly negative: no sure interior.
  if (disc <= disc_error) s.empty = true;
  return s;
}

double index_of_phi(const grid::CylindricalGrid& g, double x, double z) {
  return g.to_index(0, g.y0, std::atan2(z, x)).z();  // to_index reduces φ into [0, nphi)
}

}  // namespace

CylClip clip_to_cylinder(const grid::CylindricalGrid& grid, const render::Ray& ray) {
  const Eigen::Vector3d& o = ray.origin;
  const Eigen::Vector3d& d = ray.direction;
  ECHO4D_CHECK_MSG(d.allFinite() && d.squaredNorm() > 0 && o.allFinite(),
                   "ray with origin " << o.transpose() << " direction " << d.transpose());
  CylClip clip;
  if (grid.nr < 2 || grid.ny < 2) return clip;
  const double radius = grid.r(grid.nr - 1);
  const Span y = y_slab(grid.y(0), grid.y(grid.ny - 1), o.y(), d.y());
  const Span c = solid_cylinder(radius, o.x(), o.z(), d.x(), d.z());
  const double error = std::max(y.error, c.error);
  const double t_enter = std::max({0.0, y.lo, c.lo});
  const double t_exit = std::min(y.hi, c.hi);
  clip.t_error = error;
  if (y.empty || c.empty || !(t_exit > t_enter)) {
    // A miss within rounding of a hit could still pass through a sliver of length at most
    // about 2·error; say so through t_error (0 when the miss is certain).
    const bool certain = (y.empty && y.error == 0) || (c.empty && c.error == 0 && c.lo == -kInf) ||
                         (std::isfinite(t_exit) && t_exit + 2 * error < t_enter);
    clip.t_error = certain ? 0 : (std::isfinite(error) ? error : kInf);
    return clip;
  }
  clip.hit = true;
  clip.t_enter = t_enter;
  clip.t_exit = t_exit;
  return clip;
}

std::array<int, 3> cyl_cell_of_index(const grid::CylindricalGrid& g, double ri, double yj,
                                     double pk) {
  auto clamp_cell = [](double x, int cells) {
    if (!(x > 0)) return 0;  // also NaN
    const double f = std::floor(x);
    return f >= cells - 1 ? cells - 1 : static_cast<int>(f);
  };
  const int i = clamp_cell(ri, g.nr - 1), j = clamp_cell(yj, g.ny - 1);
  double p = std::fmod(pk, static_cast<double>(g.nphi));
  if (p < 0) p += g.nphi;
  int k = static_cast<int>(std::floor(p));
  if (k >= g.nphi) k = g.nphi - 1;
  if (k < 0) k = 0;
  return {i, j, k};
}

CylClip clip_to_cylinder(const grid::CylindricalGrid& grid, const render::Ray& ray,
                         const render::ClipRegion& region) {
  const CylClip clip = clip_to_cylinder(grid, ray);
  if (!region.active()) return clip;
  const BoxClip kept =
      clip_to_region(ray, region, BoxClip{clip.hit, clip.t_enter, clip.t_exit, clip.t_error});
  return CylClip{kept.hit, kept.t_enter, kept.t_exit, kept.t_error};
}

CylTraversal::CylTraversal(const grid::CylindricalGrid& grid, const render::Ray& ray)
    : CylTraversal(grid, ray, render::ClipRegion{}) {}

CylTraversal::CylTraversal(const grid::CylindricalGrid& grid, const render::Ray& ray,
                           const render::ClipRegion& region)
    : grid_(&grid), ray_(ray), clip_(clip_to_cylinder(grid, ray, region)) {
  t_y_ = t_r_ = t_phi_ = t_axis_ = kInf;
  if (!clip_.hit) return;
  done_ = false;
  t_ = clip_.t_enter;
  const Eigen::Vector3d& o = ray.origin;
  const Eigen::Vector3d& d = ray.direction;
  const Eigen::Vector3d start = o + t_ * d, end = o + clip_.t_exit * d;

  // y planes.
  if (d.y() != 0) {
    const double yj = (start.y() - grid.y0) / grid.dy;
    y_step_ = d.y() > 0 ? 1 : -1;
    y_plane_ =
        y_step_ > 0 ? static_cast<int>(std::floor(yj)) + 1 : static_cast<int>(std::ceil(yj)) - 1;
    t_y_ = next_y_crossing();
  }

  a_ = d.x() * d.x() + d.z() * d.z();
  if (a_ == 0) return;  // along the axis direction: r and φ constant
  const double b = o.x() * d.x() + o.z() * d.z();
  t_star_ = -b / a_;
  const double qx = o.x() + t_star_ * d.x(), qz = o.z() + t_star_ * d.z();
  rho_star_sq_ = qx * qx + qz * qz;

  // Cylinders.
  const double ri = std::hypot(start.x(), start.z()) / grid.dr;
  inward_ = t_ < t_star_;
  r_next_ = inward_ ? static_cast<int>(std::ceil(ri)) - 1 : static_cast<int>(std::floor(ri)) + 1;
  t_r_ = next_r_crossing();

  // Half-planes.
  const double angular = o.x() * d.z() - o.z() * d.x();  // L: dφ/dt = L / ρ²
  if (angular == 0) {
    if (t_star_ > clip_.t_enter && t_star_ < clip_.t_exit) t_axis_ = t_star_;
    return;
  }
  phi_step_ = angular > 0 ? 1 : -1;
  const double p_start = index_of_phi(grid, start.x(), start.z());
  const double p_end = index_of_phi(grid, end.x(), end.z());
  const double n = grid.nphi;
  // The sweep in the direction of rotation; a line sweeps less than half a turn, so a reduced
  // sweep above 3/4 of a turn is rounding around a sweep of 0.
  double sweep = std::fmod(phi_step_ > 0 ? p_end - p_start : p_start - p_end, n);
  if (sweep < 0) sweep += n;
  if (sweep > 0.75 * n) sweep = 0;
  if (phi_step_ > 0) {
    phi_next_ = static_cast<long>(std::floor(p_start)) + 1;
    phi_remaining_ = static_cast<long>(std::floor(p_start + sweep)) - (phi_next_ - 1);
  } else {
    phi_next_ = static_cast<long>(std::ceil(p_start)) - 1;
    phi_remaining_ = (phi_next_ + 1) - static_cast<long>(std::ceil(p_start - sweep));
  }
  t_phi_ = next_phi_crossing();
}

double CylTraversal::next_y_crossing() {
  if (y_plane_ < 0 || y_plane_ > grid_->ny - 1) return kInf;
  const double t = (grid_->y(y_plane_) - ray_.origin.y()) / ray_.direction.y();
  return std::max(t, t_);
}

double CylTraversal::next_r_crossing() {
  // Inward: cylinder r_next_ is met before t* only if the closest approach is inside it.
  if (inward_) {
    const double rm = r_next_ * grid_->dr;
    if (r_next_ >= 1 && rm * rm > rho_star_sq_) {
      const double rho_star = std::sqrt(rho_star_sq_);
      return std::max(t_, t_star_ - std::sqrt((rm - rho_star) * (rm + rho_star) / a_));
    }
    // The ray turns around inside the cell outside r_next_: the next crossing is outward.
    inward_ = false;
    r_next_ += 1;
  }
  if (r_next_ > grid_->nr - 1) return kInf;
  const double rm = r_next_ * grid_->dr;
  const double rho_star = std::sqrt(rho_star_sq_);
  const double offset = rm > rho_star ? std::sqrt((rm - rho_star) * (rm + rho_star) / a_) : 0.0;
  return std::max(t_, t_star_ + offset);
}

double CylTraversal::next_phi_crossing() {
  if (phi_remaining_ <= 0) return kInf;
  const double phi = grid_->phi(0) + static_cast<double>(phi_next_) * grid_->dphi();
  const double s = std::sin(phi), c = std::cos(phi);
  const Eigen::Vector3d& o = ray_.origin;
  const Eigen::Vector3d& d = ray_.direction;
  // The plane through the axis containing the half-plane: −sin φ·x + cos φ·z = 0.
  const double denominator = d.z() * c - d.x() * s;
  const double t = (o.x() * s - o.z() * c) / denominator;
  if (!std::isfinite(t)) return t_;  // cannot happen for a sweep that reaches the plane
  return std::max(t, t_);
}

std::array<int, 3> CylTraversal::cell_at(double t) const {
  const Eigen::Vector3d p = ray_.origin + t * ray_.direction;
  const Eigen::Vector3d cyl = grid::cylindrical_from_cartesian(p);
  const Eigen::Vector3d index = grid_->to_index(cyl.x(), cyl.y(), cyl.z());
  return cyl_cell_of_index(*grid_, index.x(), index.y(), index.z());
}

bool CylTraversal::next(CylSegment& segment) {
  while (!done_) {
    const double t_next = std::max(t_, std::min({t_y_, t_r_, t_phi_, t_axis_, clip_.t_exit}));
    // Advance every stream whose crossing is at or before t_next (ties and rounding).
    while (t_y_ <= t_next) {
      y_plane_ += y_step_;
      t_y_ = next_y_crossing();
    }
    while (t_r_ <= t_next) {
      if (inward_)
        --r_next_;
      else
        ++r_next_;
      t_r_ = next_r_crossing();
    }
    while (t_phi_ <= t_next) {
      phi_next_ += phi_step_;
      --phi_remaining_;
      t_phi_ = next_phi_crossing();
    }
    if (t_axis_ <= t_next) t_axis_ = kInf;
    if (t_next >= clip_.t_exit) done_ = true;
    if (t_next > t_) {
      segment.t_enter = t_;
      segment.t_exit = t_next;
      segment.cell = cell_at(0.5 * (t_ + t_next));
      t_ = t_next;
      return true;
    }
  }
  return false;
}

}  // namespace echo4d::recon
