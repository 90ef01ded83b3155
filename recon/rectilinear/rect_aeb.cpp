// The rectilinear AEB and FTB casters: the per-ray refinement loop (span tree, selection,
// splits, quadratures, transparency walks as refinements, the neighbour's pattern), FTB's
// front-to-back loop and the image functions. The per-ray geometry they refine with (descent,
// segment bounds, the transparency walk) is in rect_aeb_geometry.h (internal).
#include "recon/rectilinear/rect_aeb.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "recon/rectilinear/rect_aeb_geometry.h"
#include "recon/rectilinear/rect_raycast.h"
#include "recon/rectilinear/rect_traversal.h"
#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/image_driver.h"
#include "render/interval.h"
#include "render/rounding_margins.h"
#include "render/span_tree.h"
#include "render/tolerance_share.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {

using namespace rect_aeb_detail;

namespace {

using render::Composite;
using render::next_up;

// Below this tolerance (relative to the segment's intensity bound, and absolute for its
// transparency, which is at most 1) an adaptive leaf asks for machine precision instead and is
// closed: the power series reaches ~2^-52 at little more cost than 2^-44.
constexpr double kMachineFloor = render::kLeafToleranceFloor;
// A revisited adaptive leaf asks for at least this much more precision than last time, so a
// leaf is integrated a handful of times at most.
constexpr double kRevisitFactor = 16;
// Rays of a row that skip the mixed walk after it failed on their left neighbour.
constexpr int kMixedWalkWait = 7;
// A segment of several classes is walked only if its error estimate exceeds this many δ.
constexpr double kMixedWalkError = 8;

Line line_of(const GridLine& line) {
  return {line.g0, line.dg};
}

// The geometry allowance of a ray (recon/rectilinear/rect_traversal.h), a priori since the
// partition is built as the ray is refined. Every piece end is clamp(fl(fl(g0 + fl(t·dg)) −
// corner)) at a split or clip parameter t, |t| <= T = max(|t_enter|, |t_exit|). Per axis, against
// the exact ray's point at t: the rounding of the point (u of each of three results, each <= M_a =
// |g0| + T·|dg| + n, n the axis's sample count), GridLine's errors (e0 + T·e_d), and the
// clamping, which moves the point at most as far as the exact point lies outside the cell: the
// piece lies, by the descent's comparisons, between the computed parameters of the cell's planes
// (or the clip's), where the exact coordinate is within 2u(1 + u)·|P − g0| + e0 + T·e_d of the
// plane P (fl((P − g0)/dg) is two roundings), and the coordinate is monotone in t (for dg = 0 it
// is g0 itself, compared exactly with the planes). In all <= 5.01u·M_a + 2(e0 + T·e_d) per axis;
// 2^-50·(1 + M_a) covers the first with margin. The pieces' computed lengths add up to at most
// the clip's length (1 + 2^-50), and the terms only grow when pieces are merged, so the whole
// path accounts as one piece. The root's bounds give σ̄, ε̄, and their ranges bound the
// Lipschitz constants (a neighbouring difference is at most max − min).
GeometryAllowance allowance_of(const RectHierarchy& h, const GridLine& line, const BoxClip& clip) {
  GeometryAllowance a;
  const FieldBounds root = h.bounds(h.root());
  a.limits = {root.sigma.upper, root.emission.upper, root.sigma.upper - root.sigma.lower,
              root.emission.upper - root.emission.lower};
  // (max − min rounded to nearest: one step up makes it a bound.)
  if (a.limits.sigma_lipschitz > 0) a.limits.sigma_lipschitz = next_up(a.limits.sigma_lipschitz);
  if (a.limits.emission_lipschitz > 0)
    a.limits.emission_lipschitz = next_up(a.limits.emission_lipschitz);
  a.slack = 2 * clip.t_error;
  if (!clip.hit) return a;
  const double reach = std::max(std::fabs(clip.t_enter), std::fabs(clip.t_exit));
  double eta = 0;
  for (int d = 0; d < 3; ++d) {
    const double magnitude =
        1 + std::fabs(line.g0[d]) + reach * std::fabs(line.dg[d]) + h.volume().dims()[d];
    eta += render::kRoundingMargin * magnitude + 2 * (line.g0_error[d] + reach * line.dg_error[d]);
  }
  // The root's σ lower bound σ_m holds on every cell of the path, so in a volume dense
  // everywhere the one piece may carry f = min(1, 1/c), c = (1 − 2^-52)·L̃·σ_m
  // (GeometryAllowance::add_piece): whatever partition the refinement makes, piece k may take
  // the weight w_k = e^{−σ_m·S_k} (S_k the path length in front of it bounds its front
  // transparency), and Σ w_k·ℓ_k·∫₀¹e^{−c_k λ}dλ = ∫₀^L̃ e^{−σ_m s}ds <= L̃·f, with the ℓ_k² terms
  // at most max ℓ_k <= L̃ times that: the one-piece terms bound the partition's.
  a.add_piece(next_up((clip.t_exit - clip.t_enter) * (1 + render::kLengthMargin)),
              next_up(eta * 1.0001), 1, root.sigma.lower);
  return a;
}

// What the quadratures of a bottom segment gave.
struct Quadrature {
  Composite value;
  bool met = true;
  long calls = 0;
  long evaluations = 0;
};

// Integrates a bottom segment: one cell, or (whole_levels) every non-empty cell of its node
// along the segment, front to back, each at `tolerance`. The cells are found by splitting at
// the node planes, so the partition is the one full refinement would give.
Quadrature integrate_bottom(const Geometry& geo, const Segment& s, render::Rule rule,
                            double tolerance, std::vector<Segment>& stack) {
  Quadrature q;
  if (s.box.is_cell()) {
    const render::SegmentResult r = geo.integrate_cell(s, rule, tolerance);
    q.value = Composite{r.intensity, r.transparency};
    q.met = r.met;
    q.calls = 1;
    q.evaluations = r.evaluations;
    return q;
  }
  stack.clear();
  stack.push_back(s);
  while (!stack.empty()) {
    Segment top = stack.back();
    stack.pop_back();
    const Straddle st = geo.descend(top, 1);
    if (st.straddles) {
      const auto [front, back] = geo.halves(top, st, 1);
      stack.push_back(back);
      stack.push_back(front);
      continue;
    }
    if (geo.hierarchy().bounds(top.node, top.box).empty()) continue;  // I = 0, T = 1 exactly
    const render::SegmentResult r = geo.integrate_cell(top, rule, tolerance);
    ++q.calls;
    q.evaluations += r.evaluations;
    q.met = q.met && r.met;
    q.value = render::over(q.value, Composite{r.intensity, r.transparency});
  }
  return q;
}

Composite miss() {
  return Composite{};
}

// What one ray's refinement needs to continue later: its segments (span-tree payloads index
// them), the span tree, and the work counted so far.
struct RayState {
  std::vector<Segment> segments;
  render::SpanTree tree;
  render::CertifiedRay result;
  std::size_t memory_bytes() const {
    return sizeof(RayState) + segments.capacity() * sizeof(Segment) + tree.memory_bytes();
  }
};

// Working memory of one ray's refinement that is not part of its state (RayState): reused
// across rays, never kept between passes.
struct AebBuffers {
  std::vector<Geometry::WalkEntry> walk;  // the transparency walk's stack
  std::vector<Segment> bottom;            // integrate_bottom's stack
  std::vector<int> todo;                  // presplit's leaves
  std::vector<int> depths;                // SpanTree::depth's
};

// The per-ray AEB refinement over a RayState: a fresh one (start) or one left by an earlier,
// looser call (resume: the same ray, a new tolerance).
class AebRay {
 public:
  // loose_root: the root segment starts from Geometry::loose_bounds (see
  // RefinementPattern::root_walked).
  AebRay(const RectHierarchy& h, const Line& line, const AebOptions& options, double t_enter,
         double t_exit, RayState& state, AebBuffers& buffers, bool resume, bool loose_root = false)
      : geo_(h, line, options.first_order, options.emission_ratio, options.implicit_models),
        options_(options),
        bottom_cells_(1L << std::clamp(options.whole_levels, 0, 30)),
        share_(options.tolerance / cells_crossed_bound(line, t_enter, t_exit)),
        segments_(state.segments),
        tree_(state.tree),
        result_(state.result),
        buffers_(buffers) {
    if (resume) return;
    result_ = render::CertifiedRay{};
    segments_.clear();
    Segment root;
    root.t0 = t_enter;
    root.t1 = t_exit;
    root.node = h.root();
    root.box = h.box(root.node);
    geo_.descend(root, bottom_cells_);
    segments_.push_back(root);
    const render::SpanTree::Part part = make_part(0, loose_root);
    tree_.reset(part.value, 0, part.open, part.weight);
  }

