#include "recon/rect_traversal.h"

#include <algorithm>
#include <cmath>

#include "render/util/error.h"

namespace echo4d::recon {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();

Eigen::Vector3d grid_direction(const grid::RectVolume& volume, const render::Ray& ray) {
  return (ray.direction.array() / volume.spacing().array()).matrix();
}

}  // namespace

BoxClip clip_to_volume(const grid::RectVolume& volume, const render::Ray& ray) {
  ECHO4D_CHECK_MSG(
      ray.origin.allFinite() && ray.direction.allFinite() && ray.direction.squaredNorm() > 0,
      "ray origin " << ray.origin.transpose() << " direction " << ray.direction.transpose());
  // In grid coordinates the box is [0, n-1] per axis: the slab test, divisions allowed here
  // (once per ray), never by a zero component.
  const Eigen::Vector3d g0 = volume.to_grid(ray.origin);
  const Eigen::Vector3d dg = grid_direction(volume, ray);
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
  return {true, t_enter, t_exit};
}

RectTraversal::RectTraversal(const grid::RectVolume& volume, const render::Ray& ray)
    : clip_(clip_to_volume(volume, ray)) {
  if (!clip_.hit) return;
  done_ = false;
  t_ = clip_.t_enter;
  grid_origin_ = volume.to_grid(ray.origin);
  grid_direction_ = grid_direction(volume, ray);
  const Eigen::Vector3d entry = grid_origin_ + t_ * grid_direction_;
  const auto cells = volume.cells();
  for (int a = 0; a < 3; ++a) {
    const double d = grid_direction_[a];
    last_cell_[a] = cells[a] - 1;
    // The cell the ray goes into: on a plane, the side it moves towards (upper side if it
    // moves along the plane).
    const double c = d < 0 ? std::ceil(entry[a]) - 1 : std::floor(entry[a]);
    cell_[a] = static_cast<int>(std::clamp(c, 0.0, static_cast<double>(last_cell_[a])));
    if (d > 0) {
      step_[a] = 1;
      t_delta_[a] = 1 / d;
      t_next_[a] = (cell_[a] + 1 - grid_origin_[a]) / d;
    } else if (d < 0) {
      step_[a] = -1;
      t_delta_[a] = -1 / d;
      t_next_[a] = (cell_[a] - grid_origin_[a]) / d;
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
      to[a] = std::clamp(grid_origin_[a] + t_end * grid_direction_[a] - cell_[a], 0.0, 1.0);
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
        t_ = std::max(t_, t_end);
      }
    }
    if (non_empty) return true;
  }
  return false;
}

}  // namespace echo4d::recon
