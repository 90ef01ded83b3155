// Certified clipping of a ray to a grid's box and to a cut-away (render/clip_region.h), in
// grid coordinates: GridLine carries the ray with bounds of its conversion error, BoxClip the
// part inside with a bound of its ends' error (t_error). The rectilinear traversal
// (recon/rectilinear/rect_traversal.h) walks what clip_to_volume keeps; the cylindrical casters
// narrow their own clip of the cylinder with clip_to_region (the same analysis in the world frame).
// Why each bound holds is said at each function; GeometryAllowance turns t_error into a widening.
#pragma once

#include <Eigen/Core>
#include <array>

#include "recon/grid/rect_volume.h"
#include "render/camera.h"
#include "render/clip_region.h"

namespace echo4d::recon {

// The ray in grid coordinates, g(t) = g0 + t·dg, and per axis bounds of |g0 − g0*| and
// |dg − dg*| against the exact g0* = (origin − volume origin)/spacing and
// dg* = direction/(|direction|·spacing) (the Ray contract: t is world length along the unit
// direction, so a direction a few ulps off unit length counts as rounding too). Zero where the
// conversion is exact (checked by error-free transformations), so a ray that lies exactly in a
// grid plane is known to. Along an axis the ray does not move along (dg = 0 exactly, as then
// dg* = 0), whether the exact ray lies in the box's slab is decided exactly from the world
// values; if it does, g0 is clamped into the slab (towards g0*, so g0_error still holds), and if
// not, `outside` is set: the ray certainly misses.
struct GridLine {
  Eigen::Vector3d g0 = Eigen::Vector3d::Zero();
  Eigen::Vector3d dg = Eigen::Vector3d::Zero();
  Eigen::Vector3d g0_error = Eigen::Vector3d::Zero();
  Eigen::Vector3d dg_error = Eigen::Vector3d::Zero();
  bool outside = false;
};

// Requires a finite, non-zero direction (checked).
GridLine grid_line(const grid::RectVolume& volume, const render::Ray& ray);

// The part of the ray inside the volume's box: t in [t_enter, t_exit]. `t_error` bounds
// |computed − exact| of t_enter and of t_exit (a posteriori: how far the exact ray's point at the
// computed crossing is from the face, over its speed across the face); larger for rays nearly
// parallel to a face. A miss within rounding of a hit could pass through a sliver of length at
// most 2·t_error (0 when the miss is certain).
struct BoxClip {
  bool hit = false;
  double t_enter = 0;
  double t_exit = 0;
  double t_error = 0;
};

// Clips the ray (t >= 0) to the closed box of the volume. A ray that only touches the box
// (zero length inside) misses. Requires a finite, non-zero direction (checked).
BoxClip clip_to_volume(const grid::RectVolume& volume, const render::Ray& ray);
BoxClip clip_to_volume(const grid::RectVolume& volume, const GridLine& line);
// The part of the ray in the box that a cut-away keeps (render/clip_region.h), certified the
// same way: t_error bounds |computed − exact| of both ends against the exact kept sub-range.
//  - Crop box: per axis its faces are two more planes g = b of the slab test, b = fl((x − vo)/s)
//    in grid coordinates, whose conversion error |b − b*| is added to the crossing's reach (a
//    face at or outside the volume's face, decided exactly, is not used: a crop box holding the
//    volume gives bit for bit the unclipped clip). An axis the ray does not move along is kept
//    or missed by the exact comparison of the origin's coordinate with the faces.
//  - Plane n·x <= d: in grid coordinates f(t) = m·g(t) − c with m = n∘s, c = d − n·vo; the exact
//    f* is affine in t with slope n·u/|u|, whose sign is decided exactly (an error-free
//    expansion of n·u), so whether the plane bounds the entry or the exit is never in doubt. A
//    rigorous R(t) >= |f̃(t) − f*(t)| (the roundings of m, c, the evaluation, and GridLine's
//    errors) gives, at the computed crossing t_p, |t_p − t_p*| <= (|f̃(t_p)| + R(t_p)) / (a lower
//    bound of |n·u|/|u|), folded into the slab test's enter/exit brackets like any face. Before
//    that, f̃ ± R at the box's bracket ends decides the cases where the plane certainly does not
//    cut the box part (kept whole, no error added) or certainly removes it all (a certain miss:
//    I = 0, T = 1 exactly). A ray parallel to the plane (n·u = 0 exactly) is kept or removed
//    whole by the exact sign of n·o − d.
// So the certified casters integrate the computed kept range and the clip's slack (2·t_error)
// covers the uncertain slivers at either end with the a priori bound the box clip already has
// (GeometryAllowance: a sliver of length <= s adds at most ε̄·s and changes the attenuation of
// the rest by a factor within e^{±σ̄·s}). Requires a plane normal and offset finite with
// components at most 1e100 in magnitude, and finite crop coordinates (checked).
BoxClip clip_to_volume(const grid::RectVolume& volume, const GridLine& line, const render::Ray& ray,
                       const render::ClipRegion& region);
// The same narrowing in the world frame, for casters with their own certified clip of the
// volume (the cylindrical ones: CylClip has the same fields): `clip`'s ends are within
// clip.t_error of the exact ones; the result is the kept part with its t_error (the larger of the
// two analyses'). A miss is returned unchanged (its sliver bound still holds); an inactive region
// changes nothing.
BoxClip clip_to_region(const render::Ray& ray, const render::ClipRegion& region,
                       const BoxClip& clip);
// The same part without t_error (0) nor GridLine's error analysis, for uncertified casters (pc):
// the computed slab test alone, as cheap as it ever was (then render::clip_range for a region).
BoxClip clip_to_volume_uncertified(const grid::RectVolume& volume, const render::Ray& ray);
BoxClip clip_to_volume_uncertified(const grid::RectVolume& volume, const render::Ray& ray,
                                   const render::ClipRegion& region);

}  // namespace echo4d::recon