  render::SpanTree& tree() { return tree_; }
  render::CertifiedRay& result() { return result_; }
  // At most one walk of a segment that is neither dark nor of one albedo (it classifies its
  // pieces on the way down, and fails where a cell has no class) is tried per ray, if allowed.
  void allow_mixed_walk(bool allowed) { mixed_walk_allowed_ = allowed; }
  bool mixed_walk_failed() const { return mixed_walk_failed_; }

  // Splits the nodes listed in `pattern` (the neighbour's splits), front to back, no selection.
  // Starts from every current leaf, so a resumed ray also catches up with its neighbour.
  void presplit(const RefinementPattern& pattern) {
    std::vector<int>& todo = buffers_.todo;
    todo.clear();
    for (int n = tree_.size() - 1; n >= 0; --n)
      if (tree_.is_leaf(n)) todo.push_back(n);
    bool any = false;
    while (!todo.empty()) {
      const int leaf = todo.back();
      todo.pop_back();
      const Segment& s = segments_[tree_.node(leaf).payload];
      if (s.bottom || !tree_.node(leaf).open) continue;
      const std::uint64_t id = geo_.hierarchy().node_id(s.node);
      if (!std::binary_search(pattern.split_nodes.begin(), pattern.split_nodes.end(), id)) continue;
      const auto [f, b] = split_leaf(leaf, false);
      todo.push_back(b);
      todo.push_back(f);
      any = true;
    }
    if (any) tree_.recompute_all();
  }

