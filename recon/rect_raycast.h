// Ray casting through a rectilinear volume (method notes §4):
// - `cp`, controlled precision: the ray is cut into cell segments by the traversal, each
//   segment integrated with certified bounds (render::integrate_segment) to a tolerance chosen so
//   the composited ray interval is at most `tolerance` wide, composited front to back in
//   interval arithmetic.
// - `pc`, the uncertified piecewise-constant marcher every user knows: fixed world step S,
//   trilinear σ, ε at each step's midpoint, per step (ε/σ)(1 − e^{−σS}), composited front to
//   back. The baseline cp is measured against.
// Both integrate the whole intersection of the ray (t >= 0) with the volume's box.
#pragma once

#include "recon/grid/rect_volume.h"
#include "render/camera.h"
#include "render/compositing.h"
#include "render/image.h"
#include "render/segment.h"

namespace echo4d::recon {

struct CpOptions {
  double tolerance = 1e-3;  // absolute: width of the ray's intensity interval
  render::Rule rule = render::Rule::automatic;
};

struct CpResult {
  render::Amended intensity;      // lower <= exact <= upper; estimate inside
  render::Amended transparency;   // of the whole ray through the box
  bool met = false;               // intensity.upper - intensity.lower <= tolerance
  long quadratures = 0;           // integrate_segment calls
  long segments = 0;              // cell segments of the ray inside the box
  long evaluations = 0;           // summed SegmentResult::evaluations
  bool terminated_early = false;  // the back part was bounded instead of integrated
};

// Certified integral along one ray. Thread-safe (per-thread scratch memory, reused).
CpResult cast_cp(const grid::RectVolume& volume, const render::Ray& ray, const CpOptions& options);

struct PcOptions {
  double step = 0.5;  // world units, > 0
};

struct PcResult {
  double intensity = 0;
  double transparency = 1;
  long samples = 0;
};

// Uncertified piecewise-constant integral along one ray. The steps start at the box entry;
// the last one is shortened to end exactly at the box exit.
PcResult cast_pc(const grid::RectVolume& volume, const render::Ray& ray, const PcOptions& options);

// Whole images, OpenMP over pixels (dynamic schedule). Every pixel is computed independently
// from its own ray, so the image does not depend on the number of threads. `progress`
// (optional) is advanced once per row.
struct RenderStats {
  long quadratures = 0;
  long segments = 0;
  long unmet_pixels = 0;       // cp: pixels whose interval is wider than the tolerance
  double widest_error = 0;     // cp: max (upper - lower) over pixels
  double brightest_lower = 0;  // cp: max lower bound over pixels
};

// Layers `estimate`, `lower`, `upper`, `error` (upper − lower), lower rounded down and upper
// rounded up to float, so the stored bounds still enclose the exact value.
render::Image render_cp(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const CpOptions& options, RenderStats* stats = nullptr,
                        bool show_progress = false);
// Layer `estimate` (and `transparency`).
render::Image render_pc(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const PcOptions& options, bool show_progress = false);

// The tolerance for a relative request: δ = relative · (a certified lower bound of the
// brightest pixel's intensity), so δ is never looser than `relative` × the true brightest
// pixel. Found cheaply: a pc pass at one grid spacing picks the `candidates` brightest pixels,
// cp at a coarse tolerance (relative/2 of each candidate's pc value) certifies a lower bound for
// each, and the largest lower bound is used. Returns 0 if no pixel is certifiably positive.
double relative_tolerance(const grid::RectVolume& volume, const render::Camera& camera, int width,
                          int height, double relative, render::Rule rule, int candidates = 16);

}  // namespace echo4d::recon
