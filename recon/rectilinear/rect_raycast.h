// Ray casting through a rectilinear volume (method notes §4):
// - `cp`, controlled precision: the ray is cut into cell segments by the traversal, each
//   segment integrated with certified bounds (render::integrate_segment) to a tolerance chosen so
//   the composited ray interval is at most `tolerance` wide, composited front to back in
//   interval arithmetic, then widened by the traversal's geometry allowance, so the interval
//   contains the integral along the exact ray (origin + t·direction over its exact part in the
//   box), rounding of the crossings, clip and world-to-grid conversion included. Runs of clear
//   blocks of an occupancy grid (recon/rectilinear/rect_occupancy.h) are jumped over, exactly: the
//   exact ray provably sees σ = ε = 0 there.
// - `pc`, the uncertified baseline every user knows, is declared in recon/rectilinear/rect_pc.h.
// cp integrates the whole intersection of the ray (t >= 0) with the volume's box.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>

#include "recon/grid/rect_volume.h"
#include "recon/rectilinear/rect_occupancy.h"
#include "recon/rectilinear/rect_pc.h"
#include "recon/rectilinear/rect_traversal.h"
#include "render/camera.h"
#include "render/compositing.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/ray_result.h"
#include "render/segment.h"

namespace echo4d::recon {

struct CpOptions {
  double tolerance = 1e-3;  // absolute: width of the ray's intensity interval
  render::Rule rule = render::Rule::automatic;
  // An upper bound of ε over the volume (+∞: unknown). When finite, a ray's traversal stops
  // where the corner-minimum bound of the transparency in front times this bound times the path
  // left is ≤ tolerance/64, and that tail is enclosed by [0, that product] (render_cp sets it
  // from the volume's samples). It must be a true bound: the result's rigor rests on it.
  double emission_bound = std::numeric_limits<double>::infinity();
  // The data's bounds and Lipschitz constants for the geometry allowance, which makes the
  // interval hold the exact ray's integral, not only the rounded traversal path's
  // (recon/rectilinear/rect_traversal.h). Unset: cast_cp computes them itself, one pass over the
  // volume per call (render_cp and relative_tolerance set them once per image). Like
  // emission_bound, they must be true bounds.
  std::optional<FieldLimits> limits = std::nullopt;
  // Cut-away (render/clip_region.h): only the kept part of the ray is integrated, still
  // certified (clip_to_volume with the region: the clip's t_error covers its rounding).
  render::ClipRegion clip = {};
};

// cp's answer is render::CertifiedRay: intensity, transparency, met, and the counters
// quadratures (integrate_segment calls), corner_bounded (segments bounded by PCB from their
// corners instead), segments (cell segments visited, up to a stopped traversal's stop),
// evaluations (summed SegmentResult::evaluations), terminated_early (the back part bounded).

// cast_cp's working memory (the ray's segment records), reused across rays: its capacity is the
// point (no allocation per ray once it has grown). One per thread: render_cp gives each worker
// of the image driver its own (render/image_driver.h); a caller of single rays may pass none.
class CpScratch {
 public:
  CpScratch();
  ~CpScratch();
  CpScratch(CpScratch&&) noexcept;
  CpScratch& operator=(CpScratch&&) noexcept;
  struct Impl;  // rect_raycast.cpp
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// Certified integral along one ray. Thread-safe with one `scratch` per thread (null: a local
// one for this call). With an
// occupancy grid built from `volume` (recon/rectilinear/rect_occupancy.h), runs of clear blocks are
// jumped over: still certified, the exact ray provably sees σ = ε = 0 there (rect_raycast.cpp,
// ClearSpans, says why). The interval may differ a little from the unskipped one's (fewer
// pieces in the geometry allowance, a stopped traversal stopping elsewhere); both contain the
// exact value. An occupancy of another geometry (or of an inexactly scaled spacing) is ignored.
render::CertifiedRay cast_cp(const grid::RectVolume& volume, const render::Ray& ray,
                             const CpOptions& options, const RectOccupancy* occupancy = nullptr,
                             CpScratch* scratch = nullptr);

// The occupancy block render_cp uses (fine cells per coarse cell and axis).
inline constexpr int kCpSkipBlock = 8;

// Whole images on the image driver (render/image_driver.h): rows in parallel, every pixel from
// its own ray, so the image does not depend on the number of threads; cancellable and with
// progress through `control`.

// Layers `estimate`, `lower`, `upper`, `error` (upper − lower), lower rounded down and upper
// rounded up to float, so the stored bounds still enclose the exact value.
// The occupancy grid is built here (one pass over the samples) when not given.
render::Image render_cp(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const CpOptions& options, render::RenderStats* stats = nullptr,
                        const render::RenderControl& control = {},
                        const RectOccupancy* occupancy = nullptr);
// The tolerance for a relative request: δ = relative · (a certified lower bound of the
// brightest pixel's intensity), so δ is never looser than `relative` × the true brightest
// pixel. Found cheaply: a pc pass (every other pixel and row, four grid spacings) picks the
// `candidates` brightest pixels, cp at a coarse tolerance (1% of each candidate's pc value)
// certifies a lower bound for each, and the largest lower bound is used. Returns 0 if no pixel is
// certifiably positive. With a cut-away `clip`, cp certifies the candidates' clipped intensities
// (the pc pass still picks them unclipped): δ stays a real pixel's certified lower bound of the
// clipped image, so never looser than asked, only perhaps tighter.
double relative_tolerance(const grid::RectVolume& volume, const render::Camera& camera, int width,
                          int height, double relative, render::Rule rule, int candidates = 16,
                          const render::ClipRegion& clip = {});

}  // namespace echo4d::recon