  void record(RefinementPattern& pattern) const {
    pattern.split_nodes.clear();
    for (int n = 0; n < tree_.size(); ++n)
      if (!tree_.is_leaf(n))
        pattern.split_nodes.push_back(
            geo_.hierarchy().node_id(segments_[tree_.node(n).payload].node));
    std::sort(pattern.split_nodes.begin(), pattern.split_nodes.end());
  }

  void refine(const render::SpanTree::Selection& sel) {
    ++result_.refinements;
    const Segment& s = segments_[tree_.node(sel.leaf).payload];
    if (options_.transparency_walk && !s.walk_exhausted && try_walk(sel)) return;
    if (!s.bottom) {
      split_leaf(sel.leaf, true);
      return;
    }
    quadrature(sel);
  }

 private:
  render::SpanTree::Part make_part(std::uint32_t index, bool loose = false) const {
    const Segment& s = segments_[index];
    render::SpanTree::Part p;
    bool empty = false;
    p.value = loose ? geo_.loose_bounds(s, empty) : geo_.bounds(s, empty);
    p.payload = index;
    p.open = !empty;
    // Only cost-aware selection reads the weights (skipping the division when it is off).
    p.weight = s.bottom && options_.cost_aware
                   ? static_cast<float>(
                         1 / (options_.quadrature_cost * static_cast<double>(s.box.cell_count())))
                   : 1.0f;
    return p;
  }

