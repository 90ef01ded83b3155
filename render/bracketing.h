// What the bracketing casters (aeb, ftb on the rectilinear hierarchy; cylaeb on the cylindrical
// one) share about a ray's answer: the observer every refinement step reports to, and how the
// final composite becomes a CertifiedRay.
#pragma once

#include <algorithm>
#include <functional>

#include "render/compositing.h"
#include "render/ray_result.h"
#include "render/span_tree.h"

namespace echo4d::render {

// Called with the ray's current composite after the initial bounds and after every refinement
// (tests check that every intermediate interval encloses the reference).
using BracketObserver = std::function<void(const Composite&)>;

// The bracketing loop of every adaptive-error-bracketing caster (aeb on the rectilinear
// hierarchy, cylaeb on the cylindrical one; thesis §5.2): while the ray's composite is wider
// than `target` and some leaf can still be refined, refine the leaf the span tree selects (the
// one whose refinement can narrow the total most; `weighted`: per unit of estimated cost). The
// refiner splits or integrates that leaf and updates the tree. The observer gets every
// intermediate composite, widened (`widen`) as the final one will be.
template <class Refiner, class Widen>
void refine_until_met(SpanTree& tree, Refiner& refiner, double target, bool weighted,
                      const BracketObserver* observer, const Widen& widen) {
  while (!(tree.total().intensity.upper - tree.total().intensity.lower <= target) &&
         tree.any_open()) {
    refiner.refine(tree.select(weighted));
    if (observer) (*observer)(widen(tree.total()));
  }
}

// Fills r's intervals from the ray's final composite (estimates clamped into their intervals)
// and `met` (intensity width <= tolerance).
inline void finish_bracket(CertifiedRay& r, const Composite& c, double tolerance) {
  r.intensity = c.intensity;
  r.transparency = c.transparency;
  r.intensity.estimate = std::clamp(r.intensity.estimate, r.intensity.lower, r.intensity.upper);
  r.transparency.estimate =
      std::clamp(r.transparency.estimate, r.transparency.lower, r.transparency.upper);
  r.met = r.intensity.upper - r.intensity.lower <= tolerance;
}

}  // namespace echo4d::render
