// Exact traversal of the cells of a cylindrical (r, y, φ) grid by a straight ray: a cylindrical
// DDA (method notes §7, issue 6 method 3b). The volume is the solid cylinder r <= (nr−1)·dr,
// y0 <= y <= y0 + (ny−1)·dy; cell (i, j, k) is r_i <= r <= r_{i+1}, y_j <= y <= y_{j+1},
// φ_k <= φ <= φ_{k+1} (k periodic, 0..nphi−1).
//
// Along the ray p(t) = o + t·d (|d| = 1, t >= 0) three families of crossings occur, each in
// monotone order and generated one at a time (no sorting):
// - y planes: t increases by the constant dy/|d_y| from one to the next (as Snyder–Barr).
// - cylinders r = r_m: ρ(t)² = a t² + 2 b t + c (a = d_x² + d_z²) falls until the closest approach
//   t* = −b/a, then rises, so a cylinder is crossed at most twice, at t* ∓ sqrt((r_m² − ρ*²)/a):
//   inward r_{i}, r_{i−1}, … while ρ* < r_m, then outward r_{i+1}, ….
// - half-planes φ = φ_m: φ(t) is monotone along a line that misses the axis (dφ/dt has the sign
//   of L = o_x d_z − o_z d_x) and sweeps less than π, so the next half-plane in the direction of
//   rotation is the next crossing; the crossing t is that of the half-plane's full plane, which
//   the monotone sweep guarantees lies on the half-plane's own side (x cos φ_m + z sin φ_m > 0).
//   A line through the axis (L = 0) keeps φ constant on each side and jumps by π at t*.
// The three streams are merged incrementally; each segment between consecutive distinct crossing
// parameters is one cell, identified from the segment's midpoint (so rounding in the crossing
// parameters never produces a cell sequence inconsistent with the geometry, e.g. at the axis
// where all half-planes meet). Segments with t_exit <= t_enter are skipped.
// Special rays: along y (a = 0: r and φ constant, only y planes), on the axis (r = 0: k = 0, the
// axis samples are the same for every k), eye inside the volume (the ray starts at t = 0),
// tangent and grazing rays (a crossing pair that coincides or is absent), misses.
#pragma once

#include <array>
#include <type_traits>

#include "recon/grid/cylindrical.h"
#include "render/camera.h"
#include "render/clip_region.h"

namespace echo4d::recon {

// The part of the ray (t >= 0) inside the volume's solid cylinder. A ray that only touches the
// volume (zero length inside) misses. `t_error` bounds |computed − exact| of t_enter and t_exit
// (rounding of the quadratic and plane solutions; larger for rays nearly tangent to the outer
// cylinder), so certified integrators can account for it.
struct CylClip {
  bool hit = false;
  double t_enter = 0;
  double t_exit = 0;
  double t_error = 0;
};

// Requires a finite, non-zero direction (checked) and a grid with nr >= 2 and ny >= 2 (smaller
// grids have no cells: every ray misses).
CylClip clip_to_cylinder(const grid::CylindricalGrid& grid, const render::Ray& ray);
// The part of that a cut-away keeps (render/clip_region.h), certified: the cylinder's clip
// narrowed by recon::clip_to_region (recon/rectilinear/rect_traversal.h), whose t_error covers
// both the cylinder's and the crop faces' and plane's rounding. An inactive region gives
// clip_to_cylinder's clip unchanged.
CylClip clip_to_cylinder(const grid::CylindricalGrid& grid, const render::Ray& ray,
                         const render::ClipRegion& region);

struct CylSegment {
  std::array<int, 3> cell{0, 0, 0};  // (i, j, k): i in [0, nr−2], j in [0, ny−2], k in [0, nphi)
  double t_enter = 0;
  double t_exit = 0;
  double length() const { return t_exit - t_enter; }
};

// The cell (i, j, k) containing continuous index coordinates (ri, yj, pk), clamped into the cell
// ranges (the last plane belongs to the cell below it); pk is reduced modulo nphi.
std::array<int, 3> cyl_cell_of_index(const grid::CylindricalGrid& grid, double ri, double yj,
                                     double pk);

// Iterator form: CylTraversal walk(grid, ray); CylSegment s; while (walk.next(s)) { ... }
// Holds no heap memory.
class CylTraversal {
 public:
  CylTraversal(const grid::CylindricalGrid& grid, const render::Ray& ray);
  // Walks only the part a cut-away keeps (clip_to_cylinder with the region).
  CylTraversal(const grid::CylindricalGrid& grid, const render::Ray& ray,
               const render::ClipRegion& region);

  bool hit() const { return clip_.hit; }
  const CylClip& clip() const { return clip_; }
  // Fills the next non-empty segment; false when the ray has left the volume.
  bool next(CylSegment& segment);

 private:
  double next_y_crossing();
  double next_r_crossing();
  double next_phi_crossing();
  std::array<int, 3> cell_at(double t) const;

  const grid::CylindricalGrid* grid_;
  render::Ray ray_;
  CylClip clip_;
  bool done_ = true;
  double t_ = 0;  // start of the next segment
  // y planes: the next plane index and its step (+1, −1, 0).
  int y_plane_ = 0, y_step_ = 0;
  double t_y_ = 0;
  // Cylinders: a, t* and ρ*² of ρ(t)² = a (t − t*)² + ρ*²; the next cylinder index and whether
  // it is met on the inward (before t*) or outward branch.
  double a_ = 0, t_star_ = 0, rho_star_sq_ = 0;
  int r_next_ = 0;
  bool inward_ = false;
  double t_r_ = 0;
  // Half-planes: direction of rotation (+1, −1, 0 for a line through or along the axis), the
  // next half-plane index (unreduced) and how many remain before the ray's sweep ends.
  int phi_step_ = 0;
  long phi_next_ = 0, phi_remaining_ = 0;
  double t_phi_ = 0;
  double t_axis_ = 0;  // L = 0: the jump of φ by π at t* (inf if none)
};

// Callback form: consume(const CylSegment&) front to back; a consumer returning bool stops the
// traversal with false. Returns the number of segments visited.
template <class Consumer>
long traverse_cylindrical(const grid::CylindricalGrid& grid, const render::Ray& ray,
                          Consumer&& consume) {
  CylTraversal walk(grid, ray);
  CylSegment segment;
  long count = 0;
  while (walk.next(segment)) {
    ++count;
    if constexpr (std::is_same_v<std::invoke_result_t<Consumer&, const CylSegment&>, bool>) {
      if (!consume(static_cast<const CylSegment&>(segment))) break;
    } else {
      consume(static_cast<const CylSegment&>(segment));
    }
  }
  return count;
}

}  // namespace echo4d::recon
