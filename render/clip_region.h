// Cut-away (issue 16): the part of the volume a render keeps, an optional axis-aligned crop box
// and an optional clip plane, both in the volume's world frame (mm). A point x is kept when it is
// in the (closed) crop box and n·x <= d. Box ∩ half-space is convex, so the kept part of a ray is
// one parameter interval: every caster narrows its ray's [t_enter, t_exit] to it and integrates
// only there (the model outside the kept region is σ = ε = 0).
//
// Certified casters decide the narrowing rigorously (recon/rectilinear/rect_traversal.h,
// clip_to_volume: the crop faces are more box faces, the plane one more face, each with a bound
// of its crossing's rounding that the clip's t_error carries into the geometry allowance);
// uncertified ones use clip_range below.
#pragma once

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <optional>

#include "render/camera.h"

namespace echo4d::render {

// Keeps n·x <= d. The normal need not be unit length; it must be finite and non-zero, d finite.
struct ClipPlane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  double offset = 0;  // d
};

struct ClipRegion {
  // Closed box, min <= max per axis (an empty Eigen box, min > max, keeps nothing).
  std::optional<Eigen::AlignedBox3d> crop;
  std::optional<ClipPlane> plane;
  bool active() const { return crop.has_value() || plane.has_value(); }
};

// The plane facing the camera `depth` in front of its eye (along forward): keeps what lies at or
// beyond it, removing the near part of the volume — the window's "clip to the view plane" and the
// comparison's open-apex cut-away (app/pipeline/compare.h).
inline ClipPlane view_plane(const Camera& camera, double depth) {
  const Eigen::Vector3d n = -camera.forward();
  return ClipPlane{n, n.dot(camera.eye()) - depth};
}

// Whether the point x is kept (in the closed crop box and n·x <= d), in plain floating point:
// the splatting's test of a sample's centre.
inline bool keeps(const ClipRegion& region, const Eigen::Vector3d& x) {
  if (region.crop && !region.crop->contains(x)) return false;
  return !region.plane || region.plane->normal.dot(x) <= region.plane->offset;
}

// Narrows [t0, t1] (parameters of origin + t·direction, direction of unit length) to the kept
// part, in plain floating point (uncertified casters). Returns false when nothing is kept (t0, t1
// then undefined). A ray parallel to the plane (n·direction == 0) is kept whole or removed whole
// by the sign of n·origin − d.
inline bool clip_range(const ClipRegion& region, const Ray& ray, double& t0, double& t1) {
  if (region.crop) {
    const Eigen::AlignedBox3d& box = *region.crop;
    for (int a = 0; a < 3; ++a) {
      const double o = ray.origin[a], d = ray.direction[a];
      const double lo = box.min()[a], hi = box.max()[a];
      if (!(lo <= hi)) return false;
      if (d == 0) {
        if (o < lo || o > hi) return false;
        continue;
      }
      double a0 = (lo - o) / d, a1 = (hi - o) / d;
      if (a0 > a1) std::swap(a0, a1);
      t0 = std::max(t0, a0);
      t1 = std::min(t1, a1);
    }
  }
  if (region.plane) {
    const double speed = region.plane->normal.dot(ray.direction);
    const double side = region.plane->normal.dot(ray.origin) - region.plane->offset;
    if (speed == 0) {
      if (side > 0) return false;
    } else {
      const double t = -side / speed;
      if (speed > 0) {
        t1 = std::min(t1, t);
      } else {
        t0 = std::max(t0, t);
      }
    }
  }
  return t0 < t1;
}

}  // namespace echo4d::render
