// Front-to-back compositing of emission-absorption segments on amended intervals (thesis §2.1,
// §5.2): [I_f, T_f] over [I_b, T_b] = [I_f + T_f·I_b, T_f·T_b]. The interval parts use the
// outward-rounded Interval arithmetic, so a composite of certified enclosures is a certified
// enclosure; the estimates use plain scalar arithmetic (the best single guess, thesis's
// "amended" part). Intensities are >= 0 and transparencies lie in [0, 1] exactly, so bounds are
// clipped to those ranges (clipping never excludes the exact value and keeps widths honest).
#pragma once

#include <algorithm>

#include "render/amended.h"
#include "render/float_bits.h"
#include "render/interval.h"

namespace echo4d::render {

// The intensity and transparency of a contiguous piece of a ray.
struct Composite {
  Amended intensity{0, 0, 0};
  Amended transparency{1, 1, 1};
};

inline Interval interval_of(const Amended& a) {
  return Interval(a.lower, a.upper);
}

// `front` over `back`: the composite of two adjacent pieces, front one nearer the eye.
inline Composite over(const Composite& front, const Composite& back) {
  const Interval front_t = interval_of(front.transparency);
  const Interval intensity = interval_of(front.intensity) + front_t * interval_of(back.intensity);
  const Interval transparency = front_t * interval_of(back.transparency);
  Composite out;
  out.intensity = {std::max(0.0, intensity.lo()),
                   front.intensity.estimate + front.transparency.estimate * back.intensity.estimate,
                   intensity.hi()};
  out.transparency = {std::max(0.0, transparency.lo()),
                      front.transparency.estimate * back.transparency.estimate,
                      std::min(1.0, transparency.hi())};
  return out;
}

// over() specialised to non-negative bounds, the certified casters' per-segment and per-node
// compositing: with every factor >= 0 rounded products are monotone, so the smallest of
// Interval::operator*'s four products is lower·lower and the largest upper·upper (two products
// and roundings instead of eight). Requires front's bounds >= 0 and back's upper bounds >= 0;
// back's lower bounds are clamped at 0 (the exact values are >= 0). The uppers may be +inf only
// where no 0·inf product arises (else NaN; over() handles that case).
// Bounds: at least as tight as over() and equal to it bit for bit, except that an intensity
// lower bound below 2^-1020 may come out one step (2^-1074 or 2^-1073) tighter: over() adds the
// −2^-1074 of next_down(0) where this adds 0, which changes a sum only below 2^-1020, where
// the ulp is at most twice 2^-1074 (a tie there rounds to even either way). Both are certified.
inline Composite over_nonnegative(const Composite& front, const Composite& back) {
  const Amended& fi = front.intensity;
  const Amended& ft = front.transparency;
  const Amended& bi = back.intensity;
  const Amended& bt = back.transparency;
  const double bi_lower = std::max(0.0, bi.lower);
  const double bt_lower = std::max(0.0, bt.lower);
  Composite out;
  out.intensity = {down_nonnegative(fi.lower + down_nonnegative(ft.lower * bi_lower)),
                   fi.estimate + ft.estimate * bi.estimate,
                   up_nonnegative(fi.upper + up_nonnegative(ft.upper * bi.upper))};
  out.transparency = {down_nonnegative(ft.lower * bt_lower), ft.estimate * bt.estimate,
                      std::min(1.0, up_nonnegative(ft.upper * bt.upper))};
  return out;
}

// In-place front-to-back accumulation: `accumulated` is everything nearer the eye.
inline void composite_behind(Composite& accumulated, const Composite& next) {
  accumulated = over(accumulated, next);
}

}  // namespace echo4d::render
