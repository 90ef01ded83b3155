// recon::RectOccupancy: a coarse cell marked clear really has a zero interpolant over its whole
// region and half a fine cell around it (dense sampling of the volume itself), a cell holding a
// non-zero sample is never clear, and the marking is not vacuous on sparse volumes. And pc's
// empty-space skipping over it is exact: bit for bit the full march.
#include "recon/rect_occupancy.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "recon/rect_raycast.h"

namespace echo4d::recon {
namespace {

// Zero except a few random boxes of random positive σ and/or ε; anisotropic spacing.
grid::RectVolume sparse_volume(std::mt19937& rng, const std::array<int, 3>& dims) {
  grid::RectVolume v(dims, {-3, 1.5, 2}, {0.7, 1.0, 1.3});
  std::uniform_real_distribution<double> u(0, 1);
  const int boxes = 1 + static_cast<int>(rng() % 4);
  for (int b = 0; b < boxes; ++b) {
    std::array<int, 3> lo{}, hi{};
    for (int a = 0; a < 3; ++a) {
      lo[a] = static_cast<int>(rng() % static_cast<unsigned>(dims[a]));
      hi[a] = std::min(dims[a] - 1, lo[a] + static_cast<int>(rng() % 4));
    }
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int i = lo[0]; i <= hi[0]; ++i)
          v.set(i, j, k, u(rng) < 0.3 ? 0.0 : u(rng), u(rng) < 0.3 ? 0.0 : u(rng));
  }
  return v;
}

TEST(RectOccupancy, ClearCellsHaveAZeroInterpolantAroundThem) {
  const unsigned seed = 4242u;
  std::mt19937 rng(seed);
  long clear_cells = 0, busy_cells = 0;
  for (int trial = 0; trial < 25; ++trial) {
    const std::array<int, 3> dims{9 + static_cast<int>(rng() % 20),
                                  7 + static_cast<int>(rng() % 15),
                                  5 + static_cast<int>(rng() % 12)};
    const grid::RectVolume v = sparse_volume(rng, dims);
    for (const int block : {1, 2, 3, 8}) {
      const RectOccupancy occ(v, block);
      const auto c = occ.grid().cells();
      for (int a = 0; a < 3; ++a) ASSERT_GE(c[a] * block, v.cells()[a]);
      std::uniform_real_distribution<double> u(-0.5, block + 0.5);
      for (int kc = 0; kc < c[2]; ++kc)
        for (int jc = 0; jc < c[1]; ++jc)
          for (int ic = 0; ic < c[0]; ++ic) {
            const std::string where = "seed " + std::to_string(seed) + " trial " +
                                      std::to_string(trial) + " block " + std::to_string(block) +
                                      " coarse cell " + std::to_string(ic) + "," +
                                      std::to_string(jc) + "," + std::to_string(kc) +
                                      " (replay: --gtest_filter=RectOccupancy.*)";
            // Every sample inside the coarse cell's fine-cell range.
            bool any_live = false;
            for (int k = kc * block; k <= std::min((kc + 1) * block, dims[2] - 1); ++k)
              for (int j = jc * block; j <= std::min((jc + 1) * block, dims[1] - 1); ++j)
                for (int i = ic * block; i <= std::min((ic + 1) * block, dims[0] - 1); ++i)
                  any_live = any_live || v.sigma(i, j, k) != 0 || v.emission(i, j, k) != 0;
            if (!occ.clear({ic, jc, kc})) {
              ++busy_cells;
              continue;
            }
            ++clear_cells;
            ASSERT_FALSE(any_live) << where;
            // Dense random points within half a fine cell of the coarse cell (inside the box).
            for (int n = 0; n < 100; ++n) {
              Eigen::Vector3d g(ic * block + u(rng), jc * block + u(rng), kc * block + u(rng));
              for (int a = 0; a < 3; ++a) g[a] = std::clamp(g[a], 0.0, dims[a] - 1.0);
              const auto s = v.sample_grid(g);
              ASSERT_EQ(s.sigma, 0.0) << where << " at " << g.transpose();
              ASSERT_EQ(s.emission, 0.0) << where << " at " << g.transpose();
            }
          }
    }
  }
  EXPECT_GT(clear_cells, 1000);  // not vacuous: sparse volumes have clear blocks ...
  EXPECT_GT(busy_cells, 100);    // ... and busy ones
}

TEST(RectOccupancy, AnEmptyVolumeIsAllClearAndOneSampleMarksItsBlock) {
  grid::RectVolume v({10, 6, 5}, {0, 0, 0}, {1, 1, 1});
  EXPECT_EQ(RectOccupancy(v, 4).clear_fraction(), 1.0);
  v.set(9, 5, 4, 0.0, 1e-300);  // one tiny emission at the far corner
  const RectOccupancy occ(v, 4);
  const auto c = occ.grid().cells();
  EXPECT_FALSE(occ.clear({c[0] - 1, c[1] - 1, c[2] - 1}));
  EXPECT_TRUE(occ.clear({0, 0, 0}));
}

// cast_pc with exact empty-space skipping (recon/pc_march.h, over a RectOccupancy) against the
// full march: bit for bit equal on sparse random volumes and hard rays (axis-aligned, in cell
// faces and along edges, origin inside, grazing the box, through empty parts only), with
// skipping actually happening.
TEST(RectPcSkip, EqualsTheFullMarchBitForBit) {
  const unsigned seed = 777u;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  long compared = 0, skipped_samples = 0;
  for (int trial = 0; trial < 30; ++trial) {
    const std::array<int, 3> dims{9 + static_cast<int>(rng() % 24),
                                  7 + static_cast<int>(rng() % 18),
                                  5 + static_cast<int>(rng() % 14)};
    const grid::RectVolume v = sparse_volume(rng, dims);
    const Eigen::AlignedBox3d box = v.bounds();
    const Eigen::Vector3d lo = box.min(), hi = box.max(), size = hi - lo;
    const Eigen::Vector3d spacing = v.spacing();
    for (const int block : {1, 2, 4, 8}) {
      const RectOccupancy occ(v, block);
      std::vector<render::Ray> rays;
      for (int n = 0; n < 60; ++n) {
        // From outside towards a random point inside.
        const Eigen::Vector3d target(lo.x() + u(rng) * size.x(), lo.y() + u(rng) * size.y(),
                                     lo.z() + u(rng) * size.z());
        Eigen::Vector3d d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
        d.normalize();
        rays.push_back({target - 2 * size.norm() * d, d});
        rays.push_back({target, d});  // origin inside
      }
      for (int axis = 0; axis < 3; ++axis) {
        for (int n = 0; n < 8; ++n) {
          // Axis-aligned, on sample planes (cell faces and edges) and off them.
          Eigen::Vector3d o(lo.x() + u(rng) * size.x(), lo.y() + u(rng) * size.y(),
                            lo.z() + u(rng) * size.z());
          for (int b = 0; b < 3; ++b)
            if (b != axis && n % 2 == 0)
              o[b] =
                  lo[b] + spacing[b] * static_cast<double>(rng() % static_cast<unsigned>(dims[b]));
          o[axis] = lo[axis] - 1;
          Eigen::Vector3d d = Eigen::Vector3d::Zero();
          d[axis] = 1;
          rays.push_back({o, d});
          o[axis] = hi[axis] + 1;
          rays.push_back({o, -d});
        }
        // Grazing: in the box's face plane.
        Eigen::Vector3d o = lo - Eigen::Vector3d::Ones();
        o[axis] = lo[axis];
        Eigen::Vector3d d = size;
        d[axis] = 0;
        rays.push_back({o, d.normalized()});
      }
      for (const double step : {0.37, 1.0, 2.5}) {
        PcOptions full{step};
        full.skip_empty = false;
        const PcOptions skip{step};
        for (std::size_t r = 0; r < rays.size(); ++r) {
          const PcResult a = cast_pc(v, rays[r], full);
          const PcResult b = cast_pc(v, rays[r], skip, &occ);
          ASSERT_EQ(a.intensity, b.intensity)
              << "seed " << seed << " trial " << trial << " block " << block << " step " << step
              << " ray " << r << " (replay: --gtest_filter=RectPcSkip.*)";
          ASSERT_EQ(a.transparency, b.transparency)
              << "seed " << seed << " trial " << trial << " block " << block << " ray " << r;
          ASSERT_LE(b.samples, a.samples);
          skipped_samples += a.samples - b.samples;
          ++compared;
        }
      }
    }
  }
  EXPECT_GT(compared, 10000);
  EXPECT_GT(skipped_samples, compared);  // skipping happened: more than one step per ray
}

}  // namespace
}  // namespace echo4d::recon