  std::pair<int, int> split_leaf(int leaf, bool propagate) {
    Segment s = segments_[tree_.node(leaf).payload];
    const Straddle st = geo_.descend(s, bottom_cells_);
    ECHO4D_CHECK_MSG(st.straddles, "AEB split of a segment that does not cross its node plane");
    const auto [front, back] = geo_.halves(s, st, bottom_cells_);
    const auto fi = static_cast<std::uint32_t>(segments_.size());
    segments_.push_back(front);
    segments_.push_back(back);
    ++result_.splits;
    return tree_.split(leaf, make_part(fi), make_part(fi + 1), propagate);
  }

  // The transparency walk as this leaf's refinement, if it applies (Geometry::transparency_walk):
  // the node emits nothing, or its ε/σ bounds are narrow enough that their own width (which the
  // walk does not refine) fits the leaf's share of δ (share_ per cell it can cross, as
  // quadratures get it). The budget for τ's error is that share over what an error of τ costs
  // the ray, T̄_front·(r̄ + Ī_back): the segment's intensity (≤ r̄·(1 − T)) and everything behind
  // it scale with its T. A revisit asks for 16× less. The result replaces the leaf's bounds
  // (intersected with them: both enclose the value). Once a walk used only exact pieces the
  // leaf is walked no more: closed if that left it at machine precision, else refined as usual.
  bool try_walk(const render::SpanTree::Selection& sel) {
    Segment& s = segments_[tree_.node(sel.leaf).payload];
    const FieldBounds f = geo_.hierarchy().bounds(s.node, s.box);
    if (f.empty() || !(f.sigma.upper > 0)) return false;
    Geometry::WalkClass cls;
    RatioBound r{0, 0};  // bounds every piece's ratio
    if (f.emission.upper == 0) {
      cls.known = cls.dark = true;
    } else {
      if (!options_.emission_ratio) return false;
      r = geo_.hierarchy().emission_ratio(s.node);
      if (!(r.upper < kInf)) return false;
      if (Geometry::tight(r)) {
        cls.known = true;
        cls.ratio = r;
      } else if (!mixed_walk_allowed_ ||
                 !(sel.error_estimate > kMixedWalkError * options_.tolerance)) {
        // A mixed walk descends until every piece has a class, whatever the tolerance: near
        // the tolerance a few splits cost less.
        return false;
      }
    }
    // The pieces' ratio widths (at most 2^-20 of r_hi each) are not refined by the walk.
    const double share = share_ * cells_crossed_bound(geo_.line(), s.t0, s.t1);
    const double ratio_width = cls.known ? r.upper - r.lower : 0x1p-20 * r.upper;
    if (next_up(sel.front_transparency_upper * next_up(ratio_width)) > 0.5 * share) return false;
    const double weight =
        next_up(sel.front_transparency_upper * next_up(r.upper + sel.back_intensity_upper));
    double budget = weight > 0 ? 0.5 * share / weight : kInf;
    if (s.walked) budget = std::min(budget, s.last_tolerance / kRevisitFactor);
    long pieces = 0;
    bool exact = false;
    Composite c;
    const bool ok = geo_.transparency_walk(s, cls, budget, c, pieces, exact, buffers_.walk);
    result_.walked += pieces;
    if (!cls.known) {
      mixed_walk_allowed_ = false;  // one attempt per ray
      mixed_walk_failed_ = !ok;
    }
    if (!ok) return false;
    s.walked = true;
    s.walk_exhausted = exact;
    s.last_tolerance = budget;
    const Composite& current = tree_.node(sel.leaf).value;
    const auto intersect = [](render::Amended& a, const render::Amended& b) {
      const double lower = std::max(a.lower, b.lower), upper = std::min(a.upper, b.upper);
      if (!(lower <= upper)) return;  // both enclose the value, so this cannot happen
      a.lower = lower;
      a.upper = upper;
      a.estimate = std::clamp(a.estimate, lower, upper);
    };
    intersect(c.intensity, current.intensity);
    intersect(c.transparency, current.transparency);
    const bool at_floor =
        c.intensity.upper - c.intensity.lower <= kMachineFloor * std::max(1.0, c.intensity.upper) &&
        c.transparency.upper - c.transparency.lower <= kMachineFloor;
    tree_.update(sel.leaf, c, !(exact && at_floor), tree_.node(sel.leaf).weight);
    return true;
  }

