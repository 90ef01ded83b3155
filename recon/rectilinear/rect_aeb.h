// Certified ray integration over a RectHierarchy (method notes §5, thesis §5.2):
//
// - AEB, adaptive error bracketing: the ray starts as one segment bounded by PCB from the root's
//   σ, ε intervals; then select (span-tree descent by the error estimate), refine (split the
//   segment at its node's plane, PCB bounds for each half from the children's intervals; a
//   segment inside one cell gets a quadrature rule) and update (leaf-to-root recomposition),
//   until the ray's intensity interval is at most `tolerance` wide. The interval is certified at
//   every step, so stopping anywhere (e.g. for a preview) gives valid bounds.
// - FTB, the thesis's certified front-to-back baseline: refine only the frontmost segment, skip
//   empty nodes, integrate cells to machine precision, and stop once the accumulated
//   transparency times the largest possible contribution of the unprocessed rest (PCB upper
//   bounds) fits in the tolerance.
//
// What is certified: the emission-absorption integral of the trilinear data along the exact ray
// (origin + t·direction over its exact part in the box). The refinement bounds the integral
// along the path cut by the computed (floating-point) plane crossings, each cell piece's end
// points clamped into its cell: every PCB bound covers every refinement of its segment, and the
// refinement of a segment down to cells is unique (split planes depend only on the node), so all
// intermediate intervals enclose the same value. Each reported interval (the observer's too) is
// then widened by the ray's geometry allowance (recon/rectilinear/rect_traversal.h,
// GeometryAllowance, here bounded a priori), which covers the path's distance from the exact ray
// and the clip's rounding; the refinement stops at the tolerance less that allowance's share.
//
// Beyond the thesis (each measured in docs/results/aeb.md):
// - leaf_precision = adaptive: a cell segment is integrated by `rule` at the tolerance it needs
//   now, δ/(n·T̄_front·(1 + Ī_back)) with n the number of cells the ray can cross, and revisited at
//   a tighter tolerance if the ray later needs it, instead of to machine precision at once
//   (cheaper intermediate refinement: `auto` picks trapezoid or Simpson at loose tolerances).
// - cost_aware: selection compares E·weight with weight = 1/(cost of the refinement), preferring
//   cheap splits over expensive quadratures at equal estimated error.
// - whole_levels = k: a segment whose node has at most 2^k cells is integrated cell by cell in
//   one refinement (limits the span tree's depth: fewer selects and updates, no PCB of tiny
//   nodes).
// - reuse_pattern (images): each ray first splits the nodes its left neighbour split
//   (coherence between neighbouring rays), without selection.
// - first_order: a segment's transparency is also bounded from its node's affine model of σ
//   (RectHierarchy::linear_sigma): τ ∈ L·(a(midpoint) ± ρ'), intersected with PCB's. For a
//   smooth field the width then shrinks with the deviation from linear, not with the range of σ
//   over the node, so large nodes suffice (the cloud scene's linear density ramp). The intensity
//   bound stays PCB's. ρ' covers the certified path's geometry: every cell piece's points are
//   computed and clamped into the cell, so they lie within a few ulps of the ideal line (the
//   bound allows 2^-44 of the coordinates' magnitude), and the pieces' computed lengths add up to
//   L within constant_bounds's length margin.
//   Applied only where the model's band is under half of σ's range over the node (4ρ < range);
//   elsewhere it cannot tighten much and only costs time.
// - emission_ratio: a segment's intensity is also bounded by r_lo·(1 − T) <= I <= r_hi·(1 − T)
//   from its node's bounds of ε/σ (RectHierarchy RatioBound), T the segment's certified
//   transparency bound. A node's intensity bound then stays below r_hi however long the
//   segment, where PCB's grows as ε_max·L when σ can be 0 in the node (the cloud's grid bars:
//   ε = σ, so r = 1). Applied to segments above the bottom only, and only where the field
//   bounds leave room for it to tighten.
// - transparency_walk: a segment that emits nothing, or whose ε/σ bounds pin one albedo, is
//   refined in one step by walking its pieces (cut at its descendants' planes, as refinement
//   would) down to nodes whose σ is constant, exactly affine or multilinear, or narrow enough for
//   its share of δ, or to cells (exact τ of the cubic; a computed node's cells in ray order):
//   T = e^{−Στ} per run of one class and I from the ratio bounds, no quadrature. Once per ray,
//   where the error is well above δ, it is tried on a segment of several classes, classifying
//   the pieces on the way down (and giving up where a cell has no class).
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <vector>

