// Snyder–Barr incremental traversal of a ray through the cells of a rectilinear volume (method
// notes §4): the ray is clipped to the volume's box once, then each step moves to the neighbour
// across the nearest of the three next grid planes. Per axis the state is the parameter of the
// next crossing and the (constant) parameter increment between crossings; the loop only
// compares and adds: no divisions.
//
// Conventions (they make every ray's cell sequence unique and the integral independent of ties):
// - The ray is origin + t·direction, direction of unit world length, t >= 0; t is world length.
// - A direction component that is exactly zero never crosses a plane along that axis (its next
//   crossing is +inf; nothing is divided by it).
// - A ray lying exactly in a grid plane (zero component, coordinate on an integer plane) is
//   assigned the cell on the plane's upper side, except on the volume's last plane, where it is
//   the cell below. Both neighbours give the same integral (σ and ε are continuous).
// - When two or three planes are crossed at the same t (through an edge or a corner), the
//   crossings are taken in axis order x, y, z; the zero-length segments in between are skipped.
// - Segments shorter than rounding (t_exit <= t_enter) are skipped.
//
// Entry and exit points are in the cell's own coordinates [0,1]^3. On the crossed face the
// coordinate is exactly 0 or 1, and each segment starts exactly where the previous one ended, so
// the segments form one continuous path (in world space) whatever the rounding of the others.
#pragma once

#include <Eigen/Core>
#include <array>
#include <limits>
#include <type_traits>

#include "recon/grid/rect_volume.h"
#include "render/camera.h"

namespace echo4d::recon {

// The part of the ray inside the volume's box: t in [t_enter, t_exit].
struct BoxClip {
  bool hit = false;
  double t_enter = 0;
  double t_exit = 0;
};

// Clips the ray (t >= 0) to the closed box of the volume. A ray that only touches the box
// (zero length inside) misses. Requires a finite, non-zero direction (checked).
BoxClip clip_to_volume(const grid::RectVolume& volume, const render::Ray& ray);

struct CellSegment {
  std::array<int, 3> cell{0, 0, 0};
  double t_enter = 0;
  double t_exit = 0;
  Eigen::Vector3d from = Eigen::Vector3d::Zero();  // cell coordinates at t_enter
  Eigen::Vector3d to = Eigen::Vector3d::Zero();    // cell coordinates at t_exit
  double length() const { return t_exit - t_enter; }
};

// Iterator form, for consumers that pause a ray (slab queues) or stop early:
//   RectTraversal walk(volume, ray);
//   CellSegment s;
//   while (walk.next(s)) { ... }
// Holds no heap memory.
class RectTraversal {
 public:
  RectTraversal(const grid::RectVolume& volume, const render::Ray& ray);

  bool hit() const { return clip_.hit; }
  const BoxClip& clip() const { return clip_; }
  // Fills the next non-empty segment; false when the ray has left the volume.
  bool next(CellSegment& segment);

 private:
  BoxClip clip_;
  bool done_ = true;
  double t_ = 0;                    // where the next segment starts
  std::array<int, 3> cell_{};       // current cell
  std::array<int, 3> step_{};       // +1, -1 or 0 per axis
  std::array<int, 3> last_cell_{};  // cells()-1 per axis
  Eigen::Vector3d t_next_;          // t of the next plane crossing per axis (+inf if none)
  Eigen::Vector3d t_delta_;         // t between successive crossings per axis (+inf if none)
  Eigen::Vector3d grid_origin_;     // ray origin in grid coordinates
  Eigen::Vector3d grid_direction_;  // d(grid coordinates)/dt
  Eigen::Vector3d from_;            // entry point of the current cell (cell coordinates)
};

// Callback form: consume(const CellSegment&) for each segment, front to back. If the consumer
// returns bool, returning false stops the traversal. Returns the number of segments visited.
template <class Consumer>
long traverse(const grid::RectVolume& volume, const render::Ray& ray, Consumer&& consume) {
  RectTraversal walk(volume, ray);
  CellSegment segment;
  long count = 0;
  while (walk.next(segment)) {
    ++count;
    if constexpr (std::is_same_v<std::invoke_result_t<Consumer&, const CellSegment&>, bool>) {
      if (!consume(static_cast<const CellSegment&>(segment))) break;
    } else {
      consume(static_cast<const CellSegment&>(segment));
    }
  }
  return count;
}

}  // namespace echo4d::recon