  void quadrature(const render::SpanTree::Selection& sel) {
    Segment& s = segments_[tree_.node(sel.leaf).payload];
    const render::Composite& current = tree_.node(sel.leaf).value;
    render::Rule rule = options_.rule;
    double tolerance = 0;
    if (options_.leaf_precision == LeafPrecision::adaptive) {
      // The leaf's share of δ, relaxed by what is in front of it and tightened by what is
      // behind (the transparency's width multiplies the intensity behind), as cp allots it
      // (render/tolerance_share.h).
      tolerance = render::leaf_tolerance(share_, sel.front_transparency_upper,
                                         sel.back_intensity_upper, current.intensity.upper);
      if (s.last_tolerance < kInf)
        tolerance = std::min(tolerance, s.last_tolerance / kRevisitFactor);
      if (tolerance < kMachineFloor * std::max(1.0, current.intensity.upper)) tolerance = 0;
    }
    if (tolerance == 0) rule = render::Rule::power;
    const Quadrature q = integrate_bottom(geo_, s, rule, tolerance, buffers_.bottom);
    s.last_tolerance = tolerance;
    result_.quadratures += q.calls;
    result_.evaluations += q.evaluations;
    // Closed when integrated to machine precision, or when the rule could not meet its
    // tolerance (rounding is the limit; asking again would not help).
    const bool open = tolerance > 0 && q.met;
    tree_.update(sel.leaf, q.value, open, static_cast<float>(1 / options_.quadrature_cost));
  }

  Geometry geo_;
  const AebOptions& options_;
  long bottom_cells_;
  double share_;
  std::vector<Segment>& segments_;
  render::SpanTree& tree_;
  render::CertifiedRay& result_;
  AebBuffers& buffers_;
  bool mixed_walk_allowed_ = false;  // a walk of a segment of no single class may be tried
  bool mixed_walk_failed_ = false;
};

// cast_aeb on `storage`: from scratch, or (resume) continuing the refinement left in it by an
// earlier call for the same ray at a looser tolerance (then the neighbour's pattern splits the
// current leaves that it lists).
render::CertifiedRay run_aeb(const RectHierarchy& hierarchy, const render::Ray& ray,
                             const AebOptions& options, const BracketObserver* observer,
                             RefinementPattern* pattern, RayState& storage, AebBuffers& buffers,
                             bool resume) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  render::CertifiedRay none;
  const GridLine line = grid_line(hierarchy.volume(), ray);
  const BoxClip clip = clip_to_volume(hierarchy.volume(), line, ray, options.clip);
  // The refinement certifies the computed path; the allowance makes it the exact ray's.
  const GeometryAllowance allowance = allowance_of(hierarchy, line, clip);
  if (!clip.hit) {
    if (pattern) {
      pattern->split_nodes.clear();
      pattern->root_walked = false;
    }
    // Nothing certainly inside; a sliver of at most the clip's slack may be.
    const Composite c = allowance.widen(miss());
    if (observer) (*observer)(c);
    finish_bracket(none, c, options.tolerance);
    none.met = none.met || c.intensity.upper == 0;
    return none;
  }
  // Rows are coherent: a ray whose left neighbour was finished by one walk of its root is
  // likely to be too, so PCB's root bounds (two expm1 and an exp) would only be replaced.
  const bool loose_root = pattern && pattern->root_walked && options.transparency_walk && !resume;
  AebRay state(hierarchy, line_of(line), options, clip.t_enter, clip.t_exit, storage, buffers,
               resume, loose_root);
  render::SpanTree& tree = state.tree();
  // Rows are coherent: after a failed mixed walk the next few rays of the row do not try one.
  const bool wait = pattern && pattern->mixed_walk_wait > 0;
  if (wait) --pattern->mixed_walk_wait;
  state.allow_mixed_walk(options.transparency_walk && !wait);
  if (pattern && options.reuse_pattern && !pattern->split_nodes.empty()) state.presplit(*pattern);
  if (observer) (*observer)(allowance.widen(tree.total()));
  const double target = allowance.budget(options.tolerance, tree.total().intensity.upper);
  render::refine_until_met(tree, state, target, options.cost_aware, observer,
                           [&](const Composite& c) { return allowance.widen(c); });
  render::CertifiedRay r = state.result();
  finish_bracket(r, allowance.widen(tree.total()), options.tolerance);
  int leaves = 0;
  for (int n = 0; n < tree.size(); ++n) leaves += tree.is_leaf(n) ? 1 : 0;
  r.leaves = leaves;
  r.span_depth = tree.depth(buffers.depths);
  if (pattern) {
    state.record(*pattern);
    if (state.mixed_walk_failed()) pattern->mixed_walk_wait = kMixedWalkWait;
    pattern->root_walked = r.refinements == 1 && r.walked > 0 && r.met;
  }
  return r;
}

