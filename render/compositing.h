// Front-to-back compositing of emission-absorption segments on amended intervals (thesis §2.1,
// §5.2): [I_f, T_f] over [I_b, T_b] = [I_f + T_f·I_b, T_f·T_b]. The interval parts use the
// outward-rounded Interval arithmetic, so a composite of certified enclosures is a certified
// enclosure; the estimates use plain scalar arithmetic (the best single guess, thesis's
// "amended" part). Intensities are >= 0 and transparencies lie in [0, 1] exactly, so bounds are
// clipped to those ranges (clipping never excludes the exact value and keeps widths honest).
#pragma once

#include <algorithm>

#include "render/amended.h"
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

// In-place front-to-back accumulation: `accumulated` is everything nearer the eye.
inline void composite_behind(Composite& accumulated, const Composite& next) {
  accumulated = over(accumulated, next);
}

}  // namespace echo4d::render
