#include "recon/cylindrical/cyl_mip.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <optional>
#include <queue>
#include <vector>

#include "recon/cylindrical/cyl_piece.h"
#include "recon/cylindrical/cyl_traversal.h"
#include "render/float_bits.h"
#include "render/image_driver.h"
#include "render/util/error.h"

namespace echo4d::recon {

grid::CylindricalVolume mip_volume(const grid::CylindricalVolume& echo, const EchoMapping& mapping,
                                   const render::RenderControl& control) {
  mapping.validate();
  const std::vector<float> v = speckle_reduced(echo, mapping.smoothing_passes, control);
  grid::CylindricalVolume out(echo.grid(), {"absorption", "emission"});
  std::copy(echo.coverage().begin(), echo.coverage().end(), out.coverage().begin());
  auto a = out.field(0), e = out.field(1);
  for (std::size_t n = 0; n < v.size(); ++n) {
    // Not-data samples are empty space, as for the other renderers (map_echo).
    const float value = echo.coverage()[n] == grid::kNotData ? 0.0f : std::max(0.0f, v[n]);
    a[n] = value;
    e[n] = value;
  }
  return out;
}

namespace {

struct Piece {
  double ta, tb;
  double upper;  // certified upper bound of the field over [ta, tb]
  bool operator<(const Piece& other) const { return upper < other.upper; }  // max-heap
};

}  // namespace

struct CylMipScratch::Impl {
  std::vector<Piece> heap;
  CylPieceScratch piece;
};
CylMipScratch::CylMipScratch() : impl_(std::make_unique<Impl>()) {}
CylMipScratch::~CylMipScratch() = default;
CylMipScratch::CylMipScratch(CylMipScratch&&) noexcept = default;
CylMipScratch& CylMipScratch::operator=(CylMipScratch&&) noexcept = default;

render::CertifiedRay cast_cylmip(const CylField& field, const render::Ray& ray,
                                 const CylMipOptions& options, CylMipScratch* scratch) {
  ECHO4D_CHECK(options.tolerance >= 0);
  render::CertifiedRay result;
  const grid::CylindricalGrid& grid = field.grid();
  CylTraversal walk(grid, ray, options.clip);
  if (!walk.hit()) {
    result.intensity = {0, 0, 0};
    result.met = true;
    return result;
  }
  const CylRayGeometry geometry(ray);
  std::optional<CylMipScratch> local;
  if (!scratch) scratch = &local.emplace();
  CylPieceScratch& piece_scratch = scratch->impl().piece;
  double best_lower = 0;  // the field is >= 0 everywhere, so 0 is a valid lower bound
  auto point_lower = [&](double t) {
    ++result.quadratures;
    return cyl_piece_bounds(field, geometry, t, t, &piece_scratch).sigma.lower;
  };
  auto piece = [&](double ta, double tb) {
    ++result.quadratures;
    return Piece{ta, tb, cyl_piece_bounds(field, geometry, ta, tb, &piece_scratch).sigma.upper};
  };
  std::vector<Piece>& heap = scratch->impl().heap;
  heap.clear();
  double settled_upper = 0;  // uppers of pieces dropped for being within tolerance of the lower
  // The exact part inside the volume may extend past the computed clip by t_error.
  const CylClip& clip = walk.clip();
  CylSegment segment;
  while (walk.next(segment)) {
    ++result.segments;
    double ta = segment.t_enter, tb = segment.t_exit;
    if (ta <= clip.t_enter) ta = std::max(0.0, clip.t_enter - clip.t_error);
    if (tb >= clip.t_exit) tb = clip.t_exit + clip.t_error;
    best_lower = std::max(best_lower, point_lower(0.5 * (ta + tb)));
    heap.push_back(piece(ta, tb));
  }
  std::make_heap(heap.begin(), heap.end());
  auto drop_settled = [&] {
    while (!heap.empty() && heap.front().upper <= best_lower + options.tolerance) {
      settled_upper = std::max(settled_upper, heap.front().upper);
      std::pop_heap(heap.begin(), heap.end());
      heap.pop_back();
    }
  };
  // Pieces too short to split (their midpoint is one of their ends) stay as they are.
  while (true) {
    drop_settled();
    if (heap.empty() || result.quadratures >= options.max_pieces) break;
    std::pop_heap(heap.begin(), heap.end());
    const Piece p = heap.back();
    heap.pop_back();
    const double tm = 0.5 * (p.ta + p.tb);
    if (!(tm > p.ta && tm < p.tb)) {
      settled_upper = std::max(settled_upper, p.upper);  // cannot refine: keep its bound
      continue;
    }
    best_lower =
        std::max({best_lower, point_lower(0.5 * (p.ta + tm)), point_lower(0.5 * (tm + p.tb))});
    for (const Piece& half : {piece(p.ta, tm), piece(tm, p.tb)}) {
      heap.push_back(half);
      std::push_heap(heap.begin(), heap.end());
    }
  }
  double upper = settled_upper;
  for (const Piece& p : heap) upper = std::max(upper, p.upper);
  // The maximum is at least any certified point value and at most every piece's upper bound.
  upper = std::max(upper, best_lower);
  result.intensity = {best_lower, best_lower, upper};
  result.met = upper - best_lower <= options.tolerance;
  return result;
}

double cast_cylmip_steps(const CylField& field, const render::Ray& ray, double step,
                         const render::ClipRegion& region) {
  ECHO4D_CHECK(step > 0);
  CylClip clip = clip_to_cylinder(field.grid(), ray);
  if (!clip.hit) return 0;
  if (region.active() && !render::clip_range(region, ray, clip.t_enter, clip.t_exit)) return 0;
  const grid::CylindricalGrid& g = field.grid();
  double best = 0;
  for (double t = clip.t_enter; t < clip.t_exit; t += step) {
    const double tm = 0.5 * (t + std::min(t + step, clip.t_exit));
    const Eigen::Vector3d p = ray.origin + tm * ray.direction;
    const Eigen::Vector3d rc = grid::cylindrical_from_cartesian(p);
    const Eigen::Vector3d index = g.to_index(rc.x(), rc.y(), rc.z());
    double sigma = 0, emission = 0;
    field.sample(index.x(), index.y(), index.z(), sigma, emission);
    best = std::max(best, sigma);
  }
  return best;
}

render::Image render_cylmip(const CylField& field, const render::Camera& camera, int width,
                            int height, const CylMipOptions& options, render::RenderStats* stats,
                            const render::RenderControl& control) {
  std::vector<render::CertifiedRay> results(static_cast<std::size_t>(width) *
                                            static_cast<std::size_t>(height));
  render::for_each_pixel_with<CylMipScratch>(
      width, height, control.labelled("cylmip render"), [&](int x, int y, CylMipScratch& scratch) {
        results[static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                static_cast<std::size_t>(x)] =
            cast_cylmip(field, camera.pixel_ray(x, y, width, height), options, &scratch);
      });
  return render::certified_image(width, height, results, stats, false);
}

render::Image render_cylmip_steps(const CylField& field, const render::Camera& camera, int width,
                                  int height, double step, const render::RenderControl& control,
                                  const render::ClipRegion& clip) {
  render::Image image(width, height);
  auto& estimate = image.add_layer("estimate");
  render::for_each_pixel(width, height, control.labelled("cylmip steps"), [&](int x, int y) {
    estimate[image.index(x, y)] = static_cast<float>(
        cast_cylmip_steps(field, camera.pixel_ray(x, y, width, height), step, clip));
  });
  return image;
}

double cylmip_relative_tolerance(const CylField& field, const render::Camera& camera, int width,
                                 int height, double relative, const render::RenderControl& control,
                                 const render::ClipRegion& clip) {
  const render::Image quick =
      render_cylmip_steps(field, camera, width, height, std::min(field.grid().dr, field.grid().dy),
                          control.quiet(), clip);
  return render::anchored_tolerance(
      quick, camera, relative, [&](const render::Ray& ray, double quick_value) {
        CylMipOptions o{0.01 * quick_value};
        o.clip = clip;  // the clipped image's pixels (never looser than asked)
        return cast_cylmip(field, ray, o).intensity.lower;
      });
}

}  // namespace echo4d::recon
