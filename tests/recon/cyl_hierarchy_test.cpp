// CylHierarchy: node bounds conservative against dense sampling of the interpolant (an
// independent long-double evaluation, tests/recon/cyl_reference.h) over each node's cover — its
// cells grown by one cell (φ wrapping) and, for nodes at the axis, cell i = 0 at every φ —
// for random volumes, stored and computed levels; tight for single cells; the children
// partitioning their parent; identical serial and parallel builds; the memory per voxel.
#include "recon/cylindrical/cyl_hierarchy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <random>

#include "render/image.h"
#include "render/util/error.h"
#include "tests/recon/cyl_reference.h"

namespace echo4d::recon {
namespace {

using cyl_reference::Real;
constexpr unsigned kSeed = 70613;

grid::CylindricalVolume random_volume(unsigned seed, bool unify_axis, double zero_fraction) {
  grid::CylindricalGrid g;  // odd sizes, so that nodes are clipped at the far faces
  g.nr = 7;
  g.ny = 6;
  g.nphi = 10;
  g.dr = 0.8;
  g.y0 = -1.0;
  g.dy = 1.1;
  g.phi0 = 0.4;
  grid::CylindricalVolume v = cyl_reference::random_volume(g, seed, 3, 2, false);
  // Zeros in blocks, so that some nodes are exactly empty.
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i)
        if (((i / 3 + j / 2 + k / 4) % 5) < 5 * zero_fraction)
          v.at(0, i, j, k) = v.at(1, i, j, k) = 0;
  if (unify_axis) v.unify_axis();
  return v;
}

void for_each_node(const CylHierarchy& h, const std::function<void(const HierarchyNode&)>& f) {
  std::vector<HierarchyNode> stack{h.root()};
  while (!stack.empty()) {
    const HierarchyNode n = stack.back();
    stack.pop_back();
    f(n);
    if (n.depth == h.max_depth()) continue;
    const CylHierarchy::Split s = h.split(n);
    stack.push_back(s.low);
    if (s.has_high) stack.push_back(s.high);
  }
}

// Every interpolant value over the node's cover within its bounds.
void check_node(const grid::CylindricalVolume& v, const CylHierarchy& h, const HierarchyNode& n,
                std::mt19937_64& rng, const std::string& where) {
  const grid::CylindricalGrid& g = v.grid();
  const CellBox b = h.box(n);
  const FieldBounds f = h.bounds(n);
  ASSERT_LE(f.sigma.lower, f.sigma.mean) << where;
  ASSERT_LE(f.sigma.mean, f.sigma.upper) << where;
  ASSERT_LE(f.emission.lower, f.emission.mean) << where;
  ASSERT_LE(f.emission.mean, f.emission.upper) << where;
  std::uniform_real_distribution<double> u(0, 1);
  // An end of the range one time in five (the extremes are at samples).
  const auto pick = [&](double lo, double hi) {
    const double x = u(rng);
    if (x < 0.1) return lo;
    if (x < 0.2) return hi;
    return lo + (hi - lo) * u(rng);
  };
  const double r_lo = std::max(0, b.lo[0] - 1), r_hi = std::min(g.nr - 1, b.hi[0] + 1);
  const double y_lo = std::max(0, b.lo[1] - 1), y_hi = std::min(g.ny - 1, b.hi[1] + 1);
  // The long-double evaluation of a convex combination may round past the extreme sample by a
  // few ulps of long double (~1e-19 relative): allow 1e-17 of the largest sample.
  const Real slack = 1e-17L * 3;
  for (int q = 0; q < 64; ++q) {
    Real ri = pick(r_lo, r_hi), yj = pick(y_lo, y_hi), p = pick(b.lo[2] - 1, b.hi[2] + 1);
    if (b.lo[0] == 0 && q % 4 == 0) {  // the axis cover: cell i = 0 at any φ
      ri = pick(0, 1);
      p = pick(0, g.nphi);
    }
    Real s, e;
    cyl_reference::interpolate(v, ri, yj, p, s, e);
    ASSERT_LE(f.sigma.lower, s + slack)
        << where << " at (" << double(ri) << ", " << double(yj) << ", " << double(p) << ")";
    ASSERT_GE(f.sigma.upper, s - slack)
        << where << " at (" << double(ri) << ", " << double(yj) << ", " << double(p) << ")";
    ASSERT_LE(f.emission.lower, e + slack) << where;
    ASSERT_GE(f.emission.upper, e - slack) << where;
  }
  if (f.empty()) {
    // Exactly empty must mean every sample of the cover is 0.
    for (int k = b.lo[2] - 1; k <= b.hi[2] + 1; ++k)
      for (int j = int(y_lo); j <= int(y_hi); ++j)
        for (int i = int(r_lo); i <= int(r_hi); ++i) {
          ASSERT_EQ(v.at(0, i, j, k), 0.0f) << where;
          ASSERT_EQ(v.at(1, i, j, k), 0.0f) << where;
        }
  }
}

TEST(CylHierarchy, BoundsAreConservativeAgainstDenseSampling) {
  for (unsigned trial = 0; trial < 6; ++trial) {
    const unsigned seed = kSeed + trial;
    const grid::CylindricalVolume v = random_volume(seed, trial % 2 == 0, 0.2 * (trial % 3));
    for (int implicit_levels : {0, 2, 3, 20}) {
      const CylHierarchy h(v, CylHierarchy::Options{implicit_levels, true});
      std::mt19937_64 rng(seed);
      long nodes = 0;
      for_each_node(h, [&](const HierarchyNode& n) {
        ++nodes;
        check_node(v, h, n, rng,
                   "seed " + std::to_string(seed) + " implicit_levels " +
                       std::to_string(implicit_levels) + " node depth " + std::to_string(n.depth) +
                       " (replay: --gtest_filter=CylHierarchy.BoundsAreConservativeAgainstDense"
                       "Sampling)");
      });
      ASSERT_FALSE(HasFatalFailure());
      EXPECT_GT(nodes, 300);  // every cell was visited (6·5·10 cells)
    }
  }
}

TEST(CylHierarchy, CellBoundsAreTheCoverSamples) {
  // Tightness: a cell away from the axis is bounded by exactly the extremes of its 4×4×4 halo
  // samples (clamped in r and y, wrapped in φ), rounded outward to float (a no-op for floats).
  const grid::CylindricalVolume v = random_volume(kSeed, true, 0);
  const grid::CylindricalGrid& g = v.grid();
  const CylHierarchy h(v);
  long cells = 0;
  for_each_node(h, [&](const HierarchyNode& n) {
    const CellBox b = h.box(n);
    if (!b.is_cell() || b.lo[0] == 0) return;
    float s_lo = 1e30f, s_hi = 0;
    for (int k = b.lo[2] - 1; k <= b.hi[2] + 1; ++k)
      for (int j = std::max(0, b.lo[1] - 1); j <= std::min(g.ny - 1, b.hi[1] + 1); ++j)
        for (int i = b.lo[0] - 1; i <= std::min(g.nr - 1, b.hi[0] + 1); ++i) {
          s_lo = std::min(s_lo, v.at(0, i, j, k));
          s_hi = std::max(s_hi, v.at(0, i, j, k));
        }
    const FieldBounds f = h.bounds(n);
    EXPECT_EQ(f.sigma.lower, s_lo);
    EXPECT_EQ(f.sigma.upper, s_hi);
    ++cells;
  });
  EXPECT_EQ(cells, (g.nr - 2) * (g.ny - 1) * g.nphi);
}

TEST(CylHierarchy, ChildrenPartitionTheirParent) {
  const grid::CylindricalVolume v = random_volume(kSeed, true, 0);
  const CylHierarchy h(v);
  long cells = 0;
  for_each_node(h, [&](const HierarchyNode& n) {
    const CellBox b = h.box(n);
    if (n.depth == h.max_depth()) {
      EXPECT_TRUE(b.is_cell());
      ++cells;
      return;
    }
    const CylHierarchy::Split s = h.split(n);
    const CellBox lo = h.box(s.low);
    EXPECT_EQ(lo.lo, b.lo);
    if (!s.has_high) {
      EXPECT_EQ(lo.hi, b.hi);
      return;
    }
    const CellBox hi = h.box(s.high);
    EXPECT_EQ(lo.hi[s.axis], s.plane);
    EXPECT_EQ(hi.lo[s.axis], s.plane);
    EXPECT_EQ(hi.hi, b.hi);
    EXPECT_EQ(lo.cell_count() + hi.cell_count(), b.cell_count());
  });
  EXPECT_EQ(cells, 6L * 5 * 10);
}

TEST(CylHierarchy, SerialAndParallelBuildsAreIdentical) {
  const grid::CylindricalVolume v = random_volume(kSeed + 9, false, 0.2);
  const CylHierarchy serial(v, CylHierarchy::Options{1, false});
  const CylHierarchy parallel(v, CylHierarchy::Options{1, true});
  for_each_node(serial, [&](const HierarchyNode& n) {
    const FieldBounds a = serial.bounds(n), b = parallel.bounds(n);
    EXPECT_EQ(a.sigma.lower, b.sigma.lower);
    EXPECT_EQ(a.sigma.mean, b.sigma.mean);
    EXPECT_EQ(a.sigma.upper, b.sigma.upper);
    EXPECT_EQ(a.emission.lower, b.emission.lower);
    EXPECT_EQ(a.emission.upper, b.emission.upper);
  });
}

TEST(CylHierarchy, MemoryPerVoxel) {
  grid::CylindricalGrid g;
  g.nr = 64;
  g.ny = 96;
  g.nphi = 124;
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  const CylHierarchy h(v);
  const double per_voxel =
      static_cast<double>(h.memory_bytes()) / static_cast<double>(g.sample_count());
  std::printf("CylHierarchy %dx%dx%d: %zu bytes, %.2f bytes per voxel\n", g.nr, g.ny, g.nphi,
              h.memory_bytes(), per_voxel);
  // Stored nodes ~2N/8 of 24 bytes (~6 B/voxel) plus the axis table: the budget is 16.
  EXPECT_LT(per_voxel, 8.0);
  EXPECT_THROW(CylHierarchy{grid::CylindricalVolume(g, {"intensity"})}, InputError);
}

}  // namespace
}  // namespace echo4d::recon
