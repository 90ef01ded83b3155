// The one answer type of every certified ray and pixel (cp, aeb, ftb, cylcp, cylaeb, cylmip) and
// the one statistics type of every image. Each caster fills the counters that describe its work
// and leaves the others 0; the driver and the front ends read them without knowing the method.
#pragma once

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/amended.h"

namespace echo4d::render {

struct CertifiedRay {
  Amended intensity;              // lower <= exact <= upper, estimate inside (cylmip: the maximum)
  Amended transparency{1, 1, 1};  // of the whole ray through the volume (cylmip: unused)
  bool met = false;               // intensity.upper − intensity.lower <= the tolerance asked
  long quadratures = 0;           // rule applications (cylcp: integrated pieces; cylmip: bound
                                  // evaluations)
  long segments = 0;              // traversal cell segments visited (cp, cylcp, cylmip)
  long refinements = 0;           // refine steps: splits and quadrature steps (aeb, ftb, cylaeb)
  long splits = 0;                // segment splits / descents into a child node
  long leaves = 0;                // segments of the final partition (aeb)
  long evaluations = 0;           // summed rule evaluations (cylcp: model builds and bounds too)
  long corner_bounded = 0;        // cp: segments bounded by PCB from their corners
  long walked = 0;                // aeb: pieces bounded by transparency walks
  int span_depth = 0;             // aeb: depth of the final span tree
  bool terminated_early = false;  // cp, cylcp: the back part bounded instead of integrated
};

// The answer as it may leave echo4d (every image's pixels, every `echo4d ray` line): a bound
// that is NaN says nothing, so it becomes the widest honest one (intensity [0, +inf),
// transparency [0, 1]); a bound that is not finite or an estimate that is NaN makes the ray
// unmet; the estimate is kept inside the bounds. A finite, ordered answer is returned as it was.
inline CertifiedRay honest(CertifiedRay r) {
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const bool finite = std::isfinite(r.intensity.lower) && std::isfinite(r.intensity.upper) &&
                      !std::isnan(r.intensity.estimate) && !std::isnan(r.transparency.lower) &&
                      !std::isnan(r.transparency.upper) && !std::isnan(r.transparency.estimate);
  if (finite) return r;
  r.met = false;
  if (!(r.intensity.lower >= 0)) r.intensity.lower = 0;  // NaN (or −inf)
  if (std::isnan(r.intensity.upper) || r.intensity.upper < r.intensity.lower)
    r.intensity.upper = kInf;
  if (std::isnan(r.intensity.estimate)) r.intensity.estimate = r.intensity.lower;
  r.intensity.estimate = std::clamp(r.intensity.estimate, r.intensity.lower, r.intensity.upper);
  if (!(r.transparency.lower >= 0)) r.transparency.lower = 0;
  if (!(r.transparency.upper <= 1) || r.transparency.upper < r.transparency.lower)
    r.transparency.upper = 1;
  if (std::isnan(r.transparency.estimate)) r.transparency.estimate = r.transparency.lower;
  r.transparency.estimate =
      std::clamp(r.transparency.estimate, r.transparency.lower, r.transparency.upper);
  return r;
}

struct RenderStats {
  long rays = 0;  // certified rays cast
  long quadratures = 0;
  long segments = 0;
  long refinements = 0;
  long splits = 0;
  long walked = 0;
  long resumed = 0;            // progressive: pixels of the pass that continued a kept state
  long unmet_pixels = 0;       // pixels whose interval is wider than the tolerance
  double widest_error = 0;     // max (upper − lower) over pixels
  double brightest_lower = 0;  // max lower bound over pixels

  // Counts one pixel's ray (every field but `resumed`).
  void add(const CertifiedRay& r) {
    ++rays;
    quadratures += r.quadratures;
    segments += r.segments;
    refinements += r.refinements;
    splits += r.splits;
    walked += r.walked;
    unmet_pixels += r.met ? 0 : 1;
    widest_error = std::max(widest_error, r.intensity.upper - r.intensity.lower);
    brightest_lower = std::max(brightest_lower, r.intensity.lower);
  }
};

}  // namespace echo4d::render
