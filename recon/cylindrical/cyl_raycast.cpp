#include "recon/cylindrical/cyl_raycast.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <vector>

#include "recon/cylindrical/cyl_clip_margin.h"
#include "recon/cylindrical/cyl_piece.h"
#include "recon/cylindrical/cyl_traversal.h"
#include "render/constant_bounds.h"
#include "render/float_bits.h"
#include "render/image_driver.h"
#include "render/interval.h"
#include "render/tolerance_share.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {
namespace {

using render::Composite;
using render::next_down;
using render::next_up;

}  // namespace

namespace {

struct Piece {
  double ta = 0, tb = 0;
  Composite value;
  bool empty = false;  // σ = ε = 0 over the whole piece: I = 0, T = 1 exactly
};

Piece make_piece(const CylField& field, const CylRayGeometry& ray, double ta, double tb,
                 long& evaluations, CylPieceScratch& scratch) {
  Piece piece;
  piece.ta = ta;
  piece.tb = tb;
  const CylPieceBounds b = cyl_piece_bounds(field, ray, ta, tb, &scratch);
  evaluations += b.evaluations;
  if (b.sigma.upper == 0 && b.emission.upper == 0) {
    piece.empty = true;
    return piece;  // Composite{} is the identity
  }
  piece.value = render::constant_bounds(b.sigma, b.emission, tb - ta);
  // No absorption anywhere on the piece: T = e^0 = 1 exactly (the outward-rounded exp would lose
  // a few ulps per piece, which add up over many pieces).
  if (b.sigma.upper == 0) piece.value.transparency = {1, 1, 1};
  return piece;
}

double width(const render::Amended& a) {
  return next_up(a.upper - a.lower);
}

}  // namespace

