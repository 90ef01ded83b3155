// The uncertified piecewise-constant march shared by `pc` (rectilinear,
// recon/rectilinear/rect_raycast.h) and `cylpc` (cylindrical, recon/cylindrical/cyl_raycast.h):
// fixed world steps of `step` from the entry point, the last one shortened to end exactly at the
// exit, each sampled at its midpoint and composited front to back with the step's exact integral
// for those constants, (ε/σ)(1 − e^{−σS}).
//
// Empty-space skipping (StepMarch::march_span): a caller that knows where the data is exactly
// zero (an occupancy grid: recon/rectilinear/rect_occupancy.h, recon/cylindrical/cyl_occupancy.h)
// marches only the steps overlapping the other parts. A skipped step would have sampled σ = ε = 0
// exactly, added exactly 0 to the intensity and multiplied the transparency by exactly e^0 = 1, so
// the result is bit for bit the full march's: same lattice (step ends from the step index), same
// arithmetic.
#pragma once

#include <algorithm>
#include <cmath>

#include "render/clip_region.h"

namespace echo4d::render {

struct PcOptions {
  double step = 0.5;  // world units, > 0
  // Early ray termination: stop once the accumulated transparency is below `cutoff` (0: never,
  // the full march's result). It changes the result: the intensity can only drop, by at most
  // T_stop·ε_max·(length left), T_stop < cutoff the transparency where the march stopped.
  double cutoff = 0;
  // Exact empty-space skipping (see above); false runs the full march, for tests and
  // benchmarks.
  bool skip_empty = true;
  // Cut-away (render/clip_region.h): the casters (pc, cylpc) march only the ray's kept part, its
  // step lattice starting at the kept entry (render::clip_range, plain floating point).
  ClipRegion clip = {};
};

struct PcResult {
  double intensity = 0;
  double transparency = 1;
  long samples = 0;  // steps sampled
};

// (1 − e^{−σΔ})/σ · ε with its σ → 0 limit εΔ; never 0/0. The intensity of one piece of
// constant σ, ε and length Δ.
inline double constant_piece_intensity(double sigma, double emission, double length) {
  const double optical_depth = sigma * length;
  if (optical_depth < 1e-300) return emission * length;
  return emission * (-std::expm1(-optical_depth)) / sigma;
}

// The march over [t_enter, t_exit], step by step or span by span. sample_at(t, sigma, emission)
// gives σ and ε at parameter t.
template <class SampleAt>
class StepMarch {
 public:
  StepMarch(double t_enter, double t_exit, double step, double cutoff, SampleAt sample_at)
      : t_enter_(t_enter),
        t_exit_(t_exit),
        step_(step),
        cutoff_(cutoff),
        steps_(std::max(1L, static_cast<long>(std::ceil((t_exit - t_enter) / step)))),
        sample_at_(sample_at) {}

  long steps() const { return steps_; }
  bool stopped() const { return stopped_; }

  // Steps next .. end − 1 (in order; steps already marched are not repeated).
  void march_until(long end) {
    for (; next_ < end && !stopped_; ++next_) {
      // Step ends from the step index, not by accumulation, so no drift over long rays.
      const double a = t_enter_ + static_cast<double>(next_) * step_;
      const double b = next_ + 1 == steps_ ? t_exit_ : std::min(a + step_, t_exit_);
      if (!(b > a)) continue;
      double sigma = 0, emission = 0;
      sample_at_(0.5 * (a + b), sigma, emission);
      ++sampled_;
      const double length = b - a;
      intensity_ += transparency_ * constant_piece_intensity(sigma, emission, length);
      transparency_ *= std::exp(-sigma * length);
      stopped_ = transparency_ < cutoff_;
    }
  }

  // Every step not yet marched that overlaps [lo, hi] (the step holding lo through the step
  // holding hi). A step left out lies wholly in clear parts, up to the rounding of its ends,
  // which the occupancy grids' one-cell halo covers.
  void march_span(double lo, double hi) {
    next_ = std::max(next_, step_of(lo));
    march_until(std::min(steps_, step_of(hi) + 1));
  }

  PcResult result() const { return PcResult{intensity_, transparency_, sampled_}; }

 private:
  // The step index holding parameter t, clamped into [0, steps] before the conversion.
  long step_of(double t) const {
    const double s = std::floor((t - t_enter_) / step_);
    return static_cast<long>(std::clamp(s, 0.0, static_cast<double>(steps_)));
  }

  const double t_enter_, t_exit_, step_, cutoff_;
  const long steps_;
  SampleAt sample_at_;
  double intensity_ = 0, transparency_ = 1;
  long next_ = 0, sampled_ = 0;
  bool stopped_ = false;
};

// The full march (no skipping), as pc and cylpc ran it before skipping existed.
template <class SampleAt>
PcResult march_piecewise_constant(double t_enter, double t_exit, double step,
                                  SampleAt&& sample_at) {
  StepMarch<SampleAt&> march(t_enter, t_exit, step, 0, sample_at);
  march.march_until(march.steps());
  PcResult r = march.result();
  r.samples = march.steps();
  return r;
}

}  // namespace echo4d::render
