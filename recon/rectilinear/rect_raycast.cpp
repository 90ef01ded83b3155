#include "recon/rectilinear/rect_raycast.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdint>
#include <exception>
#include <functional>
#include <limits>
#include <optional>
#include <span>
#include <vector>

#include "recon/rectilinear/rect_traversal.h"
#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/image_driver.h"
#include "render/interval.h"
#include "render/tolerance_share.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {
namespace {

using render::Amended;
using render::Composite;
using render::next_down;
using render::next_up;

// (The per-segment bounds below all bound non-negative quantities, hence up/down_nonnegative.)
using render::down_nonnegative;
using render::up_nonnegative;

// One non-empty cell segment of the ray with what the two passes of cast_cp need.
struct SegmentRecord {
  CellSegment segment;
  render::CellValues cell;
  double rest_upper = 0;   // certified upper bound of the intensity of this and all later
                           // segments composited (absorption lower bound, emission upper)
  long nonempty_rest = 0;  // non-empty segments from this one on
  double intensity_upper = 0, transparency_upper = 1;  // this segment's, from corner extremes
  render::ConstantRange sigma_range, emission_range;   // corner extremes and means
};

// What collect_segments gathered: the segments, and where the traversal stopped early, a
// certified bound of everything behind the last one (relative to its front, and composited).
struct Collected {
  double tail_relative = 0;    // ≥ ∫ ε e^{-∫σ} from the stop to the box exit
  double tail_composited = 0;  // ≥ the same times the transparency in front of the stop
  // From the computed path to the exact ray: the segments' position errors, the clip's
  // uncertainty and any part of the box the traversal did not reach.
  GeometryAllowance allowance;
  long segments = 0;        // cell segments visited (recorded or empty)
  std::size_t records = 0;  // the recorded ones: the first this many of the scratch vector
};

// Trilinear value at cell coordinates p from 8 corners (index a + 2b + 4c).
double trilinear(const std::array<double, 8>& v, const Eigen::Vector3d& p) {
  const double x = p[0], y = p[1], z = p[2];
  const double c00 = v[0] * (1 - x) + v[1] * x, c10 = v[2] * (1 - x) + v[3] * x;
  const double c01 = v[4] * (1 - x) + v[5] * x, c11 = v[6] * (1 - x) + v[7] * x;
  return (c00 * (1 - y) + c10 * y) * (1 - z) + (c01 * (1 - y) + c11 * y) * z;
}

// Corner extremes and means of one field (a trilinear value lies between its corners). One
// straight pass (this runs for every non-empty cell a ray visits). A NaN corner makes every
// member NaN, which fails corner_bounds_fit's checks and goes to the validating quadrature.
render::ConstantRange corner_range(const std::array<double, 8>& v) {
  double lo = v[0], hi = v[0], sum = v[0];
  for (int c = 1; c < 8; ++c) {
    lo = std::min(lo, v[c]);
    hi = std::max(hi, v[c]);
    sum += v[c];
  }
  if (std::isnan(sum)) return {sum, sum, sum};
  return {lo, std::clamp(sum / 8, lo, hi), hi};
}

// The 8 corners of cell (i, j, k) of a field (index a + 2b + 4c), gathered as
// RectVolume::cell_unchecked does, but inline with the offsets computed once per ray. Returns
// the OR of their bit patterns: 0 exactly when every corner is +0 (a −0 only counts as non-zero,
// and that cell is then integrated like any other).
class CornerGather {
 public:
  explicit CornerGather(const grid::RectVolume& volume)
      : volume_(volume),
        sigma_(volume.sigma_values().data()),
        emission_(volume.emission_values().data()),
        offsets_(volume.corner_offsets()) {}
  std::uint64_t operator()(const std::array<int, 3>& cell, render::CellValues& out) const {
    const std::size_t base = volume_.index(cell[0], cell[1], cell[2]);
    std::uint64_t bits = 0;
    for (int c = 0; c < 8; ++c) {
      out.sigma[c] = sigma_[base + offsets_[c]];
      out.emission[c] = emission_[base + offsets_[c]];
      bits |= std::bit_cast<std::uint64_t>(out.sigma[c]) |
              std::bit_cast<std::uint64_t>(out.emission[c]);
    }
    return bits;
  }

