// recon::RectOccupancy: a coarse cell marked clear really has a zero interpolant over its whole
// region and half a fine cell around it (dense sampling of the volume itself), a cell holding a
// non-zero sample is never clear, and the marking is not vacuous on sparse volumes. Its lean
// coarse walk yields exactly the non-clear cells' parameter ranges. And pc's empty-space
// skipping over it is exact: bit for bit the full march.
#include "recon/rectilinear/rect_occupancy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "recon/rectilinear/rect_pc.h"
#include "recon/rectilinear/rect_traversal.h"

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

// Rays for the skipping tests: random ones from outside and from inside, and the hard cases of
// both coarse walks: axis-aligned on sample planes and off them, along block faces (a coordinate
// on a multiple of `block` in grid units) and block edges (two), oblique in a block face plane,
// diagonal through block corners, origin inside on a block corner, grazing the box in its face
// plane, and misses (pointing away, passing beside the box, parallel to a face just outside).
std::vector<render::Ray> skip_test_rays(std::mt19937& rng, const grid::RectVolume& v, int block) {
  std::uniform_real_distribution<double> u(0, 1);
  const Eigen::AlignedBox3d box = v.bounds();
  const Eigen::Vector3d lo = box.min(), hi = box.max(), size = hi - lo;
  const Eigen::Vector3d spacing = v.spacing();
  const auto dims = v.dims();
  const auto random_point = [&] {
    return Eigen::Vector3d(lo.x() + u(rng) * size.x(), lo.y() + u(rng) * size.y(),
                           lo.z() + u(rng) * size.z());
  };
  // World coordinate of a random block plane along axis b (inside the box).
  const auto block_plane = [&](int b) {
    const int planes = (dims[b] - 1) / block + 1;
    return lo[b] + spacing[b] * block * static_cast<double>(rng() % static_cast<unsigned>(planes));
  };
  std::vector<render::Ray> rays;
  for (int n = 0; n < 60; ++n) {
    // From outside towards a random point inside.
    const Eigen::Vector3d target = random_point();
    Eigen::Vector3d d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    d.normalize();
    rays.push_back({target - 2 * size.norm() * d, d});
    rays.push_back({target, d});  // origin inside
  }
  for (int axis = 0; axis < 3; ++axis) {
    for (int n = 0; n < 12; ++n) {
      // Axis-aligned: on sample planes (cell faces and edges), on block planes (faces for
      // n % 4 == 1, edges for n % 4 == 3) and off them.
      Eigen::Vector3d o = random_point();
      for (int b = 0; b < 3; ++b) {
        if (b == axis) continue;
        if (n % 4 == 0)
          o[b] = lo[b] + spacing[b] * static_cast<double>(rng() % static_cast<unsigned>(dims[b]));
        if (n % 4 == 3 || (n % 4 == 1 && b == (axis + 1) % 3)) o[b] = block_plane(b);
      }
      o[axis] = lo[axis] - 1;
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d[axis] = 1;
      rays.push_back({o, d});
      o[axis] = hi[axis] + 1;
      rays.push_back({o, -d});
      // Oblique in the block face plane through o (component `axis` of the direction zero).
      Eigen::Vector3d oblique(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
      oblique[axis] = 0;
      Eigen::Vector3d in_plane = random_point();
      in_plane[axis] = block_plane(axis);
      rays.push_back({in_plane, oblique.normalized()});
      rays.push_back({in_plane - 2 * size.norm() * oblique.normalized(), oblique.normalized()});
    }
    // Grazing: in the box's face plane.
    Eigen::Vector3d o = lo - Eigen::Vector3d::Ones();
    o[axis] = lo[axis];
    Eigen::Vector3d d = size;
    d[axis] = 0;
    rays.push_back({o, d.normalized()});
    // Miss: parallel to that face, just outside the box.
    o[axis] = lo[axis] - 1e-9 * size[axis];
    rays.push_back({o, d.normalized()});
  }
  for (int n = 0; n < 8; ++n) {
    // Diagonal in grid space through block corners, from a block corner inside and from
    // outside through it.
    Eigen::Vector3d corner;
    for (int b = 0; b < 3; ++b) corner[b] = block_plane(b);
    Eigen::Vector3d d(n & 1 ? 1 : -1, n & 2 ? 1 : -1, n & 4 ? 1 : -1);
    d = d.cwiseProduct(spacing).normalized();
    rays.push_back({corner, d});
    rays.push_back({corner - 2 * size.norm() * d, d});
  }
  // Misses: pointing away from the box, and passing beside it.
  const Eigen::Vector3d centre = box.center();
  for (int n = 0; n < 4; ++n) {
    Eigen::Vector3d d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    d.normalize();
    rays.push_back({centre + 2 * size.norm() * d, d});
    Eigen::Vector3d side = d.unitOrthogonal();
    rays.push_back({centre + 2 * size.norm() * side - 2 * size.norm() * d, d});
  }
  return rays;
}

// The lean coarse walk (RectOccupancy::busy_spans) against the coarse cell each point of the
// ray is in, found independently point by point (floor of the point's grid coordinates over
// the block): dense points strictly inside a non-clear coarse cell lie in a span, points
// strictly inside a clear one in none, and every point between spans (the parts a marcher
// skips), even within rounding of a block plane, has σ = ε = 0 exactly.
TEST(RectOccupancy, BusySpansAreTheNonClearCellsAndSkipOnlyExactZeros) {
  const unsigned seed = 31337u;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  long busy_points = 0, clear_points = 0, gap_points = 0, rays_with_gaps = 0, missed = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const std::array<int, 3> dims{9 + static_cast<int>(rng() % 30),
                                  7 + static_cast<int>(rng() % 20),
                                  5 + static_cast<int>(rng() % 16)};
    const grid::RectVolume v = sparse_volume(rng, dims);
    for (const int block : {1, 2, 3, 8}) {
      const RectOccupancy occ(v, block);
      const auto cells = occ.grid().cells();
      const std::vector<render::Ray> rays = skip_test_rays(rng, v, block);
      for (std::size_t r = 0; r < rays.size(); ++r) {
        const std::string where = "seed " + std::to_string(seed) + " trial " +
                                  std::to_string(trial) + " block " + std::to_string(block) +
                                  " ray " + std::to_string(r) +
                                  " (replay: --gtest_filter=RectOccupancy.BusySpans*)";
        const BoxClip clip = clip_to_volume_uncertified(v, rays[r]);
        if (!clip.hit) {
          ++missed;
          continue;
        }
        // cast_pc's ray in grid coordinates.
        const Eigen::Vector3d g0 = v.to_grid(rays[r].origin);
        const Eigen::Vector3d dg = (rays[r].direction.array() / v.spacing().array()).matrix();
        std::vector<std::array<double, 2>> spans;
        occ.busy_spans(g0, dg, clip.t_enter, clip.t_exit, [&](double a, double b) {
          spans.push_back({a, b});
          return true;
        });
        double previous = clip.t_enter;
        for (const auto& span : spans) {
          ASSERT_GE(span[0], previous) << where;  // ordered, disjoint, inside the clip
          ASSERT_LE(span[0], span[1]) << where;
          previous = span[1];
        }
        ASSERT_LE(previous, clip.t_exit) << where;
        const auto in_span = [&](double t) {
          for (const auto& span : spans)
            if (t >= span[0] && t <= span[1]) return true;
          return false;
        };
        const double length = clip.t_exit - clip.t_enter;
        for (int n = 0; n <= 200; ++n) {
          const double t = clip.t_enter + length * (n == 200 ? 1.0 : u(rng));
          const Eigen::Vector3d g = g0 + t * dg;
          std::array<int, 3> cell{};
          bool strictly_inside = true;
          for (int a = 0; a < 3; ++a) {
            const double c = g[a] / block;
            cell[a] = std::clamp(static_cast<int>(std::floor(c)), 0, cells[a] - 1);
            strictly_inside =
                strictly_inside && std::fabs(c - std::round(c)) > 1e-9 && c > 0 && c < cells[a];
          }
          const bool covered = in_span(t);
          if (!covered) {
            ++gap_points;
            const auto s = v.sample_grid(g);
            ASSERT_EQ(s.sigma, 0.0) << where << " t " << t;
            ASSERT_EQ(s.emission, 0.0) << where << " t " << t;
          }
          if (!strictly_inside) continue;
          if (occ.clear(cell)) {
            ++clear_points;
            for (const auto& span : spans)  // not in a span's interior
              ASSERT_FALSE(t > span[0] && t < span[1]) << where << " t " << t;
          } else {
            ++busy_points;
            ASSERT_TRUE(covered) << where << " t " << t;
          }
        }
        // The gaps' ends: on block planes up to rounding, where the halo must hold.
        double gap_start = clip.t_enter;
        bool has_gap = false;
        for (std::size_t k = 0; k <= spans.size(); ++k) {
          const double gap_end = k < spans.size() ? spans[k][0] : clip.t_exit;
          if (gap_end > gap_start) {
            has_gap = true;
            for (const double t : {gap_start, 0.5 * (gap_start + gap_end), gap_end}) {
              if (in_span(t)) continue;
              const auto s = v.sample_grid(g0 + t * dg);
              ASSERT_EQ(s.sigma, 0.0) << where << " gap end t " << t;
              ASSERT_EQ(s.emission, 0.0) << where << " gap end t " << t;
            }
          }
          if (k < spans.size()) gap_start = spans[k][1];
        }
        rays_with_gaps += has_gap;
      }
    }
  }
  // Not vacuous: points on both sides, skipped parts, misses.
  EXPECT_GT(busy_points, 200000);
  EXPECT_GT(clear_points, 500000);
  EXPECT_GT(gap_points, 1000000);
  EXPECT_GT(rays_with_gaps, 10000);
  EXPECT_GT(missed, 500);
}

