// Native ray casting of cylindrical (r, y, φ) volumes (issue 6, method 3; method notes §7):
// - `cylpc`, the thesis's baseline: even world steps along the ray, each step's midpoint converted
//   to (r, y, φ), σ and ε trilinear on the cylindrical axes, piecewise-constant integration
//   (ε/σ)(1 − e^{−σS}) composited front to back. Uncertified: an even step misses core cells.
//   Empty space is skipped exactly (the steps whose midpoints lie in coarse cells that are clear
//   in the sense of CylField::clear are never sampled; same result bit for bit), and an optional
//   early ray termination (render::PcOptions::cutoff, render/pc_march.h) trades a bounded error for
//   time.
// - `cylcp`, certified: the ray is cut at its cell crossings (recon/cylindrical/cyl_traversal.h).
// Default
//   method (taylor): cells whose neighbourhood is all zero are skipped exactly (CylField::clear);
//   every other piece is integrated by integrate_cyl_piece (recon/cylindrical/cyl_piece.h: Taylor
//   models of the cylindrical coordinates composed with the cell's multilinear function, the
//   certified rules, PCB bisection near the axis) with tolerance δ/(n·T̄_front·(1 + R̄_back)) as
//   cast_cp (recon/rectilinear/rect_raycast.cpp); once T̄_front·ε_max·(length of the non-clear
//   pieces left) fits the remaining budget the rest of the ray is enclosed by [0, that] instead of
//   integrated. Method pcb, the first-order baseline: pieces bounded by piecewise-constant bounds
//   (cyl_piece_bounds) and bisected, the widest contributions first, until the interval is narrow
//   enough.
//
// Soundness with rounding: all per-piece bounds account for the rounding of points, radii,
// angles and evaluations (recon/cylindrical/cyl_piece.h); compositing uses outward-rounded interval
// arithmetic; the uncertainty of the clip parameters (CylClip::t_error) widens the final
// interval.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "recon/cylindrical/cyl_field.h"
#include "recon/cylindrical/cyl_occupancy.h"
#include "recon/grid/cylindrical.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/compositing.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/pc_march.h"
#include "render/ray_result.h"
#include "render/segment.h"

namespace echo4d::recon {

struct CylCpOptions {
  double tolerance = 1e-3;     // absolute: width of the ray's intensity interval
  long max_pieces = 1L << 18;  // refinement budget per ray (pcb); beyond it the result is unmet
  // taylor: each cell piece integrated by integrate_cyl_piece (recon/cylindrical/cyl_piece.h:
  // Taylor models and the certified rules) with the tolerance allocated per piece; pcb: the
  // first-order baseline, piecewise-constant bounds bisected over the whole ray (kept for
  // comparison).
  enum class Method { taylor, pcb } method = Method::taylor;
  // Cut-away (render/clip_region.h): the kept part only, still certified (clip_to_cylinder with
  // the region: its t_error covers the faces' and the plane's rounding).
  render::ClipRegion clip = {};
};

// cylcp's answer is render::CertifiedRay: intensity, transparency (of the whole ray through
// the volume), met, segments (traversal cell segments), quadratures (integrated pieces: taylor,
// non-empty cells; pcb, final bisection pieces), evaluations (interpolant evaluations for
// bounds (pcb), model builds, rule and PCB evaluations (taylor)), terminated_early (taylor: the
// rest bounded by T̄·ε_max·(non-clear length)).

// cast_cylcp's working memory (the ray's pieces, the piece bounds' samples), reused across
// rays: its capacity is the point. One per thread (render_cylcp gives each worker of the image
// driver its own).
class CylCpScratch {
 public:
  CylCpScratch();
  ~CylCpScratch();
  CylCpScratch(CylCpScratch&&) noexcept;
  CylCpScratch& operator=(CylCpScratch&&) noexcept;
  struct Impl;  // cyl_raycast.cpp
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// Certified integral along one ray. Thread-safe with one `scratch` per thread (null: a local
// one for this call).
render::CertifiedRay cast_cylcp(const CylField& field, const render::Ray& ray,
                                const CylCpOptions& options, CylCpScratch* scratch = nullptr);

// Uncertified piecewise-constant integral: steps of options.step from the entry point, the last
// one shortened to end exactly at the exit (render::march_piecewise_constant's lattice and
// arithmetic). Empty-space skipping: the ray walks the coarsest occupancy level (`levels`, finest
// first; default the field's) with the cylindrical DDA, its non-clear spans are walked again on the
// next finer level, and only the steps overlapping the finest level's non-clear spans are
// sampled. A skipped step's midpoint lies in clear coarse cells, where σ = ε = 0 exactly, so
// it would have added exactly 0 to the intensity and multiplied the transparency by exactly 1:
// the result is bit-for-bit the plain march's (with cutoff = 0). `samples` counts the steps
// sampled. Thread-safe.
render::PcResult cast_cylpc(const CylField& field, const render::Ray& ray,
                            const render::PcOptions& options,
                            const std::vector<CylOccupancy>* levels = nullptr);

// Whole images, OpenMP over rows (dynamic schedule); every pixel from its own ray, so the image
// does not depend on the thread count. Layers as render_cp / render_pc: cylcp `estimate`,
// `lower`, `upper`, `error` (bounds rounded outward to float); cylpc `estimate`, `transparency`.
render::Image render_cylcp(const CylField& field, const render::Camera& camera, int width,
                           int height, const CylCpOptions& options,
                           render::RenderStats* stats = nullptr,
                           const render::RenderControl& control = {});
render::Image render_cylpc(const CylField& field, const render::Camera& camera, int width,
                           int height, const render::PcOptions& options,
                           const render::RenderControl& control = {});

// The tolerance for a relative request on cylcp (and on the comparison's cylindrical
// references): δ = relative · (a certified lower bound of the brightest pixel). A cylpc pass at
// steps of min(dr, dy) picks candidate pixels, cylcp at 1% of each candidate's cylpc value
// certifies a lower bound for each (render::anchored_tolerance), the largest is used; 0 if no
// pixel is certifiably positive. With a cut-away, the candidates' clipped lower bounds.
double cylcp_relative_tolerance(const CylField& field, const render::Camera& camera, int width,
                                int height, double relative,
                                const render::RenderControl& control = {},
                                const render::ClipRegion& clip = {});

}  // namespace echo4d::recon
