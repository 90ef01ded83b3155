#include "recon/rect_raycast.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <functional>
#include <limits>
#include <numeric>
#include <vector>

#include "recon/rect_traversal.h"
#include "render/float_bits.h"
#include "render/interval.h"
#include "render/pixel_loop.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::recon {
namespace {

using render::Amended;
using render::Composite;
using render::Interval;
using render::next_down;
using render::next_up;

// One cell segment of the ray with what the two passes of cast_cp need.
struct SegmentRecord {
  CellSegment segment;
  render::CellValues cell;
  bool empty = false;        // every corner σ = ε = 0: I = 0 and T = 1 exactly
  double rest_upper = 0;     // certified upper bound of the intensity of this and all later
                             // segments composited (absorption lower bound, emission upper)
  double rest_estimate = 0;  // midpoint piecewise-constant estimate of the same
};

// Trilinear value at cell coordinates p from 8 corners (index a + 2b + 4c).
double trilinear(const std::array<double, 8>& v, const Eigen::Vector3d& p) {
  const double x = p[0], y = p[1], z = p[2];
  const double c00 = v[0] * (1 - x) + v[1] * x, c10 = v[2] * (1 - x) + v[3] * x;
  const double c01 = v[4] * (1 - x) + v[5] * x, c11 = v[6] * (1 - x) + v[7] * x;
  return (c00 * (1 - y) + c10 * y) * (1 - z) + (c01 * (1 - y) + c11 * y) * z;
}

// Upper bounds of one segment's I and T from the cell's corner extremes: along the segment
// σ >= σ_min and ε <= ε_max (a trilinear value lies between its corners), so
// I <= ε_max · min(L, 1/σ_min) and T <= e^{−σ_min L}, each rounded up.
void piece_upper_bounds(const render::CellValues& cell, double length, double& intensity_upper,
                        double& transparency_upper) {
  const double sigma_min = *std::min_element(cell.sigma.begin(), cell.sigma.end());
  const double emission_max = *std::max_element(cell.emission.begin(), cell.emission.end());
  double reach = length;  // the largest ∫ e^{−∫σ} can be
  if (sigma_min > 0) reach = std::min(reach, next_up(1 / sigma_min));
  intensity_upper = next_up(emission_max * reach);
  transparency_upper = std::min(1.0, render::exp(Interval(-next_down(sigma_min * length))).hi());
}

// Collects the segments and fills rest_upper / rest_estimate back to front.
void collect_segments(const grid::RectVolume& volume, const render::Ray& ray,
                      std::vector<SegmentRecord>& records) {
  records.clear();
  traverse(volume, ray, [&](const CellSegment& s) {
    SegmentRecord& r = records.emplace_back();
    r.segment = s;
    r.cell = volume.cell_unchecked(s.cell[0], s.cell[1], s.cell[2]);
    r.empty =
        std::all_of(r.cell.sigma.begin(), r.cell.sigma.end(), [](double v) { return v == 0; }) &&
        std::all_of(r.cell.emission.begin(), r.cell.emission.end(),
                    [](double v) { return v == 0; });
  });
  double rest_upper = 0, rest_estimate = 0;
  for (auto it = records.rbegin(); it != records.rend(); ++it) {
    if (!it->empty) {
      const double length = it->segment.length();
      double i_up = 0, t_up = 1;
      piece_upper_bounds(it->cell, length, i_up, t_up);
      rest_upper = next_up(i_up + next_up(t_up * rest_upper));
      const Eigen::Vector3d mid = 0.5 * (it->segment.from + it->segment.to);
      const double sigma = trilinear(it->cell.sigma, mid);
      const double emission = trilinear(it->cell.emission, mid);
      rest_estimate = constant_piece_intensity(sigma, emission, length) +
                      std::exp(-sigma * length) * rest_estimate;
    }
    it->rest_upper = rest_upper;
    it->rest_estimate = rest_estimate;
  }
}

Composite as_composite(const render::SegmentResult& r) {
  return Composite{r.intensity, r.transparency};
}

}  // namespace

