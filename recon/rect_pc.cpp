#include "recon/rect_pc.h"

#include <algorithm>
#include <cmath>

#include "recon/rect_traversal.h"
#include "render/pixel_loop.h"
#include "render/util/error.h"

namespace echo4d::recon {

PcResult cast_pc(const grid::RectVolume& volume, const render::Ray& ray, const PcOptions& options,
                 const RectOccupancy* occupancy) {
  ECHO4D_CHECK_MSG(std::isfinite(options.step) && options.step > 0, "step " << options.step);
  ECHO4D_CHECK_MSG(options.cutoff >= 0 && options.cutoff < 1, "cutoff " << options.cutoff);
  const BoxClip clip = clip_to_volume_uncertified(volume, ray);
  if (!clip.hit) return PcResult{};
  const Eigen::Vector3d grid_origin = volume.to_grid(ray.origin);
  const Eigen::Vector3d grid_direction =
      (ray.direction.array() / volume.spacing().array()).matrix();
  const auto sample_at = [&](double t, double& sigma, double& emission) {
    const auto sample = volume.sample_grid(grid_origin + t * grid_direction);
    sigma = sample.sigma;
    emission = sample.emission;
  };
  const bool skip = occupancy && options.skip_empty;
  if (!skip && options.cutoff == 0)
    return march_piecewise_constant(clip.t_enter, clip.t_exit, options.step, sample_at);
  StepMarch march(clip.t_enter, clip.t_exit, options.step, options.cutoff, sample_at);
  if (!skip) {
    march.march_until(march.steps());
    return march.result();
  }
  // The coarse box holds the fine one, so its walk covers [t_enter, t_exit] up to rounding;
  // parts it does not cover (rounding at the box) are marched as if not clear.
  double covered = clip.t_enter;
  traverse(occupancy->grid(), ray, [&](const CellSegment& segment) {
    if (segment.t_enter > clip.t_exit) return false;
    if (segment.t_enter > covered) march.march_span(covered, segment.t_enter);
    covered = std::max(covered, segment.t_exit);
    if (!occupancy->clear(segment.cell)) march.march_span(segment.t_enter, segment.t_exit);
    return !march.stopped();
  });
  if (covered < clip.t_exit) march.march_span(covered, clip.t_exit);
  return march.result();
}

render::Image render_pc(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const PcOptions& options, bool show_progress,
                        const RectOccupancy* occupancy) {
  render::Image image(width, height);
  auto& estimate = image.add_layer("estimate");
  auto& transparency = image.add_layer("transparency");
  // The occupancy grid costs one pass over the samples: small beside an image's marching.
  const RectOccupancy built =
      options.skip_empty && !occupancy ? RectOccupancy(volume, kPcSkipBlock) : RectOccupancy();
  const RectOccupancy* skip = !options.skip_empty ? nullptr : occupancy ? occupancy : &built;
  render::for_each_pixel(width, height, show_progress, "pc render", [&](int x, int y) {
    const PcResult r = cast_pc(volume, camera.pixel_ray(x, y, width, height), options, skip);
    estimate[image.index(x, y)] = static_cast<float>(r.intensity);
    transparency[image.index(x, y)] = static_cast<float>(r.transparency);
  });
  return image;
}

}  // namespace echo4d::recon