 private:
  const grid::RectVolume& volume_;
  const double* sigma_;
  const double* emission_;
  std::array<std::size_t, 8> offsets_;
};

// Upper bounds of one segment's I and T from the cell's corner extremes: along the segment
// σ >= σ_min and ε <= ε_max (a trilinear value lies between its corners), so
// I <= ε_max · min(L, 1/σ_min) and T <= e^{−σ_min L}, each rounded up.
void piece_upper_bounds(double sigma_min, double emission_max, double length,
                        double& intensity_upper, double& transparency_upper) {
  double reach = length;  // the largest ∫ e^{−∫σ} can be
  if (sigma_min > 0) reach = std::min(reach, up_nonnegative(1 / sigma_min));
  intensity_upper = up_nonnegative(emission_max * reach);
  // One exp (glibc's is within 1 ulp; two steps up cover it), none where σ_min = 0.
  transparency_upper = sigma_min > 0 ? std::min(1.0, up_nonnegative(up_nonnegative(std::exp(
                                                         -down_nonnegative(sigma_min * length)))))
                                     : 1.0;
}

// Midpoint piecewise-constant estimate of one segment's I and T (uncertified).
void piece_estimate(const SegmentRecord& r, double& intensity, double& transparency) {
  const double length = r.segment.length();
  const Eigen::Vector3d mid = 0.5 * (r.segment.from + r.segment.to);
  const double sigma = trilinear(r.cell.sigma, mid);
  intensity = render::constant_piece_intensity(sigma, trilinear(r.cell.emission, mid), length);
  transparency = std::exp(-sigma * length);
}

// The spans of a ray that cp skips over an occupancy grid (recon/rectilinear/rect_occupancy.h):
// runs of clear coarse cells, each certified to hold the EXACT ray in its zero region.
//
// Why σ = ε = 0 exactly on the exact ray there: a clear coarse cell I (per axis fine planes
// I·b … (I+1)·b, b the block) has every sample of its cells and of a one-sample halo zero, so the
// trilinear field is exactly 0 on every fine cell whose corners are all among those samples: per
// axis the fine coordinates [I·b − 1, (I+1)·b + 1], or beyond where the halo reaches the box
// face (the field outside the box is extended by clamping, the geometry allowance's convention).
// In coarse coordinates that region is [I − 1/b, I + 1 + 1/b] per axis. The coarse traversal's
// end points of the segment in cell I are I + p with p in [0,1]³ and lie within η (l1, coarse
// units: PositionErrors on the coarse grid) of the exact ray's points at the segment's computed
// parameters t_a, t_b; with η ≤ 1/(2b) both exact points are in the region, hence (the region is
// a box, the exact ray a line) the exact ray at every t in [t_a, t_b] is. The coarse grid's
// exact ray is the fine one's scaled by 1/b because the coarse spacing is exactly b times the
// fine one and the origins agree (checked; otherwise nothing is skipped).
//
// So over a skipped span the exact ray's integral is I = 0, T = 1 exactly, and so is the
// skipped path's: the span is a piece of the parameter partition on which the computed and the
// exact integrals agree exactly, contributing nothing to the geometry allowance's A and B (the
// allowance compares piece by piece at equal parameters, recon/rectilinear/rect_traversal.h), and
// it holds no segment, so it takes no share of δ — exactly like the empty cells cp already skipped.
class ClearSpans {
 public:
  ClearSpans(const RectOccupancy* occupancy, const grid::RectVolume& volume,
             const render::Ray& ray) {
    if (!occupancy || !matches(*occupancy, volume)) return;
    occupancy_ = occupancy;
    walk_.emplace(occupancy->grid(), ray);
    const BoxClip& clip = walk_->clip();
    position_.emplace(walk_->line(), std::max(std::fabs(clip.t_enter), std::fabs(clip.t_exit)),
                      occupancy->grid().dims());
    limit_ = 0.5 / occupancy->block();
    advance();
  }

  // Where a run of certified clear spans that contains parameter t ends; t itself if none does.
  // Calls must come with non-decreasing t (the coarse walk only moves forward).
  double skip_end(double t) {
    while (has_ && current_.t_exit <= t) advance();
    if (!has_ || !usable_ || current_.t_enter > t) return t;
    double end = current_.t_exit;
    advance();
    // The coarse segments are contiguous (each starts where the one before it ended).
    while (has_ && usable_ && current_.t_enter <= end) {
      end = std::max(end, current_.t_exit);
      advance();
    }
    return end;
  }