#include "recon/rectilinear/rect_hierarchy.h"
#include "render/bracketing.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/compositing.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/ray_result.h"
#include "render/segment.h"

namespace echo4d::recon {

enum class LeafPrecision {
  full,      // the thesis: power series to machine precision, never revisited
  adaptive,  // `rule` at the tolerance needed now, revisited if needed
};

// The defaults are the combination kept after measuring each idea (docs/results/aeb.md):
// adaptive leaves, nodes of up to 2 cells integrated whole, the neighbour's pattern reused,
// first-order transparency; cost-aware selection did not pay and is off.
struct AebOptions {
  double tolerance = 1e-3;                      // absolute: width of the ray's intensity interval
  render::Rule rule = render::Rule::automatic;  // adaptive leaves
  LeafPrecision leaf_precision = LeafPrecision::adaptive;
  bool cost_aware = false;
  int whole_levels = 1;
  bool reuse_pattern = true;  // images only (render_aeb / render_progressive)
  // Relative cost of one quadrature against one split, for cost_aware selection.
  double quadrature_cost = 8;
  // Transparency bounds from the hierarchy's first-order σ models (if it has them).
  bool first_order = true;
  // Intensity bounds from the hierarchy's ε/σ ratio bounds (if it has them):
  // lower·(1 − T) <= I <= upper·(1 − T).
  bool emission_ratio = true;
  // With first_order: nodes below the hierarchy's stored depths fit their own σ model from
  // their samples when asked, instead of using their stored ancestor's.
  bool implicit_models = false;
  // Segments that emit nothing, or whose ε/σ bounds pin the albedo, are refined by one
  // transparency walk (exact T from the pieces' optical depths, I from the ratio) instead of
  // splits and quadratures.
  bool transparency_walk = true;
  // Cut-away (render/clip_region.h): the ray's kept part only, still certified (the clip's
  // t_error covers its rounding, recon/rectilinear/rect_traversal.h).
  render::ClipRegion clip = {};
};

struct FtbOptions {
  double tolerance = 1e-3;
  // Off: the thesis's baseline (PCB only). On: the rest's bound uses the first-order T too.
  bool first_order = false;
  render::ClipRegion clip = {};  // as AebOptions::clip
};

// A bracketing caster's answer is render::CertifiedRay: intensity, transparency (AEB: of the
// whole ray through the box; FTB: of what it integrated, with the rest bounded by [0, T̄]), met,
// quadratures (integrate_segment calls), splits (segment splits / descents into a child node),
// refinements (refine steps: splits and quadrature steps), leaves (segments of the final
// partition, AEB), evaluations, span_depth (AEB: depth of the final span tree), walked (AEB:
// pieces bounded by transparency walks).

// The nodes a ray split, to seed its neighbour (AEB reuse_pattern). Sorted node ids.
struct RefinementPattern {
  std::vector<std::uint64_t> split_nodes;
  int mixed_walk_wait = 0;  // rays to come that skip the mixed transparency walk
  // The last ray was finished by one transparency walk of its whole segment: the next one
  // starts from loose root bounds instead of PCB's (which the walk would replace anyway).
  bool root_walked = false;
};

using render::BracketObserver;
using render::finish_bracket;

// cast_aeb's working memory (the ray's segments and span tree, the walk's and the quadratures'
// stacks), reused across rays: its capacity is the point. One per thread: render_aeb and
// render_progressive give each worker of the image driver its own (render/image_driver.h).
class AebScratch {
 public:
  AebScratch();
  ~AebScratch();
  AebScratch(AebScratch&&) noexcept;
  AebScratch& operator=(AebScratch&&) noexcept;
  struct Impl;  // rect_aeb.cpp
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// cast_ftb's working memory (its segment stack), as AebScratch.
class FtbScratch {
 public:
  FtbScratch();
  ~FtbScratch();
  FtbScratch(FtbScratch&&) noexcept;
  FtbScratch& operator=(FtbScratch&&) noexcept;
  struct Impl;  // rect_aeb.cpp
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// Thread-safe with one `scratch` per thread (null: a local one for this call). `pattern`: if
// non-null and options.reuse_pattern, the nodes in it are split first, and on return it holds
// this ray's.
render::CertifiedRay cast_aeb(const RectHierarchy& hierarchy, const render::Ray& ray,
                              const AebOptions& options, const BracketObserver* observer = nullptr,
                              RefinementPattern* pattern = nullptr, AebScratch* scratch = nullptr);

render::CertifiedRay cast_ftb(const RectHierarchy& hierarchy, const render::Ray& ray,
                              const FtbOptions& options, const BracketObserver* observer = nullptr,
                              FtbScratch* scratch = nullptr);

// Whole images on the image driver (render/image_driver.h): rows in parallel, each row's pixels
// in order by one thread (so reuse_pattern only links pixels of the same row and results do not
// depend on the thread count). Layers `estimate`, `lower`, `upper`, `error` (upper − lower;
// bounds rounded outward to float as in render_cp), `quadratures` (render::certified_image).
render::Image render_aeb(const RectHierarchy& hierarchy, const render::Camera& camera, int width,
                         int height, const AebOptions& options,
                         render::RenderStats* stats = nullptr,
                         const render::RenderControl& control = {});
render::Image render_ftb(const RectHierarchy& hierarchy, const render::Camera& camera, int width,
                         int height, const FtbOptions& options,
                         render::RenderStats* stats = nullptr,
                         const render::RenderControl& control = {});

// Progressive refinement of a whole image (interactive preview): pass 0 certifies every pixel to
// a coarse tolerance (start_relative × the brightest pixel), each later pass divides the
// tolerance by `factor` and refines only the pixels whose interval is still too wide, until
// `relative` is reached. A pixel's refinement (segments and span tree) is kept between passes
// within `resume_memory`, so a later pass continues it instead of starting over; the budget is
// split evenly among rows and spent on a row's pixels in order, so which pixels keep their state
// does not depend on the thread count (nor do the images). After every pass `on_pass(image, pass,
// absolute tolerance, stats of that pass)` gets a complete certified image; returning false stops
// early. The absolute tolerance is anchored on a certified lower bound of the brightest pixel
// (recon::relative_tolerance), so the last pass meets the same contract as render --rel-tol.
struct ProgressiveOptions {
  double relative = 0.002;
  double start_relative = 1.0;
  double factor = 4;
  AebOptions aeb;  // tolerance is set per pass
  // Bytes of kept per-pixel state in all; 0: every pass restarts its pixels from the root.
  std::size_t resume_memory = std::size_t{256} << 20;
};
using PassCallback = std::function<bool(const render::Image&, int pass, double tolerance,
                                        const render::RenderStats&)>;
// `control` cancels between and within passes (render::Cancelled) and reports each pass's rows.
render::Image render_progressive(const RectHierarchy& hierarchy, const render::Camera& camera,
                                 int width, int height, const ProgressiveOptions& options,
                                 const PassCallback& on_pass = {},
                                 const render::RenderControl& control = {});

}  // namespace echo4d::recon
