// Maximum-intensity projection on the native cylindrical grid (issue 6's extra mode; the view
// clinicians use to find bright structures such as valves and wires): each pixel shows the
// largest value of the echo intensity along its ray, the intensity being the speckle-reduced echo
// interpolated trilinearly in (r, y, φ) like every other model of echo4d.
//
// - cylmip, certified: [lower, upper] contains the exact maximum of the interpolant over the
//   ray's part inside the volume. Lower bounds are certified values of the interpolant at points
//   of the ray (each the lower end of cyl_piece_bounds over a single point); upper bounds are
//   cyl_piece_bounds over the ray's cell pieces (recon/cylindrical/cyl_piece.h: every rounding of
//   positions, radii and angles included), the clip's own uncertainty added to the first and last
//   pieces. Pieces whose upper bound exceeds the best lower bound by more than the tolerance are
//   bisected, the highest first, until upper − lower <= tolerance. The estimate is the lower
//   bound: the largest value found at a point of the ray.
// - cylmip at an even step (uncertified, the usual MIP): the largest interpolated value at the
//   midpoints of even steps along the ray; misses maxima between samples.
// A ray that misses the volume has maximum 0 (the background).
#pragma once

#include <memory>

#include "recon/cylindrical/cyl_raycast.h"
#include "recon/grid/cylindrical.h"
#include "recon/mapping/echo_mapping.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/ray_result.h"

namespace echo4d::recon {

// The field a MIP projects, as a CylField whose absorption and emission are both the
// speckle-reduced intensity (smoothing as mapping.smoothing_passes; not-data samples 0): so the
// certified piece bounds serve the MIP unchanged. `echo` needs field "intensity". `control`:
// cancellation and progress of the speckle filter (recon::speckle_reduced).
grid::CylindricalVolume mip_volume(const grid::CylindricalVolume& echo, const EchoMapping& mapping,
                                   const render::RenderControl& control = {});

struct CylMipOptions {
  double tolerance = 1e-3;     // absolute: width of each pixel's interval
  long max_pieces = 1L << 16;  // bisection budget per ray; beyond it the result is unmet
  // Cut-away (render/clip_region.h): the maximum over the kept part only, still certified (the
  // traversal walks clip_to_cylinder's narrowed clip, whose t_error the ends are widened by).
  render::ClipRegion clip = {};
};

// cylmip's answer is render::CertifiedRay with the maximum as its intensity (lower <= exact
// maximum <= upper; estimate = lower; transparency unused), met, segments (cell pieces of the
// ray) and quadratures (bound evaluations, pieces and points, over all refinement).

// cast_cylmip's working memory (the refinement's heap of pieces, the piece bounds' samples),
// reused across rays: its capacity is the point. One per thread (render_cylmip gives each
// worker of the image driver its own).
class CylMipScratch {
 public:
  CylMipScratch();
  ~CylMipScratch();
  CylMipScratch(CylMipScratch&&) noexcept;
  CylMipScratch& operator=(CylMipScratch&&) noexcept;
  struct Impl;  // cyl_mip.cpp
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// Certified maximum of field.sigma along the ray (thread-safe with one `scratch` per thread;
// null: a local one for this call).
render::CertifiedRay cast_cylmip(const CylField& field, const render::Ray& ray,
                                 const CylMipOptions& options, CylMipScratch* scratch = nullptr);
// Uncertified: the largest value at the midpoints of even steps from the entry point (the kept
// part's entry with a cut-away: render::clip_range).
double cast_cylmip_steps(const CylField& field, const render::Ray& ray, double step,
                         const render::ClipRegion& clip = {});

// Images (OpenMP over rows; independent of the thread count). cylmip: layers estimate, lower,
// upper, error (stats as RenderStats: quadratures = bound evaluations); steps: estimate.
render::Image render_cylmip(const CylField& field, const render::Camera& camera, int width,
                            int height, const CylMipOptions& options,
                            render::RenderStats* stats = nullptr,
                            const render::RenderControl& control = {});
render::Image render_cylmip_steps(const CylField& field, const render::Camera& camera, int width,
                                  int height, double step,
                                  const render::RenderControl& control = {},
                                  const render::ClipRegion& clip = {});

// The tolerance for a relative request on cylmip: relative × a certified lower bound of the
// brightest pixel (cylmip-steps at min(dr, dy) picks candidates, cylmip at 1% of each
// candidate's value certifies a lower bound, render::anchored_tolerance); 0 if none is positive.
double cylmip_relative_tolerance(const CylField& field, const render::Camera& camera, int width,
                                 int height, double relative,
                                 const render::RenderControl& control = {},
                                 const render::ClipRegion& clip = {});

}  // namespace echo4d::recon
