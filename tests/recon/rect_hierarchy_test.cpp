// The AEB hierarchy against brute force: node bounds must contain every value of the trilinear
// interpolant in the node's box (dense random sampling through RectVolume::sample_grid, which
// shares no code with the hierarchy) and be tight (equal to the extremes over the node's
// samples, up to the float rounding of stored nodes); children must partition their parent;
// every cell must be reached exactly once; the parallel build must equal the serial one; and
// the memory must stay within issue 5's 16 bytes per voxel.
#include "recon/rect_hierarchy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <vector>

namespace echo4d::recon {
namespace {

constexpr unsigned kSeed = 5150u;

double uniform(std::mt19937& rng, double lo, double hi) {
  return lo + (hi - lo) * (static_cast<double>(rng()) / 4294967296.0);
}

// Random dims (2..max per axis), spacing, and values with empty regions and exact zeros.
grid::RectVolume random_volume(std::mt19937& rng, int max_dim) {
  const std::array<int, 3> dims{2 + static_cast<int>(rng() % (max_dim - 1)),
                                2 + static_cast<int>(rng() % (max_dim - 1)),
                                2 + static_cast<int>(rng() % (max_dim - 1))};
  grid::RectVolume v(
      dims, Eigen::Vector3d(uniform(rng, -3, 3), 0, 1),
      Eigen::Vector3d(uniform(rng, 0.5, 2), uniform(rng, 0.5, 2), uniform(rng, 0.5, 2)));
  const double empty_below = uniform(rng, 0, 0.6);
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const double u = uniform(rng, 0, 1);
        v.set(i, j, k, u < empty_below ? 0 : uniform(rng, 0, 3),
              u < empty_below ? 0 : uniform(rng, 0, 1));
      }
  return v;
}

void all_nodes(const RectHierarchy& h, const HierarchyNode& n, std::vector<HierarchyNode>& out) {
  out.push_back(n);
  if (n.depth == h.max_depth()) return;
  const RectHierarchy::Split s = h.split(n);
  all_nodes(h, s.low, out);
  if (s.has_high) all_nodes(h, s.high, out);
}

std::string describe(const HierarchyNode& n, const CellBox& b) {
  return "node depth " + std::to_string(n.depth) + " box [" + std::to_string(b.lo[0]) + "," +
         std::to_string(b.hi[0]) + ")x[" + std::to_string(b.lo[1]) + "," + std::to_string(b.hi[1]) +
         ")x[" + std::to_string(b.lo[2]) + "," + std::to_string(b.hi[2]) + ")";
}

TEST(RectHierarchy, BoundsContainDenselySampledInterpolant) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < 40; ++trial) {
    const grid::RectVolume v = random_volume(rng, 12);
    const RectHierarchy h(v, {static_cast<int>(rng() % 4), true});
    std::vector<HierarchyNode> nodes;
    all_nodes(h, h.root(), nodes);
    for (const HierarchyNode& n : nodes) {
      const CellBox b = h.box(n);
      const FieldBounds f = h.bounds(n);
      // Brute-force extremes over the node's samples.
      double s_min = 1e300, s_max = 0, e_min = 1e300, e_max = 0;
      for (int k = b.lo[2]; k <= b.hi[2]; ++k)
        for (int j = b.lo[1]; j <= b.hi[1]; ++j)
          for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
            s_min = std::min(s_min, v.sigma(i, j, k));
            s_max = std::max(s_max, v.sigma(i, j, k));
            e_min = std::min(e_min, v.emission(i, j, k));
            e_max = std::max(e_max, v.emission(i, j, k));
          }
      // Tight: exact for computed nodes, within one float rounding for stored ones.
      const double slack = n.depth < h.stored_depths() ? 0x1p-23 : 0;
      ASSERT_GE(f.sigma.lower, s_min * (1 - slack)) << describe(n, b) << " seed " << kSeed;
      ASSERT_LE(f.sigma.upper, s_max * (1 + slack)) << describe(n, b);
      ASSERT_GE(f.emission.lower, e_min * (1 - slack)) << describe(n, b);
      ASSERT_LE(f.emission.upper, e_max * (1 + slack)) << describe(n, b);
      ASSERT_LE(f.sigma.lower, f.sigma.mean);
      ASSERT_LE(f.sigma.mean, f.sigma.upper);
      // Conservative: random points of the box (and its corners and faces).
      for (int p = 0; p < 60; ++p) {
        Eigen::Vector3d g;
        for (int a = 0; a < 3; ++a) {
          const double u = p < 8
                               ? ((p >> a) & 1)
                               : (p % 5 == 0 ? std::round(uniform(rng, 0, 1)) : uniform(rng, 0, 1));
          g[a] = b.lo[a] + u * (b.hi[a] - b.lo[a]);
        }
        const auto sample = v.sample_grid(g);
        ASSERT_GE(sample.sigma, f.sigma.lower)
            << describe(n, b) << " seed " << kSeed << " trial " << trial;
        ASSERT_LE(sample.sigma, f.sigma.upper)
            << describe(n, b) << " seed " << kSeed << " trial " << trial;
        ASSERT_GE(sample.emission, f.emission.lower) << describe(n, b);
        ASSERT_LE(sample.emission, f.emission.upper) << describe(n, b);
      }
    }
  }
}

