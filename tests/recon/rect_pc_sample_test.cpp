// recon::cast_pc and render_pc compute what pc always computed: the march of render/pc_march.h
// sampled by RectVolume::sample_grid at g0 + t·dg (the ray in grid coordinates), bit for bit,
// with and without early termination, on dense random volumes (every corner of every cell
// live) and hard rays; and render_pc is cast_pc per pixel, with and without skipping. This pins
// pc's own trilinear sampler (one gather of both fields) to the volume's.
#include <gtest/gtest.h>

#include <random>
#include <string>
#include <vector>

#include "recon/rectilinear/rect_pc.h"
#include "recon/rectilinear/rect_traversal.h"

namespace echo4d::recon {
namespace {

// Random σ and ε in [0, 1), a fifth of them exactly 0, some tiny; anisotropic spacing.
grid::RectVolume dense_volume(std::mt19937& rng, const std::array<int, 3>& dims) {
  grid::RectVolume v(dims, {1.25, -2, 0.5}, {0.9, 1.1, 0.6});
  std::uniform_real_distribution<double> u(0, 1);
  const auto value = [&] {
    const double r = u(rng);
    return r < 0.2 ? 0.0 : r < 0.25 ? 1e-200 * u(rng) : u(rng);
  };
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) v.set(i, j, k, value(), value());
  return v;
}

// The march as pc defines it, sampled by the volume's own trilinear interpolation.
render::PcResult reference_pc(const grid::RectVolume& v, const render::Ray& ray, double step,
                              double cutoff) {
  const BoxClip clip = clip_to_volume_uncertified(v, ray);
  if (!clip.hit) return render::PcResult{};
  const Eigen::Vector3d g0 = v.to_grid(ray.origin);
  const Eigen::Vector3d dg = (ray.direction.array() / v.spacing().array()).matrix();
  const auto sample_at = [&](double t, double& sigma, double& emission) {
    const auto s = v.sample_grid(g0 + t * dg);
    sigma = s.sigma;
    emission = s.emission;
  };
  render::StepMarch march(clip.t_enter, clip.t_exit, step, cutoff, sample_at);
  march.march_until(march.steps());
  return march.result();
}

TEST(RectPcSample, EqualsTheMarchOverTheVolumesOwnSamplesBitForBit) {
  const unsigned seed = 2718u;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  long compared = 0, sampled = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const std::array<int, 3> dims{2 + static_cast<int>(rng() % 14),
                                  2 + static_cast<int>(rng() % 12),
                                  2 + static_cast<int>(rng() % 10)};
    const grid::RectVolume v = dense_volume(rng, dims);
    const Eigen::AlignedBox3d box = v.bounds();
    const Eigen::Vector3d lo = box.min(), hi = box.max(), size = hi - lo;
    std::vector<render::Ray> rays;
    for (int n = 0; n < 80; ++n) {
      const Eigen::Vector3d target(lo.x() + u(rng) * size.x(), lo.y() + u(rng) * size.y(),
                                   lo.z() + u(rng) * size.z());
      Eigen::Vector3d d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
      d.normalize();
      rays.push_back({target - 2 * size.norm() * d, d});
      rays.push_back({target, d});  // origin inside
    }
    for (int axis = 0; axis < 3; ++axis) {
      // Axis-aligned in a sample plane and along a sample edge (the cell and fraction chosen at
      // an exact sample coordinate), and in the box's last planes (the clamped last cell).
      Eigen::Vector3d o = lo, d = Eigen::Vector3d::Zero();
      d[axis] = 1;
      for (int b = 0; b < 3; ++b)
        if (b != axis)
          o[b] = lo[b] + v.spacing()[b] * static_cast<double>(rng() % unsigned(dims[b]));
      o[axis] = lo[axis] - 1;
      rays.push_back({o, d});
      Eigen::Vector3d top = hi;
      top[axis] = hi[axis] + 1;
      rays.push_back({top, -d});
    }
    for (const double step : {0.05, 0.37, 1.0, 3.0}) {
      for (const double cutoff : {0.0, 0.5}) {
        render::PcOptions options{step};
        options.cutoff = cutoff;
        options.skip_empty = false;
        for (std::size_t r = 0; r < rays.size(); ++r) {
          const render::PcResult want = reference_pc(v, rays[r], step, cutoff);
          const render::PcResult got = cast_pc(v, rays[r], options);
          const std::string where = "seed " + std::to_string(seed) + " trial " +
                                    std::to_string(trial) + " step " + std::to_string(step) +
                                    " cutoff " + std::to_string(cutoff) + " ray " +
                                    std::to_string(r) + " (replay: --gtest_filter=RectPcSample.*)";
          ASSERT_EQ(got.intensity, want.intensity) << where;
          ASSERT_EQ(got.transparency, want.transparency) << where;
          sampled += want.samples;
          ++compared;
        }
      }
    }
  }
  EXPECT_GT(compared, 10000);
  EXPECT_GT(sampled, 100000);
}

TEST(RectPcSample, RenderIsCastPerPixelWithAndWithoutSkipping) {
  const unsigned seed = 1618u;
  std::mt19937 rng(seed);
  grid::RectVolume v = dense_volume(rng, {17, 13, 11});
  // Clear a corner region so that skipping happens.
  for (int k = 0; k < 11; ++k)
    for (int j = 0; j < 13; ++j)
      for (int i = 0; i < 9; ++i) v.set(i, j, k, 0, 0);
  const render::Camera camera = render::Camera::framing(v.bounds(), 1.25);
  const int w = 40, h = 32;
  const RectOccupancy occupancy(v, 4);
  for (const bool skip : {false, true}) {
    render::PcOptions options{0.45};
    options.skip_empty = skip;
    const render::Image image = render_pc(v, camera, w, h, options, {}, &occupancy);
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const render::PcResult want = reference_pc(v, camera.pixel_ray(x, y, w, h), 0.45, 0);
        ASSERT_EQ(image.layer("estimate")[image.index(x, y)], static_cast<float>(want.intensity))
            << "seed " << seed << " skip " << skip << " pixel " << x << "," << y
            << " (replay: --gtest_filter=RectPcSample.Render*)";
        ASSERT_EQ(image.layer("transparency")[image.index(x, y)],
                  static_cast<float>(want.transparency))
            << "seed " << seed << " skip " << skip << " pixel " << x << "," << y;
      }
  }
}

}  // namespace
}  // namespace echo4d::recon
