#include "recon/cylindrical/cyl_aeb.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <numeric>
#include <optional>
#include <vector>

#include "recon/cylindrical/cyl_clip_margin.h"
#include "recon/cylindrical/cyl_piece.h"
#include "recon/cylindrical/cyl_traversal.h"
#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/image_driver.h"
#include "render/interval.h"
#include "render/span_tree.h"
#include "render/tolerance_share.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

using render::Composite;
using render::next_down;
using render::next_up;

constexpr double kU = std::numeric_limits<double>::epsilon() / 2;  // unit roundoff
constexpr double kInf = std::numeric_limits<double>::infinity();

// As rect_aeb's adaptive leaves: below this tolerance (relative to the leaf's intensity bound)
// a leaf asks no more and is closed; a revisited leaf asks at least this much more than last.
constexpr double kMachineFloor = render::kLeafToleranceFloor;
constexpr double kRevisitFactor = 16;

// One segment [t0, t1] of the ray and the smallest node known to contain it.
struct Segment {
  double t0 = 0, t1 = 0;
  HierarchyNode node;
  CellBox box;
  bool cell = false;
  double last_tolerance = kInf;  // adaptive leaves: tolerance of the last quadrature
};

// The split surfaces of the hierarchy along one ray p(t) = o + t·d.
class Surfaces {
 public:
  Surfaces(const CylHierarchy& h, const render::Ray& ray, double t_max)
      : h_(h), g_(h.grid()), o_(ray.origin), d_(ray.direction) {
    a_ = d_.x() * d_.x() + d_.z() * d_.z();
    scale_ = o_.cwiseAbs().maxCoeff() + std::fabs(t_max) * d_.cwiseAbs().maxCoeff();
    if (a_ > 0) {
      t_star_ = -(o_.x() * d_.x() + o_.z() * d_.z()) / a_;
      const double qx = o_.x() + t_star_ * d_.x(), qz = o_.z() + t_star_ * d_.z();
      rho_star_ = std::hypot(qx, qz);
    }
    // A ray within this distance of the axis may lie (within rounding) in the plane of a
    // half-plane and pass the axis there, jumping by π in φ without a computable crossing: its
    // closest approach is then a crossing candidate too.
    axis_radius_ = 64 * kU * scale_ / g_.dphi();
  }

  const CylHierarchy& hierarchy() const { return h_; }

  // The first crossing of the split surface strictly inside (t0, t1), or inf.
  double first_crossing(const CylHierarchy::Split& split, const CellBox& box, double t0,
                        double t1) const {
    double best = kInf;
    const auto consider = [&](double t) {
      if (t > t0 && t < t1 && t < best) best = t;
    };
    switch (split.axis) {
      case 0: {
        // ρ(t)² = a (t − t*)² + ρ*²: around the closest approach, no cancellation.
        const double rm = g_.r(split.plane);
        if (a_ > 0 && rm >= rho_star_) {
          const double offset = std::sqrt((rm - rho_star_) * (rm + rho_star_) / a_);
          consider(t_star_ - offset);
          consider(t_star_ + offset);
        }
        break;
      }
      case 1:
        if (d_.y() != 0) consider((g_.y(split.plane) - o_.y()) / d_.y());
        break;
      default:
        consider(half_plane(split.plane));
        // The whole turn: the children also meet at the half-plane of sample 0.
        if (box.lo[2] == 0 && box.hi[2] == g_.nphi) consider(half_plane(0));
        if (a_ > 0 && rho_star_ <= axis_radius_) consider(t_star_);
        break;
    }
    return best;
  }

  // The child of `split` holding the point at t (in case of doubt from rounding, the nearer).
  HierarchyNode child_at(const CylHierarchy::Split& split, const CellBox& box, double t) const {
    const Eigen::Vector3d q = o_ + t * d_;
    switch (split.axis) {
      case 0:
        return std::hypot(q.x(), q.z()) / g_.dr < split.plane ? split.low : split.high;
      case 1:
        return (q.y() - g_.y0) / g_.dy < split.plane ? split.low : split.high;
      default: {
        const double p = g_.to_index(0, g_.y0, std::atan2(q.z(), q.x())).z();
        const double low = circular_distance(p, box.lo[2], split.plane);
        const double high = circular_distance(p, split.plane, box.hi[2]);
        return low <= high ? split.low : split.high;  // a tie is on the boundary: either
      }
    }
  }

