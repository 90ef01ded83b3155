#include "recon/rectilinear/rect_pc.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>

#include "recon/rectilinear/rect_traversal.h"
#include "render/image_driver.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

// Trilinear σ and ε at grid coordinates with exactly RectVolume::sample_grid's arithmetic (the
// same clamp, cell, fractions, weights (wx·wy)·wz and corner order of the sums), so pc computes
// what it always did, bit for bit (RectPcSample.*), without what a general sample costs per call:
// the out-of-line call, the 16-value CellValues copy, recomputing each weight from scratch. The 8
// corners of both fields are read straight from the two arrays and share the weights.
class TrilinearSampler {
 public:
  explicit TrilinearSampler(const grid::RectVolume& volume)
      : sigma_(volume.sigma_values().data()), emission_(volume.emission_values().data()) {
    const auto& dims = volume.dims();
    for (int a = 0; a < 3; ++a) {
      top_[a] = static_cast<double>(dims[a] - 1);
      last_cell_[a] = dims[a] - 2;
    }
    offsets_ = volume.corner_offsets();
  }

  void operator()(const Eigen::Vector3d& grid, double& sigma, double& emission) const {
    int cell[3];
    double frac[3];
    for (int a = 0; a < 3; ++a) {
      const double g = std::clamp(grid[a], 0.0, top_[a]);
      cell[a] = std::min(static_cast<int>(g), last_cell_[a]);  // g >= 0, so the cast floors
      frac[a] = g - cell[a];
    }
    const std::size_t base = static_cast<std::size_t>(cell[0]) +
                             offsets_[2] * static_cast<std::size_t>(cell[1]) +
                             offsets_[4] * static_cast<std::size_t>(cell[2]);
    const double x0 = 1 - frac[0], x1 = frac[0], y0 = 1 - frac[1], y1 = frac[1];
    const double z0 = 1 - frac[2], z1 = frac[2];
    const double xy[4] = {x0 * y0, x1 * y0, x0 * y1, x1 * y1};
    const double* s = sigma_ + base;
    const double* e = emission_ + base;
    const std::size_t dy = offsets_[2], dz = offsets_[4], dyz = offsets_[6];
    const double w[8] = {xy[0] * z0, xy[1] * z0, xy[2] * z0, xy[3] * z0,
                         xy[0] * z1, xy[1] * z1, xy[2] * z1, xy[3] * z1};
    // Corner order and summation order as sample_grid's (bit-identical sums).
    const double sum_sigma = 0 + w[0] * s[0] + w[1] * s[1] + w[2] * s[dy] + w[3] * s[dy + 1] +
                             w[4] * s[dz] + w[5] * s[dz + 1] + w[6] * s[dyz] + w[7] * s[dyz + 1];
    const double sum_emission = 0 + w[0] * e[0] + w[1] * e[1] + w[2] * e[dy] + w[3] * e[dy + 1] +
                                w[4] * e[dz] + w[5] * e[dz + 1] + w[6] * e[dyz] + w[7] * e[dyz + 1];
    sigma = sum_sigma;
    emission = sum_emission;
  }

 private:
  const double* sigma_;
  const double* emission_;
  double top_[3];
  int last_cell_[3];
  std::array<std::size_t, 8> offsets_{};  // RectVolume::corner_offsets(): [2] = y, [4] = z stride
};

// What every ray of one image shares.
struct PcVolume {
  const grid::RectVolume& volume;
  TrilinearSampler sampler;
};

render::PcResult cast(const PcVolume& pv, const render::Ray& ray, const render::PcOptions& options,
                      const RectOccupancy* occupancy) {
  const BoxClip clip = clip_to_volume_uncertified(pv.volume, ray, options.clip);
  if (!clip.hit) return render::PcResult{};
  // Exactly to_grid's and the clip's expressions: the walk, the clip and the samples see one ray.
  const Eigen::Vector3d g0 = pv.volume.to_grid(ray.origin);
  const Eigen::Vector3d dg = (ray.direction.array() / pv.volume.spacing().array()).matrix();
  const auto sample_at = [&](double t, double& sigma, double& emission) {
    pv.sampler(g0 + t * dg, sigma, emission);
  };
  const bool skip = occupancy && options.skip_empty;
  if (!skip && options.cutoff == 0)
    return render::march_piecewise_constant(clip.t_enter, clip.t_exit, options.step, sample_at);
  render::StepMarch march(clip.t_enter, clip.t_exit, options.step, options.cutoff, sample_at);
  if (!skip) {
    march.march_until(march.steps());
    return march.result();
  }
  occupancy->busy_spans(g0, dg, clip.t_enter, clip.t_exit, [&](double lo, double hi) {
    march.march_span(lo, hi);
    return !march.stopped();
  });
  return march.result();
}

void check(const render::PcOptions& options) {
  ECHO4D_CHECK_MSG(std::isfinite(options.step) && options.step > 0, "step " << options.step);
  ECHO4D_CHECK_MSG(options.cutoff >= 0 && options.cutoff < 1, "cutoff " << options.cutoff);
}

}  // namespace

render::PcResult cast_pc(const grid::RectVolume& volume, const render::Ray& ray,
                         const render::PcOptions& options, const RectOccupancy* occupancy) {
  check(options);
  return cast(PcVolume{volume, TrilinearSampler(volume)}, ray, options, occupancy);
}

render::Image render_pc(const grid::RectVolume& volume, const render::Camera& camera, int width,
                        int height, const render::PcOptions& options,
                        const render::RenderControl& control, const RectOccupancy* occupancy) {
  check(options);
  render::Image image(width, height);
  auto& estimate = image.add_layer("estimate");
  auto& transparency = image.add_layer("transparency");
  // The occupancy grid costs one pass over the samples: small beside an image's marching.
  const RectOccupancy built =
      options.skip_empty && !occupancy ? RectOccupancy(volume, kPcSkipBlock) : RectOccupancy();
  const RectOccupancy* skip = !options.skip_empty ? nullptr : occupancy ? occupancy : &built;
  const PcVolume pv{volume, TrilinearSampler(volume)};
  render::for_each_pixel(width, height, control.labelled("pc render"), [&](int x, int y) {
    const render::PcResult r = cast(pv, camera.pixel_ray(x, y, width, height), options, skip);
    estimate[image.index(x, y)] = static_cast<float>(r.intensity);
    transparency[image.index(x, y)] = static_cast<float>(r.transparency);
  });
  return image;
}

}  // namespace echo4d::recon