// Tolerance allocation. With n segments and per-segment budget β = δ/n, the width of the
// composited intensity interval is at most (expanding the interval products one factor at a
// time, all terms >= 0)
//     Σ_k T̄_front(k) · ( |I_k| + |T_k| · R̄_{k+1} )
// where T̄_front is the certified upper bound of the transparency in front of segment k, |·| an
// interval's width and R̄_{k+1} a certified upper bound of everything behind it. Asking each
// segment for tolerance β / (T̄_front · (1 + R̄_{k+1})) (integrate_segment meets it for I and T)
// keeps the total <= δ. This is the thesis's δ/(n·T_front) with the transparency's own
// uncertainty accounted for, which the thesis left out. Early termination: once
// T̄_front · R̄_k is within the budget of the segments not yet integrated, the rest is enclosed
// by [0, T̄_front · R̄_k] instead of integrated.
CpResult cast_cp(const grid::RectVolume& volume, const render::Ray& ray, const CpOptions& options) {
  ECHO4D_CHECK_MSG(std::isfinite(options.tolerance) && options.tolerance > 0,
                   "tolerance " << options.tolerance);
  thread_local std::vector<SegmentRecord> records;
  collect_segments(volume, ray, records);

  CpResult result;
  result.segments = static_cast<long>(records.size());
  Composite front;  // I = [0,0,0], T = [1,1,1]
  // A little margin for the rounding of the compositing itself (a few ulps per segment).
  const double budget =
      records.empty() ? 0 : options.tolerance * (1 - 1e-9) / static_cast<double>(records.size());
  for (std::size_t k = 0; k < records.size(); ++k) {
    const SegmentRecord& r = records[k];
    if (r.empty) continue;
    const double t_front_upper = front.transparency.upper;
    const double remaining_budget = budget * static_cast<double>(records.size() - k);
    const double rest_bound = next_up(t_front_upper * r.rest_upper);
    if (rest_bound <= remaining_budget) {
      // Everything from here on adds at most rest_bound: enclose it without integrating.
      const double estimate = front.transparency.estimate * r.rest_estimate;
      front.intensity.upper = next_up(front.intensity.upper + rest_bound);
      front.intensity.estimate += std::min(estimate, rest_bound);
      front.transparency.lower = 0;
      result.terminated_early = true;
      break;
    }
    const double behind = k + 1 < records.size() ? records[k + 1].rest_upper : 0.0;
    double tolerance = budget / next_up(t_front_upper * next_up(1 + behind));
    if (!std::isfinite(tolerance)) tolerance = std::numeric_limits<double>::max();
    const render::SegmentResult s = render::integrate_segment(
        r.cell, r.segment.from, r.segment.to, r.segment.length(), options.rule, tolerance);
    ++result.quadratures;
    result.evaluations += s.evaluations;
    render::composite_behind(front, as_composite(s));
  }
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

PcResult cast_pc(const grid::RectVolume& volume, const render::Ray& ray, const PcOptions& options) {
  ECHO4D_CHECK_MSG(std::isfinite(options.step) && options.step > 0, "step " << options.step);
  PcResult result;
  const BoxClip clip = clip_to_volume(volume, ray);
  if (!clip.hit) return result;
  const Eigen::Vector3d grid_origin = volume.to_grid(ray.origin);
  const Eigen::Vector3d grid_direction =
      (ray.direction.array() / volume.spacing().array()).matrix();
  return march_piecewise_constant(
      clip.t_enter, clip.t_exit, options.step, [&](double t, double& sigma, double& emission) {
        const auto sample = volume.sample_grid(grid_origin + t * grid_direction);
        sigma = sample.sigma;
        emission = sample.emission;
      });
}

render::Image render_cp(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const CpOptions& options, RenderStats* stats,
                        bool show_progress) {
  render::Image image(width, height);
  render::CertifiedLayers layers(image);
  std::vector<CpResult> results(image.pixel_count());
  render::for_each_pixel(width, height, show_progress, "cp render", [&](int x, int y) {
    results[image.index(x, y)] = cast_cp(volume, camera.pixel_ray(x, y, width, height), options);
  });
  RenderStats s;
  for (std::size_t n = 0; n < results.size(); ++n) {
    const CpResult& r = results[n];
    layers.store(n, r.intensity);
    s.add(r.quadratures, r.segments, r.met, r.intensity);
  }
  if (stats) *stats = s;
  return image;
}

render::Image render_pc(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const PcOptions& options, bool show_progress) {
  render::Image image(width, height);
  auto& estimate = image.add_layer("estimate");
  auto& transparency = image.add_layer("transparency");
  render::for_each_pixel(width, height, show_progress, "pc render", [&](int x, int y) {
    const PcResult r = cast_pc(volume, camera.pixel_ray(x, y, width, height), options);
    estimate[image.index(x, y)] = static_cast<float>(r.intensity);
    transparency[image.index(x, y)] = static_cast<float>(r.transparency);
  });
  return image;
}

double relative_tolerance(const grid::RectVolume& volume, const render::Camera& camera, int width,
                          int height, double relative, render::Rule rule, int candidates) {
  ECHO4D_CHECK(relative > 0 && std::isfinite(relative) && candidates > 0);
  // 1. Cheap, uncertified: which pixels are probably the brightest.
  const double coarse_step = volume.spacing().minCoeff();
  const render::Image coarse = render_pc(volume, camera, width, height, PcOptions{coarse_step});
  const std::vector<float>& values = coarse.layer("estimate");
  std::vector<std::size_t> order(values.size());
  std::iota(order.begin(), order.end(), 0);
  const std::size_t keep =
      std::min<std::size_t>(static_cast<std::size_t>(candidates), order.size());
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(keep), order.end(),
                    [&](std::size_t a, std::size_t b) { return values[a] > values[b]; });
  // 2. Certified: a lower bound for each candidate, at 1% of its pc value (the lower bound is
  //    then within about 1% of the pixel's true intensity, so δ is at most ~1% tighter than
  //    asked). The largest lower bound is <= the true brightest pixel's intensity.
  double best_lower = 0;
  for (std::size_t c = 0; c < keep; ++c) {
    const std::size_t n = order[c];
    if (!(values[n] > 0)) break;
    const int x = static_cast<int>(n % static_cast<std::size_t>(width));
    const int y = static_cast<int>(n / static_cast<std::size_t>(width));
    const CpResult r =
        cast_cp(volume, camera.pixel_ray(x, y, width, height), CpOptions{0.01 * values[n], rule});
    best_lower = std::max(best_lower, r.intensity.lower);
  }
  return relative * best_lower;
}

}  // namespace echo4d::recon