// FTB's stack entry: a segment and the composite of it and everything behind it, bounded by
// PCB (the "largest possible contribution of the unprocessed rest" is rest.intensity.upper).
struct FtbEntry {
  Segment segment;
  Composite rest;
};

}  // namespace

struct AebScratch::Impl {
  RayState ray;  // the ray's refinement (render_progressive copies it to keep it)
  AebBuffers buffers;
};
AebScratch::AebScratch() : impl_(std::make_unique<Impl>()) {}
AebScratch::~AebScratch() = default;
AebScratch::AebScratch(AebScratch&&) noexcept = default;
AebScratch& AebScratch::operator=(AebScratch&&) noexcept = default;

struct FtbScratch::Impl {
  std::vector<FtbEntry> stack;
};
FtbScratch::FtbScratch() : impl_(std::make_unique<Impl>()) {}
FtbScratch::~FtbScratch() = default;
FtbScratch::FtbScratch(FtbScratch&&) noexcept = default;
FtbScratch& FtbScratch::operator=(FtbScratch&&) noexcept = default;

render::CertifiedRay cast_aeb(const RectHierarchy& hierarchy, const render::Ray& ray,
                              const AebOptions& options, const BracketObserver* observer,
                              RefinementPattern* pattern, AebScratch* scratch) {
  std::optional<AebScratch> local;
  if (!scratch) scratch = &local.emplace();
  return run_aeb(hierarchy, ray, options, observer, pattern, scratch->impl().ray,
                 scratch->impl().buffers, false);
}