namespace {

// Method pcb. Refinement: expanding the composited interval one factor at a time (all terms
// >= 0), the width of the ray's intensity interval is at most
// Σ_p T̄_front(p)·(|I_p| + |T_p|·R̄_back(p)), T̄_front the certified upper bound of the
// transparency in front of piece p and R̄_back that of the intensity behind it. Each sweep
// computes these contributions and bisects every piece whose contribution exceeds δ/N (N pieces):
// while the width exceeds δ some piece does, so every sweep makes progress, and the widest
// contributions are refined first. Pieces whose midpoint rounds to an end cannot be split (the
// budget runs out only on pathological rays).
// The pcb method's working memory.
struct PcbScratch {
  std::vector<Piece> pieces, next;
  std::vector<double> front_upper, back_upper;
};

Composite refine_pcb(const CylField& field, const render::Ray& ray, const CylCpOptions& options,
                     double target, render::CertifiedRay& result, PcbScratch& scratch,
                     CylPieceScratch& piece_scratch) {
  CylTraversal walk(field.grid(), ray, options.clip);
  const CylRayGeometry geometry(ray);
  std::vector<Piece>&pieces = scratch.pieces, &next = scratch.next;
  std::vector<double>&front_upper = scratch.front_upper, &back_upper = scratch.back_upper;
  pieces.clear();
  CylSegment segment;
  while (walk.next(segment)) {
    ++result.segments;
    pieces.push_back(make_piece(field, geometry, segment.t_enter, segment.t_exit,
                                result.evaluations, piece_scratch));
  }
  Composite total;
  for (;;) {
    const std::size_t count = pieces.size();
    front_upper.resize(count);
    back_upper.resize(count + 1);
    total = Composite{};
    for (std::size_t p = 0; p < count; ++p) {
      front_upper[p] = total.transparency.upper;
      if (!pieces[p].empty) render::composite_behind(total, pieces[p].value);
    }
    // target <= 0: the clip's own uncertainty exceeds the tolerance; refining cannot help.
    if (width(total.intensity) <= target || !(target > 0)) break;
    back_upper[count] = 0;
    for (std::size_t p = count; p-- > 0;) {
      const Composite& v = pieces[p].value;
      back_upper[p] =
          pieces[p].empty
              ? back_upper[p + 1]
              : next_up(v.intensity.upper + next_up(v.transparency.upper * back_upper[p + 1]));
    }
    const double threshold = target / static_cast<double>(count);
    next.clear();
    bool split_any = false;
    for (std::size_t p = 0; p < count; ++p) {
      const Piece& piece = pieces[p];
      const double contribution =
          piece.empty ? 0.0
                      : front_upper[p] * (width(piece.value.intensity) +
                                          width(piece.value.transparency) * back_upper[p + 1]);
      const double mid = 0.5 * (piece.ta + piece.tb);
      const bool can_split = mid > piece.ta && mid < piece.tb &&
                             static_cast<long>(count + next.size() - p) < options.max_pieces;
      if (contribution > threshold && can_split) {
        next.push_back(
            make_piece(field, geometry, piece.ta, mid, result.evaluations, piece_scratch));
        next.push_back(
            make_piece(field, geometry, mid, piece.tb, result.evaluations, piece_scratch));
        split_any = true;
      } else {
        next.push_back(piece);
      }
    }
    pieces.swap(next);
    if (!split_any) break;
  }
  result.quadratures = static_cast<long>(pieces.size());
  return total;
}

// One non-empty cell piece of the ray for the taylor method.
struct CellPiece {
  double ta = 0, tb = 0;
  CylCell cell{};
  double rest_upper = 0;   // heuristic upper bound of the intensity of this and all later pieces
  double rest_length = 0;  // upper bound of the total length of this and all later pieces
  double own_upper = 0;    // heuristic upper bound of this piece's intensity
};

// Heuristic upper bounds of a piece's I and T from its cell's corners (σ >= min corner, ε <= max
// corner inside the cell). Only used to allocate the tolerance, so the pieces' rounding outside
// their cell does not matter here; the final width is checked.
void corner_upper_bounds(const render::CellValues& c, double length, double& intensity_upper,
                         double& transparency_upper) {
  const double sigma_min = *std::min_element(c.sigma.begin(), c.sigma.end());
  const double emission_max = *std::max_element(c.emission.begin(), c.emission.end());
  double reach = length;
  if (sigma_min > 0) reach = std::min(reach, 1 / sigma_min);
  intensity_upper = emission_max * reach;
  transparency_upper = std::exp(-sigma_min * length);
}

// Method taylor (see the header). Tolerance allocation as cast_cp (render/tolerance_share.h): with
// n pieces and budget β = δ/n, the width is at most Σ_k T̄_front(k)·(|I_k| + |T_k|·R̄_{k+1}), so
// asking piece k for β/(T̄_front·(1 + R̄_{k+1})) keeps it <= δ when R̄ bounds the intensity behind.
// The R̄ used is the corner heuristic (it can miss the pieces' rounding slivers outside their
// cells); a pass whose width still exceeds δ is repeated once with the budget scaled down.
Composite integrate_taylor(const CylField& field, const render::Ray& ray,
                           const render::ClipRegion& clip, double tolerance, double target,
                           render::CertifiedRay& result, std::vector<CellPiece>& pieces,
                           CylPieceScratch& piece_scratch) {
  const grid::CylindricalGrid& grid = field.grid();
  pieces.clear();
  CylTraversal walk(grid, ray, clip);
  CylSegment segment;
  while (walk.next(segment)) {
    ++result.segments;
    const auto& c = segment.cell;
    if (field.clear(c[0], c[1], c[2])) continue;  // exactly I = 0, T = 1 (CylField::clear)
    pieces.push_back({segment.t_enter, segment.t_exit, c, 0});
  }
  double rest = 0, rest_length = 0;
  for (auto it = pieces.rbegin(); it != pieces.rend(); ++it) {
    rest_length = next_up(rest_length + next_up(it->tb - it->ta));
    it->rest_length = rest_length;
    double i_up = 0, t_up = 1;
    corner_upper_bounds(field.cell_values(it->cell[0], it->cell[1], it->cell[2]), it->tb - it->ta,
                        i_up, t_up);
    rest = i_up + t_up * rest;
    it->rest_upper = rest;
    it->own_upper = i_up;
  }
  const CylRayGeometry geometry(ray);
  const double emission_max = field.emission_max();
  const std::size_t n = pieces.size();
  Composite front;
  if (n == 0) return front;
  // target <= 0: the clip's own uncertainty exceeds the tolerance (the result is unmet); the
  // pieces still have to be integrated, to some tolerance.
  if (!(target > 0)) target = 0.5 * tolerance;
  double scale = 1;
  for (int pass = 0; pass < 2; ++pass) {
    front = Composite{};
    result.quadratures = 0;
    result.terminated_early = false;
    const double budget = target * scale / static_cast<double>(n);
    for (std::size_t k = 0; k < n; ++k) {
      const CellPiece& p = pieces[k];
      const double t_front_upper = front.transparency.upper;
      // Certified: the clear pieces behind emit nothing (CylField::clear), the others at most
      // ε_max per unit length.
      const double rest_bound =
          emission_max == 0 ? 0.0 : next_up(t_front_upper * next_up(emission_max * p.rest_length));
      if (rest_bound <= budget * static_cast<double>(n - k)) {
        front.intensity.upper = next_up(front.intensity.upper + rest_bound);
        front.intensity.estimate +=
            std::min(front.transparency.estimate * p.rest_upper, rest_bound);
        // The rest absorbs at most σ_max per unit length of its non-clear pieces (glibc's exp
        // is within an ulp; two steps down cover it). σ_max = 0 keeps T exact.
        const double depth_rest = next_up(field.sigma_max() * p.rest_length);
        front.transparency.lower =
            depth_rest == 0 ? front.transparency.lower
                            : std::max(0.0, next_down(front.transparency.lower *
                                                      next_down(next_down(std::exp(-depth_rest)))));
        front.transparency.estimate = std::clamp(
            front.transparency.estimate, front.transparency.lower, front.transparency.upper);
        result.terminated_early = true;
        break;
      }
      const double behind = k + 1 < n ? pieces[k + 1].rest_upper : 0.0;
      double piece_tolerance = render::leaf_tolerance(budget, t_front_upper, behind);
      if (!std::isfinite(piece_tolerance)) piece_tolerance = std::numeric_limits<double>::max();
      // A ray tolerance near the bottom of the double range (--tol 1e-300), shared among pieces
      // and scaled down by the second pass, underflowed to 0, which no piece can be asked for
      // (and a piece asked for 1e-300 splits to its depth limit and ends loose): ask for machine
      // precision instead, as cylaeb's leaves do; the ray is then unmet.
      piece_tolerance =
          std::max(piece_tolerance, render::kLeafToleranceFloor * std::max(1.0, p.own_upper));
      render::SegmentResult r =
          integrate_cyl_piece(field, geometry, p.cell, p.ta, p.tb, piece_tolerance, &piece_scratch);
      ++result.quadratures;
      result.evaluations += r.evaluations;
      // A piece asked for more than its models can give ends far looser than a coarser request
      // would (its halves exhaust their builds and fall back to PCB: measured 0.07 wide at 6e-13
      // where 6e-10 gives 5e-10), so an unmet piece is asked again coarser, a few times, and the
      // enclosures of its one value intersected.
      for (double coarser = piece_tolerance * 1024, tries = 0;
           !r.met && coarser < width(r.intensity) && tries < 4; coarser *= 1024, ++tries) {
        const render::SegmentResult again =
            integrate_cyl_piece(field, geometry, p.cell, p.ta, p.tb, coarser, &piece_scratch);
        result.evaluations += again.evaluations;
        r.intensity = render::intersect(r.intensity, again.intensity);
        r.transparency = render::intersect(r.transparency, again.transparency);
        r.met = width(r.intensity) <= piece_tolerance && width(r.transparency) <= piece_tolerance;
      }
      render::composite_behind(front, Composite{r.intensity, r.transparency});
    }
    const double w = width(front.intensity);
    if (w <= target) break;
    scale *= 0.5 * target / w;
  }
  return front;
}

}  // namespace

