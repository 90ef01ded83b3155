// `pc` on a rectilinear volume: the uncertified piecewise-constant marcher every user knows
// (issue 4's baseline, which cp is measured against): fixed world step S, trilinear σ, ε at each
// step's midpoint, per step (ε/σ)(1 − e^{−σS}), composited front to back (render/pc_march.h),
// over the whole intersection of the ray (t >= 0) with the volume's box.
#pragma once

#include "recon/grid/rect_volume.h"
#include "recon/rectilinear/rect_occupancy.h"
#include "render/camera.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/pc_march.h"

namespace echo4d::recon {

// Uncertified piecewise-constant integral along one ray (render/pc_march.h). The steps start at
// the box entry; the last one is shortened to end exactly at the box exit. With an occupancy
// grid and options.skip_empty, the ray walks the grid's coarse cells (RectOccupancy::busy_spans,
// a lean DDA) and only steps overlapping non-clear ones are sampled: exact, the result is bit
// for bit the full march's (recon/rectilinear/rect_occupancy.h says why); without one every step is
// sampled. σ and ε are RectVolume::sample_grid's trilinear values, computed by pc's own sampler
// with the same arithmetic. `samples` counts the steps sampled.
render::PcResult cast_pc(const grid::RectVolume& volume, const render::Ray& ray,
                         const render::PcOptions& options,
                         const RectOccupancy* occupancy = nullptr);

// The occupancy block render_pc uses (fine cells per coarse cell and axis).
inline constexpr int kPcSkipBlock = 8;

// Whole image on the image driver (render/image_driver.h), independent of the thread count.
// Layer `estimate` (and `transparency`). With options.skip_empty the march skips empty space over
// `occupancy` (built here, one pass over the samples, when not given: callers rendering one
// volume many times build it once, as VTK builds its space-leaping table once).
render::Image render_pc(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const render::PcOptions& options,
                        const render::RenderControl& control = {},
                        const RectOccupancy* occupancy = nullptr);

}  // namespace echo4d::recon