 private:
  // The occupancy describes this volume's geometry with an exactly scaled spacing.
  static bool matches(const RectOccupancy& occupancy, const grid::RectVolume& volume) {
    const grid::RectVolume& coarse = occupancy.grid();
    const double block = occupancy.block();
    for (int a = 0; a < 3; ++a) {
      const double fine = volume.spacing()[a];
      if (coarse.origin()[a] != volume.origin()[a] ||
          std::fma(fine, block, -coarse.spacing()[a]) != 0 ||
          coarse.cells()[a] * occupancy.block() < volume.cells()[a])
        return false;
    }
    return true;
  }

  void advance() {
    has_ = walk_->next(current_);
    usable_ = has_ && occupancy_->clear(current_.cell) &&
              (*position_)(current_.t_enter, current_.cell, current_.from) <= limit_ &&
              (*position_)(current_.t_exit, current_.cell, current_.to) <= limit_;
  }

  const RectOccupancy* occupancy_ = nullptr;
  std::optional<RectTraversal> walk_;
  std::optional<PositionErrors> position_;
  CellSegment current_;
  bool has_ = false, usable_ = false;
  double limit_ = 0;
};

// Collects the segments front to back and fills rest_upper / nonempty_rest back to front. With
// an emission bound ε̄ (CpOptions::emission_bound), the traversal stops where everything behind
// provably adds at most tail_cutoff: the transparency in front is at most the product of the
// segments' corner-minimum bounds T̄, and the rest at most ε̄ times the path left in the box, so
// the composited tail is ≤ T̄·ε̄·(t_exit - t). Behind opaque matter this skips the traversal,
// the cell gathers and the bounds of every cell the ray would still cross.
//
// The geometry allowance is gathered on the way: each segment's end points against the exact
// ray (PositionErrors; a segment starts at the very point where the one before it ended, the
// traversal's continuity, so one evaluation per segment), the clip's t_error, and the piece of
// the box between the traversal's last crossing and the box exit if rounding ended it early. A
// stopped traversal's tail bound ε̄·(path left) holds for the exact ray too.
//
// With an occupancy grid, a fine segment lying wholly in a run of certified clear spans
// (ClearSpans) starts a jump of the traversal to the run's end: the cells in between are neither
// visited nor counted, and the first segment after the jump gets its own position error (the
// path is not continuous across a jump; it need not be, the allowance is per piece).
Collected collect_segments(const grid::RectVolume& volume, const render::Ray& ray,
                           double emission_bound, double tail_cutoff, const FieldLimits& limits,
                           const render::ClipRegion& region, const RectOccupancy* occupancy,
                           std::vector<SegmentRecord>& records) {
  Collected out;
  // records only grows (per-thread scratch): slots are reused, not value-initialised per ray.
  std::size_t used = 0;
  const CornerGather gather(volume);
  GeometryAllowance& allowance = out.allowance;
  allowance.limits = limits;
  const bool may_stop = std::isfinite(emission_bound);
  double front_upper = 1;
  RectTraversal walk(volume, ray, region);
  allowance.slack = 2 * walk.clip().t_error;
  const PositionErrors position(
      walk.line(), std::max(std::fabs(walk.clip().t_enter), std::fabs(walk.clip().t_exit)),
      volume.dims());
  double reached = walk.clip().t_enter, eta_reached = 0;
  bool stopped = false, jumped = true;
  ClearSpans clear(walk.hit() ? occupancy : nullptr, volume, ray);
  CellSegment s;
  while (walk.next(s)) {
    const double skip = clear.skip_end(s.t_enter);
    if (skip >= s.t_exit) {
      // [s.t_enter, skip] is exactly empty on the exact ray (ClearSpans): jump over it.
      reached = std::min(skip, walk.clip().t_exit);
      jumped = true;
      if (!walk.skip_to(skip)) break;
      continue;
    }
    if (may_stop && front_upper < 1) {
      const double rest =
          up_nonnegative(emission_bound * up_nonnegative(walk.clip().t_exit - s.t_enter));
      const double composited = up_nonnegative(front_upper * rest);
      if (composited <= tail_cutoff) {
        out.tail_relative = rest;
        out.tail_composited = composited;
        stopped = true;
        break;
      }
    }
    const double eta_from = jumped ? position(s.t_enter, s.cell, s.from) : eta_reached;
    jumped = false;
    eta_reached = position(s.t_exit, s.cell, s.to);
    const double eta = std::max(eta_from, eta_reached);
    reached = s.t_exit;
    ++out.segments;
    // An empty cell (every corner σ = ε = 0: I = 0 and T = 1 exactly along the path) is not
    // recorded: nothing of it is integrated, bounded or composited.
    if (used == records.size()) records.emplace_back();
    SegmentRecord& r = records[used];
    // front_upper bounds the path's transparency in front of this piece (the product of the
    // corner-minimum bounds of the recorded segments before it; empty cells have T = 1), and
    // the corners' minimum σ the attenuation inside it.
    if (gather(s.cell, r.cell) == 0) {
      allowance.add_piece(s.length(), eta, front_upper);
      continue;
    }
    ++used;
    r.segment = s;
    r.sigma_range = corner_range(r.cell.sigma);
    r.emission_range = corner_range(r.cell.emission);
    allowance.add_piece(s.length(), eta, front_upper, r.sigma_range.lower);
    piece_upper_bounds(r.sigma_range.lower, r.emission_range.upper, s.length(), r.intensity_upper,
                       r.transparency_upper);
    front_upper = up_nonnegative(front_upper * r.transparency_upper);
  }
  if (walk.hit() && !stopped && reached < walk.clip().t_exit)
    allowance.slack = next_up(allowance.slack + next_up(walk.clip().t_exit - reached));
  out.records = used;
  double rest_upper = out.tail_relative;
  long nonempty = 0;
  for (auto it = records.rend() - static_cast<std::ptrdiff_t>(used); it != records.rend(); ++it) {
    rest_upper =
        up_nonnegative(it->intensity_upper + up_nonnegative(it->transparency_upper * rest_upper));
    ++nonempty;
    it->rest_upper = rest_upper;
    it->nonempty_rest = nonempty;
  }
  return out;
}

// The estimate of everything from segment k on, composited (only needed where a ray terminates
// early, so computed there rather than for every segment).
double rest_estimate(std::span<const SegmentRecord> records, std::size_t k) {
  double intensity = 0, transparency = 1;
  for (std::size_t j = k; j < records.size(); ++j) {
    double i = 0, t = 1;
    piece_estimate(records[j], i, t);
    intensity += transparency * i;
    transparency *= t;
  }
  return intensity;
}

// The volume's largest samples bound the trilinear σ and ε everywhere (an interpolant lies
// between its corners), and with the samples' ranges they size the geometry allowance: an
// image's rays share them.
CpOptions with_field_bounds(const grid::RectVolume& volume, CpOptions options) {
  if (!options.limits) options.limits = field_limits(volume);
  options.emission_bound = std::min(options.emission_bound, options.limits->emission_max);
  return options;
}

// A segment whose cell is nearly constant may be bounded by PCB from its corner extremes
// (render/constant_bounds.h, a few exps) instead of a quadrature: kept when both certified widths
// meet the segment's tolerance. A first-order estimate of those widths, L·Δε + ε⁺L²Δσ/2 and
// L·Δσ, filters the cells where trying would be wasted.
bool corner_bounds_fit(const SegmentRecord& r, double tolerance, Composite& out) {
  const render::ConstantRange& sigma = r.sigma_range;
  const render::ConstantRange& emission = r.emission_range;
  const double length = r.segment.length();
  const double sigma_spread = (sigma.upper - sigma.lower) * length;
  const double intensity_width =
      (emission.upper - emission.lower) * length + emission.upper * length * sigma_spread * 0.5;
  // (NaN or infinite values fail these comparisons and take the validating quadrature path.)
  if (!(sigma.lower >= 0 && emission.lower >= 0 && sigma_spread <= 0.5 * tolerance &&
        intensity_width <= 0.5 * tolerance))
    return false;
  if (sigma.lower == sigma.upper &&
      render::constant_sigma_bounds(sigma.lower, emission, length, r.transparency_upper, out)) {
    // (Nearly every corner-bounded segment on the CT-like phantom.)
  } else if (sigma.lower == sigma.upper) {
    // Constant σ outside constant_sigma_bounds' range: one g(σ, L) serves both intensity bounds,
    // the record's corner bound e^{−σ_min L} (rounded up, piece_upper_bounds) is already the
    // transparency's upper bound, so one exp more gives its lower one; the estimates are the
    // intervals' midpoints (a few ulps wide) rather than more exps.
    const render::Interval g = render::attenuated_length(sigma.lower, length);
    out.intensity.lower = std::max(0.0, next_down(emission.lower * g.lo()));
    out.intensity.upper = next_up(emission.upper * g.hi());
    out.intensity.estimate = std::clamp(emission.mean * (0.5 * (g.lo() + g.hi())),
                                        out.intensity.lower, out.intensity.upper);
    const double depth_upper = next_up(sigma.upper * length);
    out.transparency.lower = std::max(0.0, next_down(next_down(std::exp(-depth_upper))));
    out.transparency.upper = r.transparency_upper;
    out.transparency.estimate = std::clamp(0.5 * (out.transparency.lower + out.transparency.upper),
                                           out.transparency.lower, out.transparency.upper);
  } else {
    out = render::constant_bounds(sigma, emission, length);
  }
  return out.intensity.width() <= tolerance && out.transparency.width() <= tolerance;
}

Composite as_composite(const render::SegmentResult& r) {
  return Composite{r.intensity, r.transparency};
}

}  // namespace