render::CertifiedRay cast_ftb(const RectHierarchy& hierarchy, const render::Ray& ray,
                              const FtbOptions& options, const BracketObserver* observer,
                              FtbScratch* scratch) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  render::CertifiedRay r;
  const GridLine line = grid_line(hierarchy.volume(), ray);
  const BoxClip clip = clip_to_volume(hierarchy.volume(), line, ray, options.clip);
  const GeometryAllowance allowance = allowance_of(hierarchy, line, clip);
  if (!clip.hit) {
    const Composite c = allowance.widen(miss());
    if (observer) (*observer)(c);
    finish_bracket(r, c, options.tolerance);
    r.met = r.met || c.intensity.upper == 0;
    return r;
  }
  const Geometry geo(hierarchy, line_of(line), options.first_order);
  std::optional<FtbScratch> local;
  if (!scratch) scratch = &local.emplace();
  std::vector<FtbEntry>& stack = scratch->impl().stack;
  stack.clear();
  const auto push = [&](const Segment& s) {
    bool empty = false;
    const Composite own = geo.bounds(s, empty);
    if (empty) return;  // skipped: I = 0, T = 1 exactly
    const Composite behind = stack.empty() ? Composite{} : stack.back().rest;
    stack.push_back({s, render::over(own, behind)});
  };
  Segment root;
  root.t0 = clip.t_enter;
  root.t1 = clip.t_exit;
  root.node = hierarchy.root();
  root.box = hierarchy.box(root.node);
  geo.descend(root, 1);
  push(root);

  Composite front;  // what has been integrated, I = 0, T = 1 to start
  const auto current = [&] {
    return stack.empty() ? front : render::over(front, stack.back().rest);
  };
  if (observer) (*observer)(allowance.widen(current()));
  const double target = allowance.budget(options.tolerance, current().intensity.upper);
  while (!stack.empty()) {
    // The rest can add at most T̄_front · Ī_rest: stop once that fits in what is left of δ.
    const double rest_bound = next_up(front.transparency.upper * stack.back().rest.intensity.upper);
    if (next_up(front.intensity.upper - front.intensity.lower + rest_bound) <= target) break;
    FtbEntry top = stack.back();
    stack.pop_back();
    ++r.refinements;
    const Straddle st = geo.descend(top.segment, 1);
    if (st.straddles) {
      const auto [f, b] = geo.halves(top.segment, st, 1);
      ++r.splits;
      push(b);
      push(f);
    } else {
      const render::SegmentResult q = geo.integrate_cell(top.segment, render::Rule::power, 0);
      ++r.quadratures;
      r.evaluations += q.evaluations;
      front = render::over(front, Composite{q.intensity, q.transparency});
    }
    if (observer) (*observer)(allowance.widen(current()));
  }
  finish_bracket(r, allowance.widen(current()), options.tolerance);
  return r;
}

render::Image render_aeb(const RectHierarchy& hierarchy, const render::Camera& camera, int width,
                         int height, const AebOptions& options, render::RenderStats* stats,
                         const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                            static_cast<std::size_t>(height));
  // Each row's pixels in order by one thread, so reuse_pattern only links pixels of the same row.
  render::for_each_row<AebScratch>(
      height, control.labelled("aeb render"), [&](int y, AebScratch& scratch) {
        RefinementPattern pattern;
        for (int x = 0; x < width; ++x)
          results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                  static_cast<std::size_t>(x)] =
              cast_aeb(hierarchy, camera.pixel_ray(x, y, width, height), options, nullptr,
                       options.reuse_pattern ? &pattern : nullptr, &scratch);
      });
  return render::certified_image(width, height, results, stats, true);
}

render::Image render_ftb(const RectHierarchy& hierarchy, const render::Camera& camera, int width,
                         int height, const FtbOptions& options, render::RenderStats* stats,
                         const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                            static_cast<std::size_t>(height));
  render::for_each_pixel_with<FtbScratch>(
      width, height, control.labelled("ftb render"), [&](int x, int y, FtbScratch& scratch) {
        results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                static_cast<std::size_t>(x)] =
            cast_ftb(hierarchy, camera.pixel_ray(x, y, width, height), options, nullptr, &scratch);
      });
  return render::certified_image(width, height, results, stats, true);
}

