// The segment bounds and cell quadrature of the rectilinear AEB/FTB refinement (internal; see
// rect_aeb_geometry.h). Inline, in a header of their own: they run once per refinement step,
// and as calls into another translation unit (there is no LTO) they cost the rectilinear AEB
// 5-9% on the bone and density scenes (docs/results/architecture.md).
#pragma once

#include <algorithm>
#include <cmath>

#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/interval.h"
#include "render/rounding_margins.h"

namespace echo4d::recon::rect_aeb_detail {

inline Composite Geometry::bounds(const Segment& s, bool& empty) const {
  const FieldBounds f = h_.bounds(s.node, s.box);
  empty = f.empty();
  if (empty) return Composite{};
  Composite c;
  if (f.emission.upper == 0) {  // no emission: I = 0 exactly
    c.transparency = render::constant_transparency(f.sigma, s.t1 - s.t0);
  } else {
    c = render::constant_bounds(f.sigma, f.emission, s.t1 - s.t0);
  }
  // I and T are bounded separately, so a tighter T from the first-order model of σ can
  // replace PCB's T alone (PCB's I stays valid).
  if (first_order_ && f.sigma.upper > f.sigma.lower)
    tighten_transparency(s, f.sigma.upper - f.sigma.lower, c.transparency);
  // After T's tightening: the ratio bound is as tight as the T it uses. Not for bottom
  // segments (≤ 2^whole_levels cells) with inherited σ models: where they matter they get a
  // quadrature anyway, and the look-up there cost 3–5% at tight tolerances (measured in
  // interleaved runs). With their own models (implicit_models) their T can be tight, and the
  // ratio then spares quadratures.
  if (emission_ratio_ && (!s.bottom || own_models_) && f.emission.upper > 0 &&
      ratio_may_tighten(f, c))
    tighten_intensity(h_.emission_ratio(s.node), c);
  return c;
}

inline Composite Geometry::loose_bounds(const Segment& s, bool& empty) const {
  const FieldBounds f = h_.bounds(s.node, s.box);
  empty = f.empty();
  if (empty) return Composite{};
  const double length = next_up((s.t1 - s.t0) * (1 + render::kLengthMargin));
  const double upper = next_up(f.emission.upper * length);
  Composite c;
  c.transparency = {0.0, 0.5, 1.0};
  c.intensity = {0.0, 0.5 * upper, upper};
  return c;
}

inline bool Geometry::ratio_may_tighten(const FieldBounds& f, const Composite& c) {
  if (!(f.sigma.upper > 0)) return false;  // σ = 0: no finite ratio
  const double absorbed_max = 1 - c.transparency.lower, absorbed_min = 1 - c.transparency.upper;
  const bool both = f.sigma.lower > 0;  // else εmin/σmin says nothing
  const bool upper = f.emission.upper * absorbed_max < c.intensity.upper * f.sigma.upper &&
                     (!both || f.emission.lower * absorbed_max < c.intensity.upper * f.sigma.lower);
  const bool lower = f.emission.upper * absorbed_min > c.intensity.lower * f.sigma.upper &&
                     (!both || f.emission.lower * absorbed_min > c.intensity.lower * f.sigma.lower);
  return upper || lower;
}

inline void Geometry::tighten_intensity(const RatioBound& r, Composite& c) {
  render::Amended& i = c.intensity;
  const render::Amended& t = c.transparency;
  double lower = i.lower, upper = i.upper;
  if (r.upper < kInf) upper = std::min(upper, next_up(r.upper * next_up(1 - t.lower)));
  if (r.lower > 0 && r.lower < kInf)
    lower = std::max(lower, render::next_down(r.lower * render::next_down(1 - t.upper)));
  if (!(lower <= upper)) return;  // both enclose I, so this cannot happen; keep PCB's
  i.lower = lower;
  i.upper = upper;
  i.estimate = std::clamp(i.estimate, lower, upper);
}

inline void Geometry::tighten_transparency(const Segment& s, double sigma_range,
                                    render::Amended& t) const {
  LinearBound lb = h_.linear_sigma(s.node);
  // implicit_models: a node below the stored depths fits its own model only where the
  // inherited one is too loose to be used (fitting costs two passes over its samples).
  if (own_models_ && lb.valid && !(4 * lb.deviation < sigma_range))
    lb = h_.linear_sigma(s.node, s.box);
  if (!lb.valid || !(4 * lb.deviation < sigma_range)) return;
  const DepthBound d = affine_depth(s, lb);
  const render::Interval e = render::exp(render::Interval(-d.upper, -d.lower));
  const double lower = std::max(t.lower, e.lo()), upper = std::min({t.upper, e.hi(), 1.0});
  if (!(lower <= upper)) return;  // both enclose T, so this cannot happen; keep PCB's
  t.lower = lower;
  t.upper = upper;
  t.estimate = std::clamp(std::exp(-d.estimate), t.lower, t.upper);
}

inline render::SegmentResult Geometry::integrate_cell(const Segment& s, render::Rule rule,
                                               double tolerance) const {
  const std::array<int, 3>& c = s.box.lo;
  const render::CellValues values = h_.volume().cell_unchecked(c[0], c[1], c[2]);
  const Eigen::Vector3d corner(c[0], c[1], c[2]);
  const Eigen::Vector3d from = (line_.g0 + s.t0 * line_.dg - corner).cwiseMax(0.0).cwiseMin(1.0);
  const Eigen::Vector3d to = (line_.g0 + s.t1 * line_.dg - corner).cwiseMax(0.0).cwiseMin(1.0);
  return render::integrate_segment(values, from, to, s.t1 - s.t0, rule, tolerance);
}

}  // namespace echo4d::recon::rect_aeb_detail