// cast_pc with exact empty-space skipping (render/pc_march.h, over a RectOccupancy) against the
// full march: bit for bit equal on sparse random volumes and the hard rays above, without and
// with early termination, with skipping actually happening.
TEST(RectPcSkip, EqualsTheFullMarchBitForBit) {
  const unsigned seed = 777u;
  std::mt19937 rng(seed);
  long compared = 0, skipped_samples = 0;
  for (int trial = 0; trial < 30; ++trial) {
    const std::array<int, 3> dims{9 + static_cast<int>(rng() % 24),
                                  7 + static_cast<int>(rng() % 18),
                                  5 + static_cast<int>(rng() % 14)};
    const grid::RectVolume v = sparse_volume(rng, dims);
    for (const int block : {1, 2, 4, 8}) {
      const RectOccupancy occ(v, block);
      const std::vector<render::Ray> rays = skip_test_rays(rng, v, block);
      for (const double step : {0.37, 1.0, 2.5}) {
        for (const double cutoff : {0.0, 0.3}) {
          render::PcOptions full{step};
          full.skip_empty = false;
          full.cutoff = cutoff;
          render::PcOptions skip{step};
          skip.cutoff = cutoff;
          for (std::size_t r = 0; r < rays.size(); ++r) {
            const render::PcResult a = cast_pc(v, rays[r], full);
            const render::PcResult b = cast_pc(v, rays[r], skip, &occ);
            const std::string where = "seed " + std::to_string(seed) + " trial " +
                                      std::to_string(trial) + " block " + std::to_string(block) +
                                      " step " + std::to_string(step) + " cutoff " +
                                      std::to_string(cutoff) + " ray " + std::to_string(r) +
                                      " (replay: --gtest_filter=RectPcSkip.*)";
            ASSERT_EQ(a.intensity, b.intensity) << where;
            ASSERT_EQ(a.transparency, b.transparency) << where;
            ASSERT_LE(b.samples, a.samples) << where;
            skipped_samples += a.samples - b.samples;
            ++compared;
          }
        }
      }
    }
  }
  EXPECT_GT(compared, 20000);
  EXPECT_GT(skipped_samples, compared);  // skipping happened: more than one step per ray
}

}  // namespace
}  // namespace echo4d::recon