struct CylCpScratch::Impl {
  PcbScratch pcb;
  std::vector<CellPiece> cell_pieces;  // taylor
  CylPieceScratch piece;
};
CylCpScratch::CylCpScratch() : impl_(std::make_unique<Impl>()) {}
CylCpScratch::~CylCpScratch() = default;
CylCpScratch::CylCpScratch(CylCpScratch&&) noexcept = default;
CylCpScratch& CylCpScratch::operator=(CylCpScratch&&) noexcept = default;

render::CertifiedRay cast_cylcp(const CylField& field, const render::Ray& ray,
                                const CylCpOptions& options, CylCpScratch* scratch) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  render::CertifiedRay result;
  const CylClip clip = clip_to_cylinder(field.grid(), ray, options.clip);
  // The clip's parameters may be off by t_error at either end: the exact ray may hold up to
  // 2·t_error more or less of the volume than the pieces (outside, σ = ε = 0).
  const double length_slack = 2 * clip.t_error;
  const double sigma_max = field.sigma_max(), emission_max = field.emission_max();
  if (!clip.hit) {
    // (0·inf would be NaN: no emission anywhere means no intensity whatever the length.)
    result.intensity = {
        0, 0, length_slack == 0 || emission_max == 0 ? 0.0 : next_up(emission_max * length_slack)};
    const double t_lo =
        length_slack == 0 || sigma_max == 0
            ? 1.0
            : render::exp(render::Interval(-next_up(sigma_max * length_slack))).lo();
    result.transparency = {t_lo, 1, 1};
    result.met = width(result.intensity) <= options.tolerance || result.intensity.upper == 0;
    return result;
  }

  // The clip margin (below) takes part of the tolerance (recon/cylindrical/cyl_clip_margin.h).
  const double margin_estimate =
      CylClipMargin{length_slack, sigma_max, emission_max}.estimate(clip.t_exit - clip.t_enter);
  const double target = options.tolerance * (1 - 1e-9) - 2 * margin_estimate;
  std::optional<CylCpScratch> local;
  if (!scratch) scratch = &local.emplace();
  CylCpScratch::Impl& memory = scratch->impl();
  const Composite total =
      options.method == CylCpOptions::Method::pcb
          ? refine_pcb(field, ray, options, target, result, memory.pcb, memory.piece)
          : integrate_taylor(field, ray, options.clip, options.tolerance, target, result,
                             memory.cell_pieces, memory.piece);

  // Widen by the clip uncertainty: a front or back sliver of length <= length_slack adds at most
  // ε_max·length_slack and changes the attenuation of the rest by a factor within
  // e^{±σ_max·length_slack}. (CylClipMargin::widen's bounds, but rounded outward also where a
  // factor is exactly 1 or a term 0: kept as it was, see recon/cylindrical/cyl_clip_margin.h.)
  render::Amended intensity = total.intensity, transparency = total.transparency;
  if (length_slack > 0) {
    const double depth = sigma_max == 0 ? 0.0 : next_up(sigma_max * length_slack);
    // e^{±depth}, outward; exactly 1 without absorption.
    const double grow = depth == 0 ? 1.0 : render::exp(render::Interval(depth)).hi();
    const double shrink = depth == 0 ? 1.0 : render::exp(render::Interval(-depth)).lo();
    const double extra = emission_max == 0 ? 0.0 : next_up(emission_max * length_slack);
    intensity.upper = next_up(next_up(intensity.upper * grow) + extra);
    intensity.lower = std::max(0.0, next_down(next_down(intensity.lower * shrink) - extra));
    transparency.upper = std::min(1.0, next_up(transparency.upper * grow));
    transparency.lower = std::max(0.0, next_down(transparency.lower * shrink));
  }
  intensity.estimate = std::clamp(intensity.estimate, intensity.lower, intensity.upper);
  transparency.estimate = std::clamp(transparency.estimate, transparency.lower, transparency.upper);
  result.intensity = intensity;
  result.transparency = transparency;
  result.met = intensity.upper - intensity.lower <= options.tolerance;
  return result;
}

