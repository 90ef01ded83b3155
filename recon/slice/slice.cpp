#include "recon/slice/slice.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include "render/util/error.h"

namespace echo4d::slice {

NamedPlane parse_named_plane(const std::string& name) {
  if (name == "axial") return NamedPlane::axial;
  if (name == "sagittal") return NamedPlane::sagittal;
  if (name == "coronal") return NamedPlane::coronal;
  throw InputError("unknown plane '" + name + "' (axial, sagittal, coronal, or a,b,c,d)");
}

Eigen::Vector3d default_centre(const grid::CylindricalGrid& g) {
  return {0.0, 0.5 * (g.y0 + g.y(g.ny - 1)), 0.0};
}

namespace {

void check_size(int width, int height) {
  if (width < 1 || height < 1 || width > 16384 || height > 16384)
    throw InputError("slice size " + std::to_string(width) + "x" + std::to_string(height) +
                     " must be between 1x1 and 16384x16384");
}

// Fits the rectangle [umin, umax] x [vmin, vmax] of the plane through `origin` spanned by u, v
// into W x H square pixels, centred.
SlicePlane fit(const Eigen::Vector3d& origin, const Eigen::Vector3d& u, const Eigen::Vector3d& v,
               double umin, double umax, double vmin, double vmax, int width, int height,
               double fallback_pixel_mm) {
  check_size(width, height);
  SlicePlane s;
  s.u = u;
  s.v = v;
  // Square pixels: the rectangle's longer side (relative to the image) fills the image.
  s.pixel_mm = std::max((umax - umin) / width, (vmax - vmin) / height);
  if (!(s.pixel_mm > 0)) s.pixel_mm = fallback_pixel_mm;
  const double cu = 0.5 * (umin + umax), cv = 0.5 * (vmin + vmax);
  s.corner = origin + (cu - 0.5 * width * s.pixel_mm) * u + (cv - 0.5 * height * s.pixel_mm) * v;
  return s;
}

// Frames the grid's bounding box [−R, R] x [y0, y1] x [−R, R] on the plane through `origin`
// spanned by u, v: its corners' projection.
SlicePlane frame(const grid::CylindricalGrid& g, const Eigen::Vector3d& origin,
                 const Eigen::Vector3d& u, const Eigen::Vector3d& v, int width, int height) {
  const double R = g.r(g.nr - 1), y0 = g.y0, y1 = g.y(g.ny - 1);
  double umin = std::numeric_limits<double>::infinity(), umax = -umin, vmin = umin, vmax = -umin;
  for (int c = 0; c < 8; ++c) {
    const Eigen::Vector3d p((c & 1) ? R : -R, (c & 2) ? y1 : y0, (c & 4) ? R : -R);
    const double pu = (p - origin).dot(u), pv = (p - origin).dot(v);
    umin = std::min(umin, pu), umax = std::max(umax, pu);
    vmin = std::min(vmin, pv), vmax = std::max(vmax, pv);
  }
  return fit(origin, u, v, umin, umax, vmin, vmax, width, height, std::max(g.dr, g.dy));
}

}  // namespace

SlicePlane frame_named(const grid::CylindricalGrid& g, NamedPlane plane,
                       const Eigen::Vector3d& centre, int width, int height) {
  const Eigen::Vector3d x = Eigen::Vector3d::UnitX(), y = Eigen::Vector3d::UnitY(),
                        z = Eigen::Vector3d::UnitZ();
  switch (plane) {
    case NamedPlane::axial:
      return frame(g, centre, x, z, width, height);
    case NamedPlane::sagittal:
      return frame(g, centre, x, y, width, height);
    case NamedPlane::coronal:
      return frame(g, centre, z, y, width, height);
  }
  throw InternalError("unknown plane");
}

SlicePlane frame_general(const grid::CylindricalGrid& g, const Eigen::Vector4d& abcd, int width,
                         int height) {
  const Eigen::Vector3d n_raw = abcd.head<3>();
  const double length = n_raw.norm();
  if (!(length > 0) || !std::isfinite(length) || !std::isfinite(abcd[3]))
    throw InputError("a plane a,b,c,d needs a finite, nonzero normal (a, b, c)");
  const Eigen::Vector3d n = n_raw / length;
  const double d = abcd[3] / length;
  // The plane's point nearest the grid's centre.
  const Eigen::Vector3d c = default_centre(g);
  const Eigen::Vector3d origin = c - (n.dot(c) - d) * n;
  // Rows along depth projected on the plane (across the axis when the plane is axial).
  Eigen::Vector3d v = Eigen::Vector3d::UnitY() - n.y() * n;
  if (v.norm() < 1e-6) v = Eigen::Vector3d::UnitZ() - n.z() * n;
  v.normalize();
  const Eigen::Vector3d u = v.cross(n).normalized();
  return frame(g, origin, u, v, width, height);
}

SlicePlane frame_acquired(const grid::CylindricalGrid& g, double angle_deg, int width, int height,
                          double* snapped_deg) {
  if (!std::isfinite(angle_deg)) throw InputError("the acquired slice's angle must be finite");
  // The sample k nearest to the angle, in φ modulo 180° (k or k + nphi/2 show the same plane).
  const double angle = angle_deg * std::numbers::pi / 180.0;
  int best = 0;
  double best_distance = std::numeric_limits<double>::infinity();
  for (int k = 0; k < g.nphi; ++k) {
    const double d = std::remainder(g.phi(k) - angle, std::numbers::pi);
    if (std::fabs(d) < best_distance) best_distance = std::fabs(d), best = k;
  }
  const double phi = g.phi(best);
  if (snapped_deg) *snapped_deg = phi * 180.0 / std::numbers::pi;
  const Eigen::Vector3d u(std::cos(phi), 0.0, std::sin(phi));
  // The scan plane's own extent: s in [−R, R] across the axis, the grid's depth range.
  const double R = g.r(g.nr - 1);
  return fit(Eigen::Vector3d(0.0, g.y0, 0.0), u, Eigen::Vector3d::UnitY(), -R, R, 0.0,
             g.y(g.ny - 1) - g.y0, width, height, std::max(g.dr, g.dy));
}

long SliceImage::no_data_pixels() const {
  return static_cast<long>(std::count(data.begin(), data.end(), std::uint8_t{0}));
}

SliceImage sample_slice(const grid::CylindricalVolume& volume, int field, const SlicePlane& plane,
                        int width, int height) {
  check_size(width, height);
  const grid::CylindricalGrid& g = volume.grid();
  SliceImage s;
  s.width = width;
  s.height = height;
  s.value.assign(static_cast<std::size_t>(width) * static_cast<std::size_t>(height), 0.0f);
  s.data.assign(s.value.size(), 0);
#pragma omp parallel for schedule(static)
  for (int py = 0; py < height; ++py)
    for (int px = 0; px < width; ++px) {
      const Eigen::Vector3d p = plane.corner + (px + 0.5) * plane.pixel_mm * plane.u +
                                (py + 0.5) * plane.pixel_mm * plane.v;
      const Eigen::Vector3d rpk = grid::cylindrical_from_cartesian(p);
      const Eigen::Vector3d index = g.to_index(rpk.x(), rpk.y(), rpk.z());
      if (!volume.covered(index.x(), index.y(), index.z())) continue;  // outside, or no data
      const std::size_t at = static_cast<std::size_t>(py) * static_cast<std::size_t>(width) +
                             static_cast<std::size_t>(px);
      s.value[at] = static_cast<float>(volume.sample(field, index.x(), index.y(), index.z()));
      s.data[at] = 1;
    }
  return s;
}

}  // namespace echo4d::slice
