// Adaptive error bracketing directly on the cylindrical grid (`cylaeb`, issue 6 method 3c; the
// thesis's named next step, method notes §7): AEB (recon/rectilinear/rect_aeb.h, method notes §5)
// over a CylHierarchy with render::SpanTree.
//
// A leaf segment is a ray parameter range [ta, tb] and a hierarchy node known to contain it. It
// starts as the ray clipped to the volume (clip_to_cylinder) at the root. Refining a segment
// whose node is not a cell splits it at the node's split surface — the cylinder r = r_m (0, 1 or
// 2 crossings, t* ∓ sqrt((r_m² − ρ*²)/a) around the closest approach to the axis), the plane
// y = y_m, or the half-plane φ = φ_m (only where the ray meets that half-plane, not its
// opposite; a node spanning the whole turn also splits at the half-plane of its first sample) —
// at the first crossing inside the segment; each part goes down to the child containing its
// midpoint as far as it lies in one child (a part between two crossings of the same surface
// stays a separate leaf). Each segment gets PCB bounds (render/constant_bounds.h) from its
// node's bounds. A segment inside one cell is integrated by integrate_cyl_piece
// (recon/cylindrical/cyl_piece.h) at the tolerance it needs now, δ/(n·T̄_front·(1 + Ī_back)) as
// AEB's adaptive leaves (n here the number of non-empty leaves of the current partition, not a
// bound on the cells crossed: measured faster), and revisited at a tighter one if needed. Exactly
// empty nodes (σ = ε = 0 over their cover) are closed with I = 0, T = 1.
//
// What is certified: the emission-absorption integral of the interpolant along the exact ray
// p(t) = o + t·d, as cylcp (recon/cylindrical/cyl_raycast.h) does. Node bounds cover the rounding
// of the crossing parameters (the hierarchy's halo and axis cover); the leaves have their own
// margins; the clip's uncertainty (CylClip::t_error) takes part of the tolerance and widens the
// interval as in cylcp. Every PCB bound covers every refinement of its segment, so all intermediate
// intervals enclose the same value.
#pragma once

#include <memory>
#include <vector>

#include "recon/cylindrical/cyl_hierarchy.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "render/bracketing.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/ray_result.h"

namespace echo4d::recon {

using render::BracketObserver;

// Leaves are always adaptive: the thesis's machine-precision leaves (LeafPrecision::full) do not
// carry over, because along a cylindrical cell the integrand is not a polynomial and
// integrate_cyl_piece reaches 2^-44 only by heavy bisection (measured: 16 s for one ray of the
// tests' 6×5×12 grid, and still unmet).
struct CylAebOptions {
  double tolerance = 1e-3;  // absolute: width of the ray's intensity interval
  render::ClipRegion clip = {};  // as CylCpOptions::clip
};

// cast_cylaeb's working memory (the ray's segments and span tree, the pieces' samples), reused
// across rays: its capacity is the point. One per thread (render_cylaeb gives each worker of the
// image driver its own).
class CylAebScratch {
 public:
  CylAebScratch();
  ~CylAebScratch();
  CylAebScratch(CylAebScratch&&) noexcept;
  CylAebScratch& operator=(CylAebScratch&&) noexcept;
  struct Impl;  // cyl_aeb.cpp
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// `field` and `hierarchy` must be of the same volume. Thread-safe with one `scratch` per thread
// (null: a local one for this call).
// render::CertifiedRay::quadratures counts integrate_cyl_piece calls, splits segment splits.
// The observer gets the ray's certified composite after the initial bounds and after every
// refinement (widened by the clip uncertainty, as the result is).
render::CertifiedRay cast_cylaeb(const CylField& field, const CylHierarchy& hierarchy,
                                 const render::Ray& ray, const CylAebOptions& options,
                                 const BracketObserver* observer = nullptr,
                                 CylAebScratch* scratch = nullptr);

// The refinement of the ray's clipped part by splits alone, as cylaeb makes it: segments are
// descended and split until they are cells or their node is at depth >= `max_depth`. The pieces
// front to back with their nodes; each lies in its node (up to the rounding the hierarchy's
// cover allows for). For tests and diagnostics; no integration.
struct CylAebPiece {
  double t0 = 0, t1 = 0;
  HierarchyNode node;
};
std::vector<CylAebPiece> cylaeb_partition(const CylHierarchy& hierarchy, const render::Ray& ray,
                                          int max_depth);

// Whole images, OpenMP over rows (render::for_each_pixel), every pixel from its own ray, so the
// image does not depend on the thread count. Layers `estimate`, `lower`, `upper`, `error`
// (bounds rounded outward to float) and `quadratures`, as render_aeb.
render::Image render_cylaeb(const CylField& field, const CylHierarchy& hierarchy,
                            const render::Camera& camera, int width, int height,
                            const CylAebOptions& options, render::RenderStats* stats = nullptr,
                            const render::RenderControl& control = {});

// The tolerance for a relative request, as recon::relative_tolerance for rectilinear volumes:
// δ = relative · (a certified lower bound of the brightest pixel's intensity). A cylpc pass at
// one radial spacing picks the `candidates` brightest pixels, cylaeb at 1% of each candidate's
// cylpc value certifies a lower bound for each, and the largest is used. Returns 0 if no pixel
// is certifiably positive.
double cyl_relative_tolerance(const CylField& field, const CylHierarchy& hierarchy,
                              const render::Camera& camera, int width, int height, double relative,
                              int candidates = 16);

}  // namespace echo4d::recon