namespace {

// σ and ε at o + t·d (cylpc's sample, the same for the plain and the skipping march).
void sample_on_ray(const CylField& field, const render::Ray& ray, double t, double& sigma,
                   double& emission) {
  const grid::CylindricalGrid& grid = field.grid();
  const Eigen::Vector3d cyl = grid::cylindrical_from_cartesian(ray.origin + t * ray.direction);
  const Eigen::Vector3d index = grid.to_index(cyl.x(), cyl.y(), cyl.z());
  field.sample(index.x(), index.y(), index.z(), sigma, emission);
}

// Marches the steps overlapping the parts of [lo, hi] not clear on levels[level] (finest
// first), each such part walked again on the next finer level first.
template <class March>
void walk_occupancy(const std::vector<CylOccupancy>& levels, std::size_t level,
                    const render::Ray& ray, double lo, double hi, March& march) {
  const CylOccupancy& occ = levels[level];
  // The walk starts at lo (parameters relative to it): a coarse level's non-clear span is
  // walked on the finer level only there. The shifted origin's rounding is far inside the
  // one-cell halo of the clear cells.
  CylTraversal dda(occ.grid(), render::Ray{ray.origin + lo * ray.direction, ray.direction});
  CylSegment segment;
  // Parts of [lo, hi] the walk does not cover (outside the level's cylinder: only by
  // rounding, or a finer level's smaller cylinder) count as non-clear.
  double covered = lo;
  bool pending = false;
  double span_lo = 0, span_hi = 0;
  auto add_non_clear = [&](double a, double b) {
    if (!pending) span_lo = a;
    span_hi = b;
    pending = true;
  };
  auto flush = [&] {
    if (!pending || march.stopped()) return;
    pending = false;
    if (level == 0) {
      march.march_span(span_lo, span_hi);
    } else {
      walk_occupancy(levels, level - 1, ray, span_lo, span_hi, march);
    }
  };
  while (!march.stopped() && dda.next(segment)) {
    const double a = lo + segment.t_enter, b = lo + segment.t_exit;
    if (a > covered) add_non_clear(covered, a);
    covered = std::max(covered, b);
    if (a > hi) break;  // past the span (and past every step when hi is the exit)
    const auto& c = segment.cell;
    if (!occ.clear(c[0], c[1], c[2])) {
      add_non_clear(a, b);
    } else {
      flush();
    }
  }
  if (covered < hi) add_non_clear(covered, hi);
  flush();
}

}  // namespace

