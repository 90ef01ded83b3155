// Where the adaptive layout (recon/hierarchy/adaptive_layout.h,
// RectHierarchy::Options::adaptive_planes) puts its planes, against closed forms: on a field with
// one kink plane the root splits exactly there and both children are affine (first-order deviation
// at float rounding), which the balanced layout cannot do; on the cloud scene the cloud's interior
// (σ = c·x, exactly affine between its ramps) and the bars' cores are single stored nodes; noise
// gets balanced splits; the three AEB benchmark scenes fit issue 5's 16 bytes per voxel. The
// certified properties (bounds, partition, models, ratios, parallel build) are checked for both
// layouts in rect_hierarchy_test.cpp.
#include "recon/hierarchy/adaptive_layout.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "recon/rectilinear/rect_hierarchy.h"
#include "tests/support/synthetic_scenes_aeb.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::recon {
namespace {

RectHierarchy::Options adaptive() {
  RectHierarchy::Options o;
  o.adaptive_planes = true;
  return o;
}

// Every stored node of a hierarchy (depth first).
void stored_nodes(const RectHierarchy& h, const HierarchyNode& n, std::vector<HierarchyNode>& out) {
  if (!h.is_stored(n)) return;
  out.push_back(n);
  if (h.box(n).is_cell()) return;
  const RectHierarchy::Split s = h.split(n);
  stored_nodes(h, s.low, out);
  if (s.has_high) stored_nodes(h, s.high, out);
}

// σ = 0.5 + 0.2·|z − 11| + 0.01·x (one kink plane, z = 11), ε = 0.3·σ.
grid::RectVolume kink_volume() {
  grid::RectVolume v({20, 18, 30}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  for (int k = 0; k < 30; ++k)
    for (int j = 0; j < 18; ++j)
      for (int i = 0; i < 20; ++i) {
        const double s = 0.5 + 0.2 * std::abs(k - 11) + 0.01 * i;
        v.set(i, j, k, s, 0.3 * s);
      }
  return v;
}

TEST(AdaptiveLayout, RootSplitsAtTheKinkAndChildrenAreAffine) {
  const grid::RectVolume v = kink_volume();
  const double sigma_max = 0.5 + 0.2 * 18 + 0.01 * 19;
  for (bool on : {false, true}) {
    RectHierarchy::Options o = adaptive();
    o.adaptive_planes = on;
    const RectHierarchy h(v, o);
    const RectHierarchy::Split s = h.split(h.root());
    const bool at_kink = s.axis == 2 && s.plane == 11;
    // The balanced layout splits the axis with the most levels at its power of two (z = 16).
    EXPECT_EQ(at_kink, on) << (on ? "adaptive" : "balanced") << " root split axis " << s.axis
                           << " plane " << s.plane;
    if (!on) continue;
    for (const HierarchyNode& child : {s.low, s.high}) {
      const LinearBound l = h.linear_sigma(child);
      ASSERT_TRUE(l.valid);
      // Exactly affine data: only the float model's rounding remains (2^-24 of σ's magnitude
      // per term, a few terms).
      EXPECT_LE(l.deviation, 1e-6 * sigma_max) << "child z " << h.box(child).lo[2];
      EXPECT_NEAR(l.gradient[2], child.index == s.low.index ? -0.2 : 0.2, 1e-6);
      // The ratio ε/σ = 0.3 is pinned.
      const RatioBound r = h.emission_ratio(child);
      EXPECT_NEAR(r.lower, 0.3, 1e-6);
      EXPECT_NEAR(r.upper, 0.3, 1e-6);
    }
  }
}

// The cloud scene at 64³ (tests/support/synthetic_volumes.cpp): bars of σ = ε = 0.3 at samples
// x or y ≡ 0, 7 (mod 8) for z in [4, 10]; the cloud σ = c·x·ramp(z), ramps over z in [23, 25]
// and [55, 57], constant 1 between them. With the default options the bars' slab is split off
// the cloud at z = 11 and the cloud's interior z in [25, 55] is one exactly affine stored node;
// with permissive options (any kink twice its axis's mean, at any depth) the same, and the bars'
// periodic edges become planes too (without single_kinks, the default options split at fewer
// than 100 kink planes).
TEST(AdaptiveLayout, CloudInteriorIsOneAffineStoredNode) {
  const grid::RectVolume v = cloud_grid_scene(64);
  const double sigma_max = 4.0 / 32;  // the cloud's largest σ
  RectHierarchy::Options permissive = adaptive();
  permissive.adaptive.kink_ratio = 2;
  permissive.adaptive.min_coverage = 0;
  permissive.adaptive.max_kink_depth = 64;
  for (const bool all_kinks : {false, true}) {
    const RectHierarchy h(v, all_kinks ? permissive : adaptive());
    const RectHierarchy::Split root = h.split(h.root());
    EXPECT_EQ(root.axis, 2);
    EXPECT_EQ(root.plane, 11);  // between the bars (z <= 10) and the cloud (z >= 23)
    std::vector<HierarchyNode> nodes;
    stored_nodes(h, h.root(), nodes);
    bool interior = false;
    for (const HierarchyNode& n : nodes) {
      const CellBox b = h.box(n);
      const bool full_xy = b.lo[0] == 0 && b.hi[0] == 63 && b.lo[1] == 0 && b.hi[1] == 63;
      if (full_xy && b.lo[2] == 25 && b.hi[2] == 55) {
        interior = true;
        EXPECT_LE(h.linear_sigma(n).deviation, 1e-6 * sigma_max);
        EXPECT_NEAR(h.linear_sigma(n).gradient[0], sigma_max / 63, 1e-8);
      }
    }
    EXPECT_TRUE(interior) << "no stored node for the cloud's interior z in [25, 55]";
    // The bars' edges are distinct kink planes only with the permissive options.
    if (all_kinks) {
      EXPECT_GT(h.adaptive_layout().kink_splits(), 100u);
    }
  }
  RectHierarchy::Options distinct_only = adaptive();
  distinct_only.adaptive.single_kinks = false;
  EXPECT_LT(RectHierarchy(v, distinct_only).adaptive_layout().kink_splits(), 100u);
  // The balanced layout has no such node (its planes are at multiples of powers of two).
  RectHierarchy::Options balanced_options;
  balanced_options.adaptive_planes = false;
  const RectHierarchy balanced(v, balanced_options);
  std::vector<HierarchyNode> balanced_nodes;
  stored_nodes(balanced, balanced.root(), balanced_nodes);
  for (const HierarchyNode& n : balanced_nodes) {
    const CellBox b = balanced.box(n);
    EXPECT_FALSE(b.lo[2] == 25 && b.hi[2] == 55);
  }
}

// A node with fewer interior planes than kink_ratio cannot pass the ratio test, however sharp
// its one kink: σ = 0.5 + 0.2·|z − 2| + c·x² over 7 cells along z (6 interior planes) bends
// along z at z = 2 only. With c = 0 and single_kinks (the default) the root splits there and
// both children are affine (first-order deviation at float rounding); without single_kinks it
// gets the balanced split (x: the axis with the most levels). With c > 0 (curved along x: a
// kink on every x plane) neither child would be multilinear, so the root is balanced either way.
TEST(AdaptiveLayout, AnAxisWithOneKinkPlaneSplitsThereIfAChildBecomesMultilinear) {
  for (const double c : {0.0, 0.01}) {
    grid::RectVolume v({12, 10, 8}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
    for (int k = 0; k < 8; ++k)
      for (int j = 0; j < 10; ++j)
        for (int i = 0; i < 12; ++i) {
          const double s = 0.5 + 0.2 * std::abs(k - 2) + 0.01 * i + c * i * i;
          v.set(i, j, k, s, 0.3 * s);
        }
    for (const bool single : {false, true}) {
      RectHierarchy::Options o = adaptive();
      o.adaptive.single_kinks = single;
      const RectHierarchy h(v, o);
      const RectHierarchy::Split s = h.split(h.root());
      const bool at_kink = s.axis == 2 && s.plane == 2;
      EXPECT_EQ(at_kink, single && c == 0)
          << "c " << c << " single_kinks " << single << ": root split axis " << s.axis << " plane "
          << s.plane;
      if (!at_kink) {
        EXPECT_EQ(s.axis, 0);
        continue;
      }
      for (const HierarchyNode& child : {s.low, s.high}) {
        const LinearBound l = h.linear_sigma(child);
        ASSERT_TRUE(l.valid);
        EXPECT_LE(l.deviation, 1e-6) << "child z " << h.box(child).lo[2];
        EXPECT_NEAR(l.gradient[2], child.index == s.low.index ? -0.2 : 0.2, 1e-6);
      }
    }
  }
}

// The cloud's top ramp (σ = c·x·(57 − z)/2 for z in [55, 57], 0 above) ends at z = 57, the only
// kink plane along z of the node z in [55, 63) under the distinct kink planes: with single_kinks
// that node splits into an exactly bilinear stored node z in [55, 57] (its multilinear model's
// deviation at float rounding) and an empty one, so the transparency walk takes the ramp as one
// piece; without, neither node exists.
TEST(AdaptiveLayout, CloudTopRampIsOneBilinearNodeAndEmptySpaceAbove) {
  const grid::RectVolume v = cloud_grid_scene(64);
  const double sigma_max = 4.0 / 32;
  for (const bool single : {false, true}) {
    RectHierarchy::Options o = adaptive();
    o.adaptive.single_kinks = single;
    const RectHierarchy h(v, o);
    std::vector<HierarchyNode> nodes;
    stored_nodes(h, h.root(), nodes);
    bool ramp = false, empty = false;
    for (const HierarchyNode& n : nodes) {
      const CellBox b = h.box(n);
      if (!(b.lo[0] == 0 && b.hi[0] == 63 && b.lo[1] == 0 && b.hi[1] == 63)) continue;
      if (b.lo[2] == 55 && b.hi[2] == 57) {
        ramp = true;
        const MultilinearBound m = h.multilinear_sigma(n);
        ASSERT_TRUE(m.valid);
        EXPECT_LE(m.deviation, 1e-6 * sigma_max);
      }
      if (b.lo[2] == 57 && b.hi[2] == 63) {
        empty = true;
        const FieldBounds f = h.bounds(n);
        EXPECT_EQ(f.sigma.upper, 0);
        EXPECT_EQ(f.emission.upper, 0);
      }
    }
    EXPECT_EQ(ramp, single) << "single_kinks " << single;
    EXPECT_EQ(empty, single) << "single_kinks " << single;
  }
}

// Noise has no distinct kink plane: the adaptive layout then splits like balanced_split (the axis
// with the most levels at its largest power of two, as the balanced layout does) at the root.
TEST(AdaptiveLayout, NoiseGetsBalancedSplits) {
  std::mt19937 rng(777);
  grid::RectVolume v({40, 31, 23}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  for (int k = 0; k < 23; ++k)
    for (int j = 0; j < 31; ++j)
      for (int i = 0; i < 40; ++i)
        v.set(i, j, k, static_cast<double>(rng() % 1000) / 1000.0,
              static_cast<double>(rng() % 1000) / 999.0);
  const RectHierarchy h(v, adaptive());
  const RectHierarchy::Split s = h.split(h.root());
  EXPECT_EQ(s.axis, 0) << "seed 777";
  EXPECT_EQ(s.plane, 32) << "seed 777";  // 39 cells: at the power of two, as balanced
  const std::array<int, 2> expected = balanced_split(h.box(h.root()));
  EXPECT_EQ(expected[0], 0);
  EXPECT_EQ(expected[1], 32);
}

// Nodes below a stored leaf: their boxes lie in the leaf's, their ids are distinct from every
// stored id, and a stored leaf has more than 8 cells (unless it is the root).
TEST(AdaptiveLayout, ComputedNodesStayInTheirStoredLeaf) {
  const grid::RectVolume v = kink_volume();
  const RectHierarchy h(v, adaptive());
  std::vector<HierarchyNode> nodes;
  stored_nodes(h, h.root(), nodes);
  int leaves = 0;
  for (const HierarchyNode& n : nodes) {
    const CellBox b = h.box(n);
    EXPECT_GT(b.cell_count(), 8);
    const RectHierarchy::Split s = h.split(n);
    if (h.is_stored(s.low)) continue;
    ++leaves;
    std::vector<HierarchyNode> stack{s.low, s.high};
    while (!stack.empty()) {
      const HierarchyNode c = stack.back();
      stack.pop_back();
      const CellBox cb = h.box(c);
      for (int a = 0; a < 3; ++a) {
        ASSERT_GE(cb.lo[a], b.lo[a]);
        ASSERT_LE(cb.hi[a], b.hi[a]);
      }
      ASSERT_FALSE(h.is_stored(c));
      ASSERT_GE(h.node_id(c), nodes.size());
      if (cb.is_cell()) continue;
      const RectHierarchy::Split cs = h.split(c);
      stack.push_back(cs.low);
      stack.push_back(cs.high);
    }
  }
  EXPECT_GT(leaves, 10);
}

// Issue 5's budget on the three scenes of bench/aeb_bench.cpp (default options: first-order
// models and ratio bounds).
TEST(AdaptiveLayout, BenchmarkScenesWithinSixteenBytesPerVoxel) {
  const std::vector<grid::RectVolume> volumes = {cloud_grid_scene(64), ct_phantom({192, 112, 73}),
                                                 electron_density_scene({97, 97, 116})};
  for (const grid::RectVolume& v : volumes) {
    const RectHierarchy h(v, adaptive());
    const double per_voxel =
        static_cast<double>(h.memory_bytes()) / static_cast<double>(v.sample_count());
    EXPECT_LE(per_voxel, 16.0) << v.dims()[0] << "x" << v.dims()[1] << "x" << v.dims()[2];
  }
}

}  // namespace
}  // namespace echo4d::recon