render::Image render_progressive(const RectHierarchy& hierarchy, const render::Camera& camera,
                                 int width, int height, const ProgressiveOptions& options,
                                 const PassCallback& on_pass,
                                 const render::RenderControl& control) {
  ECHO4D_CHECK_MSG(
      options.relative > 0 && options.start_relative >= options.relative && options.factor > 1,
      "progressive relative " << options.relative << " start " << options.start_relative
                              << " factor " << options.factor);
  // δ anchored on a certified lower bound of the brightest pixel; 0 means no pixel is
  // certifiably bright, and then the absolute tolerance of options.aeb is used throughout.
  const double unit = relative_tolerance(hierarchy.volume(), camera, width, height, 1.0,
                                         options.aeb.rule, 16, options.aeb.clip);
  const double target = unit > 0 ? options.relative * unit : options.aeb.tolerance;
  double tolerance = unit > 0 ? options.start_relative * unit : target;
  const std::size_t pixels = static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  std::vector<render::CertifiedRay> results(pixels);
  std::vector<char> done(pixels, 0);
  std::vector<std::unique_ptr<RayState>> kept(pixels);
  const std::size_t row_budget = options.resume_memory / static_cast<std::size_t>(height);
  render::Image image;
  for (int pass = 0;; ++pass) {
    AebOptions aeb = options.aeb;
    aeb.tolerance = tolerance;
    render::RenderStats pass_stats;
    long recomputed = 0, resumed = 0, quadratures = 0, refinements = 0;
    // Per-row work counters, summed after the loop (the same sums whatever the thread count).
    std::vector<long> row_recomputed(static_cast<std::size_t>(height), 0),
        row_resumed(static_cast<std::size_t>(height), 0),
        row_quadratures(static_cast<std::size_t>(height), 0),
        row_refinements(static_cast<std::size_t>(height), 0);
    render::for_each_row<AebScratch>(
        height, control.labelled("aeb pass"), [&](int y, AebScratch& work) {
          RayState& scratch = work.impl().ray;
          RefinementPattern pattern;
          std::size_t row_used = 0;  // kept bytes of this row's pixels before x
          const std::size_t row = static_cast<std::size_t>(y);
          for (int x = 0; x < width; ++x) {
            const std::size_t n = static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                                  static_cast<std::size_t>(x);
            std::unique_ptr<RayState>& state = kept[n];
            const render::CertifiedRay& old = results[n];
            if (done[n] && old.intensity.upper - old.intensity.lower <= tolerance) {
              if (state) row_used += state->memory_bytes();
              continue;
            }
            const bool resume = state != nullptr;
            RayState& storage = resume ? *state : scratch;
            const long q0 = resume ? storage.result.quadratures : 0;
            const long r0 = resume ? storage.result.refinements : 0;
            results[n] = run_aeb(hierarchy, camera.pixel_ray(x, y, width, height), aeb, nullptr,
                                 aeb.reuse_pattern ? &pattern : nullptr, storage,
                                 work.impl().buffers, resume);
            done[n] = 1;
            ++row_recomputed[row];
            row_resumed[row] += resume ? 1 : 0;
            row_quadratures[row] += results[n].quadratures - q0;
            row_refinements[row] += results[n].refinements - r0;
            // Keep the refinement while a later pass may need it (wider than the target and still
            // refinable; a missed ray has width 0) and the row's share of the budget allows.
            const bool more = results[n].intensity.upper - results[n].intensity.lower > target &&
                              storage.tree.any_open();
            if (more && !resume) state = std::make_unique<RayState>(scratch);
            if (more && row_used + state->memory_bytes() <= row_budget) {
              row_used += state->memory_bytes();
            } else {
              state.reset();
            }
          }
        });
    for (int y = 0; y < height; ++y) {
      const std::size_t row = static_cast<std::size_t>(y);
      recomputed += row_recomputed[row];
      resumed += row_resumed[row];
      quadratures += row_quadratures[row];
      refinements += row_refinements[row];
    }
    image = render::certified_image(width, height, results, &pass_stats, true);
    // This pass's work (the image's statistics describe the current results).
    pass_stats.rays = recomputed;
    pass_stats.resumed = resumed;
    pass_stats.quadratures = quadratures;
    pass_stats.refinements = refinements;
    pass_stats.unmet_pixels = 0;
    for (const render::CertifiedRay& r : results)
      pass_stats.unmet_pixels += r.intensity.upper - r.intensity.lower <= tolerance ? 0 : 1;
    const bool last = tolerance <= target;
    if (on_pass && !on_pass(image, pass, tolerance, pass_stats)) break;
    if (last) break;
    tolerance = std::max(target, tolerance / options.factor);
  }
  return image;
}

}  // namespace echo4d::recon