  // Descends `s` into children while it lies in one child; returns the first crossing of the
  // node's split surface inside it (inf when it reached a cell).
  double descend(Segment& s) const {
    s.box = h_.box(s.node);
    while (!s.box.is_cell()) {
      const CylHierarchy::Split split = h_.split(s.node);
      if (split.has_high) {
        const double t = first_crossing(split, s.box, s.t0, s.t1);
        if (t < kInf) {
          s.cell = false;
          return t;
        }
        s.node = child_at(split, s.box, 0.5 * (s.t0 + s.t1));
      } else {
        s.node = split.low;
      }
      s.box = h_.box(s.node);
    }
    s.cell = true;
    return kInf;
  }

  // The two parts of `s` at its node's first crossing t, each descended as far as it goes.
  // The front part has no crossing of that surface left, so it goes at least one level down;
  // the back part has one crossing fewer. Refinement therefore terminates.
  std::pair<Segment, Segment> halves(const Segment& s, double t) const {
    Segment f, b;
    f.t0 = s.t0;
    f.t1 = t;
    b.t0 = t;
    b.t1 = s.t1;
    f.node = b.node = s.node;
    descend(f);
    descend(b);
    return {f, b};
  }

 private:
  // Where the ray meets the half-plane φ = φ_m (x cos φ_m + z sin φ_m >= 0 up to rounding of
  // the point), or inf. A line meets the plane through the axis at most once; where it meets the
  // opposite half-plane it is no crossing between the children.
  double half_plane(int m) const {
    const auto [c, s] = h_.phi_direction(m);
    const double denominator = d_.z() * c - d_.x() * s;
    if (denominator == 0) return kInf;
    const double t = (o_.x() * s - o_.z() * c) / denominator;
    if (!std::isfinite(t)) return kInf;
    const Eigen::Vector3d q = o_ + t * d_;
    const double side = q.x() * c + q.z() * s;
    const double slack =
        64 * kU * (o_.cwiseAbs().maxCoeff() + std::fabs(t) * d_.cwiseAbs().maxCoeff());
    return side >= -slack ? t : kInf;
  }

  // Distance in index units from p to the arc [a, b) of the circle of nphi cells.
  double circular_distance(double p, int a, int b) const {
    if (p >= a && p < b) return 0;
    const double n = g_.nphi;
    const auto mod = [n](double x) {
      const double m = std::fmod(x, n);
      return m < 0 ? m + n : m;
    };
    return std::min(mod(a - p), mod(p - b));
  }

  const CylHierarchy& h_;
  const grid::CylindricalGrid& g_;
  Eigen::Vector3d o_, d_;
  double a_ = 0, t_star_ = 0, rho_star_ = kInf, scale_ = 0, axis_radius_ = 0;
};

using render::intersect;

}  // namespace

struct CylAebScratch::Impl {
  std::vector<Segment> segments;  // span-tree payloads index them
  render::SpanTree tree;
  CylPieceScratch piece;
  std::vector<int> depths;  // SpanTree::depth's
};
CylAebScratch::CylAebScratch() : impl_(std::make_unique<Impl>()) {}
CylAebScratch::~CylAebScratch() = default;
CylAebScratch::CylAebScratch(CylAebScratch&&) noexcept = default;
CylAebScratch& CylAebScratch::operator=(CylAebScratch&&) noexcept = default;

namespace {

class CylAebRay {
 public:
  CylAebRay(const CylField& field, const CylHierarchy& h, const render::Ray& ray, double t_enter,
            double t_exit, double target, CylAebScratch::Impl& scratch)
      : field_(field),
        surfaces_(h, ray, t_exit),
        geometry_(ray),
        target_(target),
        segments_(scratch.segments),
        tree_(scratch.tree),
        piece_scratch_(scratch.piece) {
    segments_.clear();
    Segment root;
    root.t0 = t_enter;
    root.t1 = t_exit;
    root.node = h.root();
    surfaces_.descend(root);
    segments_.push_back(root);
    const render::SpanTree::Part part = make_part(0);
    tree_.reset(part.value, 0, part.open);
  }

