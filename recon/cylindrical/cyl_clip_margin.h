// The clip's uncertainty on the cylindrical grid, one home for cylcp and cylaeb: the exact ray
// may hold up to `slack` (2·CylClip::t_error) more or less of the volume than the clipped part,
// at either end (outside, σ = ε = 0). Internal to recon/cylindrical.
//
// estimate() is the part of the tolerance both casters set aside for it. widen() is cylaeb's
// widening; cylcp's (cyl_raycast.cpp) applies the same bounds but also rounds outward where a
// factor is exactly 1 or a term exactly 0 (σ_max = 0 or ε_max = 0), so its intervals can differ
// from widen()'s by an ulp there: it keeps its own arithmetic so its results stay as they were.
#pragma once

#include <algorithm>
#include <cmath>

#include "render/compositing.h"
#include "render/float_bits.h"
#include "render/interval.h"

namespace echo4d::recon {

struct CylClipMargin {
  double slack = 0;
  double sigma_max = 0, emission_max = 0;

  // A bound of what the slack can change the intensity by (part of the tolerance).
  double estimate(double length) const {
    if (emission_max == 0) return 0;
    return emission_max * slack +
           (sigma_max == 0 ? 0.0 : std::expm1(sigma_max * slack)) * emission_max * (length + slack);
  }

  // A front or back sliver of length <= slack adds at most ε_max·slack and changes the
  // attenuation of the rest by a factor within e^{±σ_max·slack}.
  render::Composite widen(const render::Composite& c) const {
    if (slack == 0) return c;
    render::Composite out = c;
    const double depth = sigma_max == 0 ? 0.0 : render::next_up(sigma_max * slack);
    const double grow = depth == 0 ? 1.0 : render::exp(render::Interval(depth)).hi();
    const double shrink = depth == 0 ? 1.0 : render::exp(render::Interval(-depth)).lo();
    const double extra = emission_max == 0 ? 0.0 : render::next_up(emission_max * slack);
    // Factors of exactly 1 and terms of exactly 0 change nothing (and must not round outward:
    // an empty ray stays exactly I = 0, T = 1).
    if (grow != 1) {
      out.intensity.upper = render::next_up(out.intensity.upper * grow);
      out.transparency.upper = std::min(1.0, render::next_up(out.transparency.upper * grow));
    }
    if (shrink != 1) {
      out.intensity.lower = render::next_down(out.intensity.lower * shrink);
      out.transparency.lower = std::max(0.0, render::next_down(out.transparency.lower * shrink));
    }
    if (extra > 0) {
      out.intensity.upper = render::next_up(out.intensity.upper + extra);
      out.intensity.lower = render::next_down(out.intensity.lower - extra);
    }
    out.intensity.lower = std::max(0.0, out.intensity.lower);
    return out;
  }
};

}  // namespace echo4d::recon
