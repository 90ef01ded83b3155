// Native ray casting of cylindrical (r, y, φ) volumes (issue 6, method 3; method notes §7):
// - `cylpc`, the thesis's baseline: even world steps along the ray, each step's midpoint converted
//   to (r, y, φ), σ and ε trilinear on the cylindrical axes, piecewise-constant integration
//   (ε/σ)(1 − e^{−σS}) composited front to back. Uncertified: an even step misses core cells.
// - `cylcp`, certified: the ray is cut at its cell crossings (recon/cyl_traversal.h), each piece
//   bounded by piecewise-constant bounds (render/constant_bounds.h) from the extreme values of
//   the interpolant over the piece's (r, y, φ) index box, and pieces bisected, the widest
//   contributions first, until the composited intensity interval is at most the tolerance wide.
//   Inside a cylindrical cell σ(t), ε(t) are not polynomials (r is the square root of a quadratic
//   in t, φ an arctangent), but the piece's exact points all lie in the box: r between the
//   endpoints' radii and the closest approach to the axis when it lies inside the piece, y
//   between the endpoints', φ on the arc between the endpoints' angles (a piece of a line not
//   through the axis sweeps less than π; a piece touching the axis takes the whole turn). The
//   trilinear interpolant is multilinear in each cell, so its extremes over a box are among its
//   values at the box's corners and where the box meets grid lines.
//
// Soundness with rounding: the box is widened by a bound on the rounding of the points, radii and
// angles; corner values are widened by a bound on the rounding of the trilinear evaluation;
// PCB and compositing use outward-rounded interval arithmetic; the uncertainty of the clip
// parameters (CylClip::t_error) widens the final interval. The estimate is the composited
// midpoint-rule value over the final pieces.
#pragma once

#include "recon/grid/cylindrical.h"
#include "recon/rect_raycast.h"
#include "render/camera.h"
#include "render/compositing.h"
#include "render/image.h"

namespace echo4d::recon {

// A cylindrical volume with fields `absorption` and `emission`, checked once (every sample finite
// and >= 0, else InputError naming the field and sample) and with the fields' largest values.
// The volume must outlive it.
class CylField {
 public:
  explicit CylField(const grid::CylindricalVolume& volume);
  const grid::CylindricalGrid& grid() const { return volume_->grid(); }
  // σ and ε at continuous index coordinates; r and y are clamped into the grid, φ wraps.
  void sample(double ri, double yj, double pk, double& sigma, double& emission) const;
  double sigma_max() const { return sigma_max_; }
  double emission_max() const { return emission_max_; }

 private:
  const grid::CylindricalVolume* volume_;
  const float* sigma_ = nullptr;
  const float* emission_ = nullptr;
  double sigma_max_ = 0, emission_max_ = 0;
};

struct CylCpOptions {
  double tolerance = 1e-3;     // absolute: width of the ray's intensity interval
  long max_pieces = 1L << 18;  // refinement budget per ray; beyond it the result is unmet
};

struct CylCpResult {
  render::Amended intensity;     // lower <= exact <= upper; estimate inside
  render::Amended transparency;  // of the whole ray through the volume
  bool met = false;              // intensity.upper - intensity.lower <= tolerance
  long segments = 0;             // traversal cell segments of the ray
  long pieces = 0;               // pieces after refinement (PCB applications in the final state)
  long box_evaluations = 0;      // interpolant evaluations for bounds, over all refinement
};

// Certified integral along one ray. Thread-safe (per-thread scratch memory, reused).
CylCpResult cast_cylcp(const CylField& field, const render::Ray& ray, const CylCpOptions& options);

// Uncertified piecewise-constant integral: steps of options.step from the entry point, the last
// one shortened to end exactly at the exit.
PcResult cast_cylpc(const CylField& field, const render::Ray& ray, const PcOptions& options);

// Whole images, OpenMP over rows (dynamic schedule); every pixel from its own ray, so the image
// does not depend on the thread count. Layers as render_cp / render_pc: cylcp `estimate`,
// `lower`, `upper`, `error` (bounds rounded outward to float); cylpc `estimate`, `transparency`.
render::Image render_cylcp(const CylField& field, const render::Camera& camera, int width,
                           int height, const CylCpOptions& options, RenderStats* stats = nullptr,
                           bool show_progress = false);
render::Image render_cylpc(const CylField& field, const render::Camera& camera, int width,
                           int height, const PcOptions& options, bool show_progress = false);

// The world box of the volume (for Camera::framing / parse).
Eigen::AlignedBox3d cylindrical_bounds(const grid::CylindricalGrid& grid);

}  // namespace echo4d::recon