  render::SpanTree& tree() { return tree_; }
  render::CertifiedRay& result() { return result_; }

  void refine(const render::SpanTree::Selection& sel) {
    ++result_.refinements;
    if (!segments_[tree_.node(sel.leaf).payload].cell) {
      split_leaf(sel.leaf);
    } else {
      quadrature(sel);
    }
  }

 private:
  render::SpanTree::Part make_part(std::uint32_t index) const {
    const Segment& s = segments_[index];
    render::SpanTree::Part p;
    p.payload = index;
    const FieldBounds f = surfaces_.hierarchy().bounds(s.node);
    p.open = !f.empty();
    if (!p.open) return p;  // Composite{}: I = 0, T = 1 exactly
    p.value = render::constant_bounds(f.sigma, f.emission, s.t1 - s.t0);
    if (f.emission.upper == 0) p.value.intensity = {0, 0, 0};
    // No absorption: T = e^0 = 1 exactly (the outward exp would lose ulps per piece).
    if (f.sigma.upper == 0) p.value.transparency = {1, 1, 1};
    return p;
  }

  void split_leaf(int leaf) {
    Segment s = segments_[tree_.node(leaf).payload];
    const double t = surfaces_.descend(s);
    ECHO4D_CHECK_MSG(t < kInf, "cylaeb split of a segment that does not cross its node surface");
    const auto [front, back] = surfaces_.halves(s, t);
    const auto fi = static_cast<std::uint32_t>(segments_.size());
    segments_.push_back(front);
    segments_.push_back(back);
    ++result_.splits;
    const render::SpanTree::Part f = make_part(fi), b = make_part(fi + 1);
    non_empty_leaves_ += (f.open ? 1 : 0) + (b.open ? 1 : 0) - 1;
    tree_.split(leaf, f, b);
  }

  void quadrature(const render::SpanTree::Selection& sel) {
    Segment& s = segments_[tree_.node(sel.leaf).payload];
    const Composite current = tree_.node(sel.leaf).value;
    const double floor = kMachineFloor * std::max(1.0, current.intensity.upper);
    // The leaf's share of δ, relaxed by what is in front of it and tightened by what is behind,
    // as rect_aeb allots it.
    // n: the non-empty leaves of the current partition (measured ~15% faster than a bound on
    // the cells the ray crosses, which made leaves ~10× tighter than needed; a leaf that turns
    // out too loose is revisited).
    const double n = static_cast<double>(std::max(1L, non_empty_leaves_));
    double tolerance = render::leaf_tolerance(target_ / n, sel.front_transparency_upper,
                                              sel.back_intensity_upper, current.intensity.upper);
    if (s.last_tolerance < kInf) tolerance = std::min(tolerance, s.last_tolerance / kRevisitFactor);
    const bool last = !(tolerance > floor);
    if (last) tolerance = floor;
    const render::SegmentResult r =
        integrate_cyl_piece(field_, geometry_, s.box.lo, s.t0, s.t1, tolerance, &piece_scratch_);
    s.last_tolerance = tolerance;
    ++result_.quadratures;
    result_.evaluations += r.evaluations;
    // The node's PCB bounds and the leaf's are enclosures of the same value.
    const Composite value{intersect(r.intensity, current.intensity),
                          intersect(r.transparency, current.transparency)};
    tree_.update(sel.leaf, value, !last && r.met);
  }

  const CylField& field_;
  Surfaces surfaces_;
  CylRayGeometry geometry_;
  double target_;
  long non_empty_leaves_ = 1;
  std::vector<Segment>& segments_;
  render::SpanTree& tree_;
  CylPieceScratch& piece_scratch_;
  render::CertifiedRay result_;
};

}  // namespace