TEST(RectHierarchy, ChildrenPartitionParentAndCellsAreReachedOnce) {
  std::mt19937 rng(kSeed + 1);
  for (int trial = 0; trial < 60; ++trial) {
    const grid::RectVolume v = random_volume(rng, 20);
    const RectHierarchy h(v);
    std::vector<HierarchyNode> nodes;
    all_nodes(h, h.root(), nodes);
    std::set<std::uint64_t> ids;
    std::vector<int> reached(static_cast<std::size_t>(v.cells()[0] * v.cells()[1] * v.cells()[2]),
                             0);
    for (const HierarchyNode& n : nodes) {
      ASSERT_TRUE(ids.insert(h.node_id(n)).second) << "duplicate node id";
      const CellBox b = h.box(n);
      ASSERT_GT(b.cell_count(), 0);
      if (n.depth == h.max_depth()) {
        ASSERT_TRUE(b.is_cell()) << describe(n, b);
        ++reached[static_cast<std::size_t>(b.lo[0] +
                                           v.cells()[0] * (b.lo[1] + v.cells()[1] * b.lo[2]))];
        continue;
      }
      const RectHierarchy::Split s = h.split(n);
      const CellBox lo = h.box(s.low);
      long children = lo.cell_count();
      ASSERT_EQ(lo.lo, b.lo);
      if (s.has_high) {
        const CellBox hi = h.box(s.high);
        children += hi.cell_count();
        ASSERT_EQ(lo.hi[s.axis], s.plane);
        ASSERT_EQ(hi.lo[s.axis], s.plane);
        ASSERT_EQ(hi.hi, b.hi);
      } else {
        ASSERT_EQ(lo.hi, b.hi);
      }
      ASSERT_EQ(children, b.cell_count()) << describe(n, b);
    }
    for (int count : reached) ASSERT_EQ(count, 1) << "seed " << kSeed + 1 << " trial " << trial;
  }
}

TEST(RectHierarchy, RootMeanIsMeanOfCellMeans) {
  std::mt19937 rng(kSeed + 2);
  for (int trial = 0; trial < 20; ++trial) {
    const grid::RectVolume v = random_volume(rng, 16);
    const RectHierarchy h(v);
    long double sum = 0;
    const auto cells = v.cells();
    for (int k = 0; k < cells[2]; ++k)
      for (int j = 0; j < cells[1]; ++j)
        for (int i = 0; i < cells[0]; ++i) {
          const render::CellValues c = v.cell(i, j, k);
          for (double s : c.sigma) sum += s / 8;
        }
    const double mean =
        static_cast<double>(sum / (static_cast<long double>(cells[0]) * cells[1] * cells[2]));
    // Stored in float: a relative 1e-6 covers float rounding through the levels.
    EXPECT_NEAR(h.bounds(h.root()).sigma.mean, mean, 1e-6 * mean + 1e-12) << "trial " << trial;
  }
}

TEST(RectHierarchy, ParallelBuildEqualsSerial) {
  std::mt19937 rng(kSeed + 3);
  const grid::RectVolume v = random_volume(rng, 40);
  const RectHierarchy serial(v, {1, false}), parallel(v, {1, true});
  std::vector<HierarchyNode> nodes;
  all_nodes(serial, serial.root(), nodes);
  for (const HierarchyNode& n : nodes) {
    const FieldBounds a = serial.bounds(n), b = parallel.bounds(n);
    ASSERT_EQ(a.sigma.lower, b.sigma.lower);
    ASSERT_EQ(a.sigma.mean, b.sigma.mean);
    ASSERT_EQ(a.sigma.upper, b.sigma.upper);
    ASSERT_EQ(a.emission.upper, b.emission.upper);
  }
}

TEST(RectHierarchy, MemoryWithinSixteenBytesPerVoxel) {
  for (const std::array<int, 3> dims :
       {std::array<int, 3>{64, 64, 64}, {65, 33, 17}, {97, 97, 116}, {2, 2, 2}}) {
    grid::RectVolume v(dims, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
    const RectHierarchy h(v);
    const double per_voxel =
        static_cast<double>(h.memory_bytes()) / static_cast<double>(v.sample_count());
    // The tiny volume is dominated by the fixed level table; the budget is about real volumes.
    if (v.sample_count() >= 1000) {
      EXPECT_LE(per_voxel, 16.0) << dims[0] << "x" << dims[1] << "x" << dims[2];
      EXPECT_LE(per_voxel, 8.0) << "default layout should be ~6 bytes per voxel";
    }
    // Every level keeps the cells: the deepest level's node count is the cell count.
    EXPECT_TRUE(h.box(HierarchyNode{h.max_depth(), {0, 0, 0}}).is_cell());
  }
}

}  // namespace
}  // namespace echo4d::recon