struct CpScratch::Impl {
  // Only grows: slots are reused, not value-initialised per ray (collect_segments).
  std::vector<SegmentRecord> records;
};
CpScratch::CpScratch() : impl_(std::make_unique<Impl>()) {}
CpScratch::~CpScratch() = default;
CpScratch::CpScratch(CpScratch&&) noexcept = default;
CpScratch& CpScratch::operator=(CpScratch&&) noexcept = default;

// Tolerance allocation (render/tolerance_share.h, the rule's one home): with n non-empty
// segments (empty ones are exact and skipped) and per-segment budget β = δ/n, segment k is asked
// for β / (T̄_front · (1 + R̄_{k+1})), R̄_{k+1} a certified upper bound of everything behind it,
// which keeps the composited width <= δ. Early termination: once
// T̄_front · R̄_k is within the budget of the segments not yet integrated, the rest is enclosed
// by [0, T̄_front · R̄_k] instead of integrated.
render::CertifiedRay cast_cp(const grid::RectVolume& volume, const render::Ray& ray,
                             const CpOptions& options, const RectOccupancy* occupancy,
                             CpScratch* cp_scratch) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  std::optional<CpScratch> local;
  if (!cp_scratch) cp_scratch = &local.emplace();
  std::vector<SegmentRecord>& scratch = cp_scratch->impl().records;
  const FieldLimits limits = options.limits ? *options.limits : field_limits(volume);
  // A stopped traversal's tail takes at most 1/64 of δ, the segments share the rest.
  const Collected collected =
      collect_segments(volume, ray, options.emission_bound, options.tolerance / 64, limits,
                       options.clip, occupancy, scratch);
  const std::span<const SegmentRecord> records(scratch.data(), collected.records);

  render::CertifiedRay result;
  result.segments = collected.segments;
  Composite front;  // I = [0,0,0], T = [1,1,1]
  // Empty segments are exact along the path (I = 0, T = 1) and skipped (the allowance covers
  // the exact ray's neighbours), so only the others share δ. A little margin for the rounding
  // of the compositing itself (a few ulps per segment), and the geometry allowance's share
  // (~1e-13 of the ray's intensity bound; where it would take most of δ the clip's uncertainty
  // cannot be met anyway, and the segments keep the whole budget).
  const long nonempty = records.empty() ? 0 : records.front().nonempty_rest;
  const double available = (options.tolerance - collected.tail_composited) * (1 - 1e-9);
  const double shared = collected.allowance.budget(
      available, records.empty() ? collected.tail_relative : records.front().rest_upper);
  const double budget = nonempty == 0 ? 0 : shared / static_cast<double>(nonempty);
  for (std::size_t k = 0; k < records.size(); ++k) {
    const SegmentRecord& r = records[k];
    const double t_front_upper = front.transparency.upper;
    const double remaining_budget = budget * static_cast<double>(r.nonempty_rest);
    const double rest_bound = up_nonnegative(t_front_upper * r.rest_upper);
    if (rest_bound <= remaining_budget) {
      // Everything from here on adds at most rest_bound: enclose it without integrating.
      const double estimate = front.transparency.estimate * rest_estimate(records, k);
      front.intensity.upper = next_up(front.intensity.upper + rest_bound);
      front.intensity.estimate += std::min(estimate, rest_bound);
      front.transparency.lower = 0;
      result.terminated_early = true;
      break;
    }
    const double behind =
        k + 1 < records.size() ? records[k + 1].rest_upper : collected.tail_relative;
    double tolerance = render::leaf_tolerance(budget, t_front_upper, behind);
    if (!std::isfinite(tolerance)) tolerance = std::numeric_limits<double>::max();
    Composite piece;
    if (corner_bounds_fit(r, tolerance, piece)) {
      ++result.corner_bounded;
      front = render::over_nonnegative(front, piece);
      continue;
    }
    const render::SegmentResult s = render::integrate_segment(
        r.cell, r.segment.from, r.segment.to, r.segment.length(), options.rule, tolerance);
    ++result.quadratures;
    result.evaluations += s.evaluations;
    front = render::over_nonnegative(front, as_composite(s));
  }
  if (!result.terminated_early && collected.tail_composited > 0) {
    front.intensity.upper = next_up(front.intensity.upper + collected.tail_composited);
    front.transparency.lower = 0;
    result.terminated_early = true;
  }
  front = collected.allowance.widen(front);
  result.intensity = front.intensity;
  result.transparency = front.transparency;
  // The estimate is reported inside its certified interval.
  result.intensity.estimate =
      std::clamp(result.intensity.estimate, result.intensity.lower, result.intensity.upper);
  result.transparency.estimate = std::clamp(result.transparency.estimate, result.transparency.lower,
                                            result.transparency.upper);
  result.met = result.intensity.upper - result.intensity.lower <= options.tolerance;
  return result;
}