render::PcResult cast_cylpc(const CylField& field, const render::Ray& ray,
                            const render::PcOptions& options,
                            const std::vector<CylOccupancy>* levels) {
  ECHO4D_CHECK_MSG(std::isfinite(options.step) && options.step > 0, "step " << options.step);
  ECHO4D_CHECK_MSG(options.cutoff >= 0 && options.cutoff < 1, "cutoff " << options.cutoff);
  CylClip clip = clip_to_cylinder(field.grid(), ray);
  if (!clip.hit) return render::PcResult{};
  if (options.clip.active() && !render::clip_range(options.clip, ray, clip.t_enter, clip.t_exit))
    return render::PcResult{};
  const auto sample_at = [&](double t, double& sigma, double& emission) {
    sample_on_ray(field, ray, t, sigma, emission);
  };
  if (!options.skip_empty && options.cutoff == 0)
    return render::march_piecewise_constant(clip.t_enter, clip.t_exit, options.step, sample_at);
  render::StepMarch march(clip.t_enter, clip.t_exit, options.step, options.cutoff, sample_at);
  const std::vector<CylOccupancy>& occ = levels ? *levels : field.occupancy();
  if (!options.skip_empty || occ.empty()) {
    march.march_until(march.steps());
  } else {
    walk_occupancy(occ, occ.size() - 1, ray, clip.t_enter, clip.t_exit, march);
  }
  return march.result();
}

render::Image render_cylcp(const CylField& field, const render::Camera& camera, int width,
                           int height, const CylCpOptions& options, render::RenderStats* stats,
                           const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                            static_cast<std::size_t>(height));
  render::for_each_pixel_with<CylCpScratch>(
      width, height, control.labelled("cylcp render"), [&](int x, int y, CylCpScratch& scratch) {
        results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                static_cast<std::size_t>(x)] =
            cast_cylcp(field, camera.pixel_ray(x, y, width, height), options, &scratch);
      });
  return render::certified_image(width, height, results, stats, false);
}

render::Image render_cylpc(const CylField& field, const render::Camera& camera, int width,
                           int height, const render::PcOptions& options,
                           const render::RenderControl& control) {
  render::Image image(width, height);
  auto& estimate = image.add_layer("estimate");
  auto& transparency = image.add_layer("transparency");
  render::for_each_pixel(width, height, control.labelled("cylpc render"), [&](int x, int y) {
    const render::PcResult r = cast_cylpc(field, camera.pixel_ray(x, y, width, height), options);
    estimate[image.index(x, y)] = static_cast<float>(r.intensity);
    transparency[image.index(x, y)] = static_cast<float>(r.transparency);
  });
  return image;
}

double cylcp_relative_tolerance(const CylField& field, const render::Camera& camera, int width,
                                int height, double relative, const render::RenderControl& control,
                                const render::ClipRegion& clip) {
  const render::Image quick =
      render_cylpc(field, camera, width, height,
                   render::PcOptions{std::min(field.grid().dr, field.grid().dy)}, control.quiet());
  return render::anchored_tolerance(
      quick, camera, relative, [&](const render::Ray& ray, double quick_value) {
        // A coarse tolerance: 1% of the candidate's own
        // brightness is enough to anchor on.
        CylCpOptions o{0.01 * quick_value};
        o.clip = clip;  // the clipped image's pixels (never looser than asked)
        return cast_cylcp(field, ray, o).intensity.lower;
      });
}

}  // namespace echo4d::recon