render::CertifiedRay cast_cylaeb(const CylField& field, const CylHierarchy& hierarchy,
                                 const render::Ray& ray, const CylAebOptions& options,
                                 const BracketObserver* observer, CylAebScratch* scratch) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  ECHO4D_CHECK_MSG(field.grid() == hierarchy.grid(), "cylaeb: field and hierarchy grids differ");
  const CylClip clip = clip_to_cylinder(field.grid(), ray, options.clip);
  CylClipMargin margin{2 * clip.t_error, field.sigma_max(), field.emission_max()};
  render::CertifiedRay r;
  if (!clip.hit) {
    // Nothing certainly inside; a sliver of at most `slack` may be.
    const Composite c = margin.widen(Composite{});
    if (observer) (*observer)(c);
    finish_bracket(r, c, options.tolerance);
    r.met = r.met || c.intensity.upper == 0;
    return r;
  }
  const double target =
      options.tolerance * (1 - 1e-9) - 2 * margin.estimate(clip.t_exit - clip.t_enter);
  std::optional<CylAebScratch> local;
  if (!scratch) scratch = &local.emplace();
  CylAebRay state(field, hierarchy, ray, clip.t_enter, clip.t_exit, std::max(target, 0.0),
                  scratch->impl());
  render::SpanTree& tree = state.tree();
  if (observer) (*observer)(margin.widen(tree.total()));
  // target <= 0: the clip's own uncertainty exceeds the tolerance; refining cannot help.
  if (target > 0)
    render::refine_until_met(tree, state, target, false, observer,
                             [&](const Composite& c) { return margin.widen(c); });
  r = state.result();
  finish_bracket(r, margin.widen(tree.total()), options.tolerance);
  long leaves = 0;
  for (int n = 0; n < tree.size(); ++n) leaves += tree.is_leaf(n) ? 1 : 0;
  r.leaves = leaves;
  r.span_depth = tree.depth(scratch->impl().depths);
  return r;
}

std::vector<CylAebPiece> cylaeb_partition(const CylHierarchy& hierarchy, const render::Ray& ray,
                                          int max_depth) {
  std::vector<CylAebPiece> out;
  const CylClip clip = clip_to_cylinder(hierarchy.grid(), ray);
  if (!clip.hit) return out;
  const Surfaces surfaces(hierarchy, ray, clip.t_exit);
  std::vector<Segment> stack(1);
  stack[0].t0 = clip.t_enter;
  stack[0].t1 = clip.t_exit;
  stack[0].node = hierarchy.root();
  while (!stack.empty()) {
    Segment s = stack.back();
    stack.pop_back();
    const double t = s.node.depth < max_depth ? surfaces.descend(s) : kInf;
    if (t < kInf && s.node.depth < max_depth) {
      const auto [front, back] = surfaces.halves(s, t);
      stack.push_back(back);
      stack.push_back(front);
    } else {
      out.push_back({s.t0, s.t1, s.node});
    }
  }
  return out;
}

render::Image render_cylaeb(const CylField& field, const CylHierarchy& hierarchy,
                            const render::Camera& camera, int width, int height,
                            const CylAebOptions& options, render::RenderStats* stats,
                            const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                            static_cast<std::size_t>(height));
  render::for_each_pixel_with<CylAebScratch>(
      width, height, control.labelled("cylaeb render"), [&](int x, int y, CylAebScratch& scratch) {
        results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                static_cast<std::size_t>(x)] =
            cast_cylaeb(field, hierarchy, camera.pixel_ray(x, y, width, height), options, nullptr,
                        &scratch);
      });
  return render::certified_image(width, height, results, stats, true);
}

double cyl_relative_tolerance(const CylField& field, const CylHierarchy& hierarchy,
                              const render::Camera& camera, int width, int height, double relative,
                              int candidates) {
  ECHO4D_CHECK(relative > 0 && std::isfinite(relative) && candidates > 0);
  // Candidates from a cheap cylpc pass; each certified by cylaeb at 1% of its cylpc value.
  const render::Image coarse =
      render_cylpc(field, camera, width, height, render::PcOptions{field.grid().dr});
  return render::anchored_tolerance(
      coarse, camera, relative,
      [&](const render::Ray& ray, double quick) {
        return cast_cylaeb(field, hierarchy, ray, CylAebOptions{0.01 * quick}).intensity.lower;
      },
      candidates);
}

}  // namespace echo4d::recon