render::Image render_cp(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const CpOptions& options, render::RenderStats* stats,
                        const render::RenderControl& control, const RectOccupancy* occupancy) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                            static_cast<std::size_t>(height));
  const CpOptions with_bound = with_field_bounds(volume, options);
  // One pass over the samples, like render_pc's (and the field limits'): small beside the image.
  const RectOccupancy built = occupancy ? RectOccupancy() : RectOccupancy(volume, kCpSkipBlock);
  const RectOccupancy* skip = occupancy ? occupancy : &built;
  render::for_each_pixel_with<CpScratch>(
      width, height, control.labelled("cp render"), [&](int x, int y, CpScratch& scratch) {
        results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                static_cast<std::size_t>(x)] =
            cast_cp(volume, camera.pixel_ray(x, y, width, height), with_bound, skip, &scratch);
      });
  return render::certified_image(width, height, results, stats, false);
}

double relative_tolerance(const grid::RectVolume& volume, const render::Camera& camera, int width,
                          int height, double relative, render::Rule rule, int candidates,
                          const render::ClipRegion& clip) {
  ECHO4D_CHECK(relative > 0 && std::isfinite(relative) && candidates > 0);
  // Candidates from a cheap pc pass, each certified by cp at 1% of its pc value (the lower bound
  // is then within about 1% of the pixel's true intensity). The pass samples every other pixel
  // of every other row at four grid spacings, without empty-space skipping (building the
  // occupancy grid would cost more than it saves here): about a tenth of a pc pass at one
  // spacing, which took a third of cp's time at half a grey level. The candidates are still
  // pixels of this image, so every certified lower bound is a real pixel's and δ is never looser
  // than asked; missing the brightest pixel by a neighbour or by the coarse step only makes δ a
  // little tighter (on the CT-like phantom δ came out the same as with the full pass at one
  // spacing), and cp's time hardly depends on δ (docs/results/raycast.md).
  constexpr int stride = 2;
  render::PcOptions quick{4 * volume.spacing().minCoeff()};
  quick.skip_empty = false;
  render::Image coarse(width, height);
  std::vector<float>& estimate = coarse.add_layer("estimate");
  render::for_each_pixel(
      (width + stride - 1) / stride, (height + stride - 1) / stride, {}, [&](int x, int y) {
        const render::Ray ray = camera.pixel_ray(stride * x, stride * y, width, height);
        estimate[coarse.index(stride * x, stride * y)] =
            static_cast<float>(cast_pc(volume, ray, quick).intensity);
      });
  CpOptions bound = with_field_bounds(volume, CpOptions{1.0, rule});
  bound.clip = clip;
  return render::anchored_tolerance(
      coarse, camera, relative,
      [&](const render::Ray& ray, double quick_value) {
        CpOptions candidate = bound;
        candidate.tolerance = 0.01 * quick_value;
        return cast_cp(volume, ray, candidate).intensity.lower;
      },
      candidates);
}

}  // namespace echo4d::recon
