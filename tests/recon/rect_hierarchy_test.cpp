// The AEB hierarchy against brute force: node bounds must contain every value of the trilinear
// interpolant in the node's box (dense random sampling through RectVolume::sample_grid, which
// shares no code with the hierarchy) and be tight (equal to the extremes over the node's
// samples, up to the float rounding of stored nodes); children must partition their parent;
// every cell must be reached exactly once; the parallel build must equal the serial one; and
// the memory must stay within issue 5's 16 bytes per voxel. First-order σ models: the
// deviation bound must hold at dense random points of every node's box (stored or inherited
// from the deepest stored ancestor), and be tight for affine fields. Emission ratio bounds:
// lower·σ <= ε <= upper·σ at dense random points of every node's box (long double, the test's own
// interpolation), tight when ε is proportional to σ. Every property is checked for both layouts
// (the balanced implicit k-d layout and the data-adaptive one, Options::adaptive_planes), on
// random, rough and piecewise-linear volumes with kinks; adaptive_layout_test.cpp checks where the
// adaptive planes go.
#include "recon/rectilinear/rect_hierarchy.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <random>
#include <set>
#include <vector>

#include "tests/random_uniform.h"

namespace echo4d::recon {
namespace {

constexpr unsigned kSeed = 5150u;

using testing::uniform;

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

// Piecewise linear with kinks on sample planes (and, in some volumes, between them) along random
// axes, plus an affine part; ε likewise with its own kinks: the data the adaptive layout is for.
grid::RectVolume kinked_volume(std::mt19937& rng, int max_dim) {
  grid::RectVolume v = random_volume(rng, max_dim);
  const auto dims = v.dims();
  struct Kink {
    int axis;
    double at, slope;
  };
  std::vector<Kink> sigma_kinks, emission_kinks;
  for (std::vector<Kink>* kinks : {&sigma_kinks, &emission_kinks})
    for (int n = static_cast<int>(rng() % 4); n > 0; --n) {
      const int axis = static_cast<int>(rng() % 3);
      const double at = rng() % 4 == 0
                            ? uniform(rng, 0, dims[axis] - 1)
                            : static_cast<double>(rng() % static_cast<unsigned>(dims[axis]));
      kinks->push_back({axis, at, uniform(rng, -1, 1)});
    }
  const Eigen::Vector3d g(uniform(rng, -0.2, 0.2), uniform(rng, -0.2, 0.2),
                          uniform(rng, -0.2, 0.2));
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const Eigen::Vector3d p(i, j, k);
        double s = 0.5 + g.dot(p), e = 0.25;
        for (const Kink& c : sigma_kinks) s += c.slope * std::fabs(p[c.axis] - c.at);
        for (const Kink& c : emission_kinks) e += c.slope * std::max(0.0, p[c.axis] - c.at);
        v.set(i, j, k, std::max(0.0, s), std::max(0.0, e));
      }
  return v;
}

// Both layouts: the parameter is Options::adaptive_planes.
class RectHierarchyLayouts : public ::testing::TestWithParam<bool> {
 protected:
  RectHierarchy::Options options(int implicit_levels = 3, bool parallel = true) const {
    RectHierarchy::Options o;
    o.implicit_levels = implicit_levels;
    o.parallel = parallel;
    o.adaptive_planes = GetParam();
    return o;
  }
  // How to replay a failing test of this layout.
  std::string replay(const std::string& test) const {
    return " (replay: --gtest_filter=Layouts/RectHierarchyLayouts." + test + "/" +
           (GetParam() ? "adaptive" : "balanced") + ")";
  }
};

INSTANTIATE_TEST_SUITE_P(Layouts, RectHierarchyLayouts, ::testing::Bool(),
                         [](const ::testing::TestParamInfo<bool>& param_info) {
                           return std::string(param_info.param ? "adaptive" : "balanced");
                         });

// The p-th test point of a box: its 8 corners first, then random points, every fifth on a
// face, edge or corner (coordinates rounded to the box's ends).
Eigen::Vector3d box_point(std::mt19937& rng, const CellBox& b, int p) {
  Eigen::Vector3d g;
  for (int a = 0; a < 3; ++a) {
    const double u =
        p < 8 ? ((p >> a) & 1) : (p % 5 == 0 ? std::round(uniform(rng, 0, 1)) : uniform(rng, 0, 1));
    g[a] = b.lo[a] + u * (b.hi[a] - b.lo[a]);
  }
  return g;
}

void all_nodes(const RectHierarchy& h, const HierarchyNode& n, std::vector<HierarchyNode>& out) {
  out.push_back(n);
  if (h.box(n).is_cell()) return;
  const RectHierarchy::Split s = h.split(n);
  all_nodes(h, s.low, out);
  if (s.has_high) all_nodes(h, s.high, out);
}

std::string describe(const HierarchyNode& n, const CellBox& b) {
  return "node depth " + std::to_string(n.depth) + " box [" + std::to_string(b.lo[0]) + "," +
         std::to_string(b.hi[0]) + ")x[" + std::to_string(b.lo[1]) + "," + std::to_string(b.hi[1]) +
         ")x[" + std::to_string(b.lo[2]) + "," + std::to_string(b.hi[2]) + ")";
}

TEST_P(RectHierarchyLayouts, BoundsContainDenselySampledInterpolant) {
  std::mt19937 rng(kSeed);
  const std::string where =
      " seed " + std::to_string(kSeed) + replay("BoundsContainDenselySampledInterpolant");
  for (int trial = 0; trial < 40; ++trial) {
    const grid::RectVolume v = trial % 3 == 2 ? kinked_volume(rng, 12) : random_volume(rng, 12);
    const RectHierarchy h(v, options(static_cast<int>(rng() % 4)));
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
      const double slack = h.is_stored(n) ? 0x1p-23 : 0;
      ASSERT_GE(f.sigma.lower, s_min * (1 - slack)) << describe(n, b) << where;
      ASSERT_LE(f.sigma.upper, s_max * (1 + slack)) << describe(n, b);
      ASSERT_GE(f.emission.lower, e_min * (1 - slack)) << describe(n, b);
      ASSERT_LE(f.emission.upper, e_max * (1 + slack)) << describe(n, b);
      ASSERT_LE(f.sigma.lower, f.sigma.mean);
      ASSERT_LE(f.sigma.mean, f.sigma.upper);
      // Conservative: random points of the box (and its corners and faces).
      for (int p = 0; p < 60; ++p) {
        const Eigen::Vector3d g = box_point(rng, b, p);
        const auto sample = v.sample_grid(g);
        // The test's own interpolation (double) rounds by a few ulps: on a constant region
        // (kinked volumes) it can land one ulp outside exact bounds, so allow 2^-50 of the value
        // for that rounding only.
        const auto slack_of = [](double x) { return 0x1p-50 * std::fabs(x); };
        ASSERT_GE(sample.sigma + slack_of(sample.sigma), f.sigma.lower)
            << describe(n, b) << " trial " << trial << where;
        ASSERT_LE(sample.sigma - slack_of(sample.sigma), f.sigma.upper)
            << describe(n, b) << " trial " << trial << where;
        ASSERT_GE(sample.emission + slack_of(sample.emission), f.emission.lower)
            << describe(n, b) << " trial " << trial << where;
        ASSERT_LE(sample.emission - slack_of(sample.emission), f.emission.upper)
            << describe(n, b) << " trial " << trial << where;
      }
    }
  }
}

TEST_P(RectHierarchyLayouts, ChildrenPartitionParentAndCellsAreReachedOnce) {
  std::mt19937 rng(kSeed + 1);
  const std::string where = " seed " + std::to_string(kSeed + 1) +
                            replay("ChildrenPartitionParentAndCellsAreReachedOnce");
  for (int trial = 0; trial < 60; ++trial) {
    const grid::RectVolume v = trial % 2 ? kinked_volume(rng, 20) : random_volume(rng, 20);
    const RectHierarchy h(v, options());
    std::vector<HierarchyNode> nodes;
    all_nodes(h, h.root(), nodes);
    std::set<std::uint64_t> ids;
    std::vector<int> reached(static_cast<std::size_t>(v.cells()[0] * v.cells()[1] * v.cells()[2]),
                             0);
    // The tree's height, counted here (adaptive nodes do not carry their depth).
    const std::function<int(const HierarchyNode&)> height = [&](const HierarchyNode& n) {
      if (h.box(n).is_cell()) return 0;
      const RectHierarchy::Split s = h.split(n);
      return 1 + std::max(height(s.low), s.has_high ? height(s.high) : 0);
    };
    EXPECT_EQ(height(h.root()), h.max_depth()) << where;
    for (const HierarchyNode& n : nodes) {
      ASSERT_TRUE(ids.insert(h.node_id(n)).second) << "duplicate node id" << where;
      const CellBox b = h.box(n);
      ASSERT_GT(b.cell_count(), 0);
      if (b.is_cell()) {
        // A box of one cell ends the descent (as in AEB).
        ++reached[static_cast<std::size_t>(b.lo[0] +
                                           v.cells()[0] * (b.lo[1] + v.cells()[1] * b.lo[2]))];
        continue;
      }
      const RectHierarchy::Split s = h.split(n);
      const CellBox lo = h.box(s.low);
      long children = lo.cell_count();
      ASSERT_EQ(lo.lo, b.lo);
      // Balanced: one level down. Both: depth < stored_depths() says stored (adaptive: a
      // computed node's depth field is not its depth, recon/hierarchy/adaptive_layout.h).
      if (!GetParam()) {
        ASSERT_EQ(s.low.depth, n.depth + 1);
      }
      ASSERT_EQ(h.is_stored(s.low), s.low.depth < h.stored_depths()) << describe(n, b) << where;
      ASSERT_EQ(h.is_stored(s.high), s.high.depth < h.stored_depths()) << describe(n, b) << where;
      // AEB cuts boxes itself: the children's boxes are the parent's cut at the plane.
      CellBox cut = b;
      cut.hi[s.axis] = std::min(cut.hi[s.axis], s.plane);
      ASSERT_EQ(lo.hi, cut.hi) << describe(n, b) << where;
      if (GetParam()) {
        ASSERT_TRUE(s.has_high);
      }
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
    for (int count : reached) ASSERT_EQ(count, 1) << " trial " << trial << where;
  }
}

TEST_P(RectHierarchyLayouts, RootMeanIsMeanOfCellMeans) {
  std::mt19937 rng(kSeed + 2);
  for (int trial = 0; trial < 20; ++trial) {
    const grid::RectVolume v = trial % 2 ? kinked_volume(rng, 16) : random_volume(rng, 16);
    const RectHierarchy h(v, options());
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

// A field that is affine plus noise of relative size `noise` (0: exactly affine), with a
// steep kink for some volumes, so the models range from exact to poor.
grid::RectVolume near_affine_volume(std::mt19937& rng, int max_dim, double noise) {
  grid::RectVolume v = random_volume(rng, max_dim);
  const Eigen::Vector3d g(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
  const double base = 1 + g.cwiseAbs().sum() * max_dim;  // keeps σ >= 0
  const bool kink = rng() % 3 == 0;
  const double kink_at = uniform(rng, 0, max_dim);
  const auto dims = v.dims();
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        double s = base + g.dot(Eigen::Vector3d(i, j, k));
        if (kink) s += 3 * std::max(0.0, i - kink_at);
        s *= 1 + noise * uniform(rng, -1, 1);
        v.set(i, j, k, s, v.emission(i, j, k));
      }
  return v;
}

TEST_P(RectHierarchyLayouts, LinearBoundsContainDenselySampledInterpolant) {
  std::mt19937 rng(kSeed + 5);
  for (int trial = 0; trial < 40; ++trial) {
    const double noise = trial % 4 == 0 ? 0 : std::pow(10.0, uniform(rng, -6, -0.5));
    const grid::RectVolume v = trial % 5 == 4   ? random_volume(rng, 12)  // rough: no structure
                               : trial % 5 == 3 ? kinked_volume(rng, 12)  // piecewise linear
                                                : near_affine_volume(rng, 12, noise);
    const RectHierarchy h(v, options(static_cast<int>(rng() % 4)));
    std::vector<HierarchyNode> nodes;
    all_nodes(h, h.root(), nodes);
    const std::string where = "seed " + std::to_string(kSeed + 5) + " trial " +
                              std::to_string(trial) + replay("LinearBounds*");
    for (const HierarchyNode& n : nodes) {
      const CellBox b = h.box(n);
      // Inherited from the stored ancestor, and (below the stored depths) fitted on demand.
      for (const LinearBound& l : {h.linear_sigma(n), h.linear_sigma(n, b)}) {
        ASSERT_TRUE(l.valid) << describe(n, b) << " " << where;
        ASSERT_GE(l.deviation, 0) << describe(n, b) << " " << where;
        for (int p = 0; p < 60; ++p) {
          const Eigen::Vector3d g = box_point(rng, b, p);
          const long double sigma = v.sample_grid(g).sigma;
          long double model = l.value;
          for (int a = 0; a < 3; ++a)
            model += static_cast<long double>(l.gradient[a]) * (g[a] - l.centre[a]);
          // The test's own interpolation (sample_grid, double) rounds by a few ulps of σ; the
          // bound covers the exact interpolant, so allow 1e-14 of σ for that rounding only.
          ASSERT_LE(std::fabs(sigma - model), l.deviation + 1e-14L * (1 + std::fabs(sigma)))
              << describe(n, b) << " at " << g.transpose() << " " << where;
        }
      }
    }
  }
}

// A volume whose emission follows absorption: ε = k·σ·(1 + noise) with k varying slowly, empty
// regions (σ = ε = 0), hard steps (the cloud scene's bars: σ and ε jump from 0 together), and in
// some trials samples with ε > 0 = σ (no finite ratio) or ε = 0 < σ (ratio 0).
grid::RectVolume ratio_volume(std::mt19937& rng, int max_dim, double noise, bool odd_samples) {
  const std::array<int, 3> dims{2 + static_cast<int>(rng() % (max_dim - 1)),
                                2 + static_cast<int>(rng() % (max_dim - 1)),
                                2 + static_cast<int>(rng() % (max_dim - 1))};
  grid::RectVolume v(dims, Eigen::Vector3d(uniform(rng, -3, 3), 0, 1), Eigen::Vector3d::Ones());
  const double k0 = std::pow(10.0, uniform(rng, -2, 1)), k_slope = uniform(rng, -0.05, 0.05);
  const double density = std::pow(10.0, uniform(rng, -3, 1.5));
  const double step_at = uniform(rng, 0, dims[2]);
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        double sigma = k < step_at ? 0 : density * uniform(rng, 0.2, 1);
        double ratio = k0 * (1 + k_slope * i) * (1 + noise * uniform(rng, -1, 1));
        if (odd_samples && rng() % 17 == 0) sigma = 0, ratio = 1;  // ε = 0 = σ unless below
        double emission = ratio * sigma;
        if (odd_samples && rng() % 23 == 0) emission = sigma == 0 ? 0.5 : 0;
        v.set(i, j, k, sigma, emission);
      }
  return v;
}

// The trilinear interpolant in long double, from the samples (independent of the library).
std::pair<long double, long double> interpolate(const grid::RectVolume& v,
                                                const Eigen::Vector3d& g) {
  std::array<int, 3> c{};
  std::array<long double, 3> f{};
  for (int a = 0; a < 3; ++a) {
    c[a] = std::clamp(static_cast<int>(std::floor(g[a])), 0, v.dims()[a] - 2);
    f[a] = static_cast<long double>(g[a]) - c[a];
  }
  long double sigma = 0, emission = 0;
  for (int corner = 0; corner < 8; ++corner) {
    long double w = 1;
    for (int a = 0; a < 3; ++a) w *= ((corner >> a) & 1) ? f[a] : 1 - f[a];
    const int i = c[0] + (corner & 1), j = c[1] + ((corner >> 1) & 1), k = c[2] + (corner >> 2);
    sigma += w * v.sigma(i, j, k);
    emission += w * v.emission(i, j, k);
  }
  return {sigma, emission};
}

// The multilinear bounds (adaptive layout, stored nodes) against the interpolant in long double
// at dense points of each stored node's box, on rough, kinked, near-affine and bilinear fields
// (σ = a + b·x·z + noise: the cloud's soft faces); on an exactly bilinear field the root's model
// is exact to rounding, where the affine one is not.
TEST_P(RectHierarchyLayouts, MultilinearBoundsHoldAtDenselySampledPoints) {
  std::mt19937 rng(kSeed + 11);
  int checked = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const double noise = trial % 4 == 0 ? 0 : std::pow(10.0, uniform(rng, -6, -1));
    grid::RectVolume v = trial % 5 == 4   ? random_volume(rng, 12)
                         : trial % 5 == 3 ? kinked_volume(rng, 12)
                                          : near_affine_volume(rng, 12, noise);
    const bool bilinear = trial % 5 < 2;
    if (bilinear) {  // σ = base + g·p + b·x·z (times the noise), no kink
      const Eigen::Vector3d g(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      const double b = uniform(rng, 0.01, 0.3), base = 1 + g.cwiseAbs().sum() * 12;
      for (int k = 0; k < v.dims()[2]; ++k)
        for (int j = 0; j < v.dims()[1]; ++j)
          for (int i = 0; i < v.dims()[0]; ++i)
            v.set(i, j, k,
                  (base + g.dot(Eigen::Vector3d(i, j, k)) + b * i * k) *
                      (1 + noise * uniform(rng, -1, 1)),
                  v.emission(i, j, k));
    }
    const RectHierarchy h(v, options());
    const std::string where = "seed " + std::to_string(kSeed + 11) + " trial " +
                              std::to_string(trial) + replay("MultilinearBounds*");
    std::vector<HierarchyNode> nodes;
    all_nodes(h, h.root(), nodes);
    for (const HierarchyNode& n : nodes) {
      const MultilinearBound m = h.multilinear_sigma(n);
      // Stored for the adaptive layout's stored nodes only.
      ASSERT_EQ(m.valid, GetParam() && h.is_stored(n)) << describe(n, h.box(n)) << " " << where;
      if (!m.valid) continue;
      const CellBox b = h.box(n);
      ASSERT_TRUE(b.lo == m.box.lo && b.hi == m.box.hi) << describe(n, b) << " " << where;
      ASSERT_GE(m.deviation, 0) << where;
      for (int p = 0; p < 60; ++p) {
        const Eigen::Vector3d g = box_point(rng, b, p);
        const long double sigma = interpolate(v, g).first;
        long double model = 0;
        for (int corner = 0; corner < 8; ++corner) {
          long double w = m.corner[static_cast<std::size_t>(corner)];
          for (int a = 0; a < 3; ++a) {
            const long double u = (static_cast<long double>(g[a]) - b.lo[a]) / (b.hi[a] - b.lo[a]);
            w *= (corner >> a) & 1 ? u : 1 - u;
          }
          model += w;
        }
        ASSERT_LE(std::fabs(sigma - model), static_cast<long double>(m.deviation))
            << describe(n, b) << " at " << g.transpose() << " " << where;
        ++checked;
      }
      if (bilinear && noise == 0 && n.depth == 0) {
        double sigma_max = 0;
        for (double x : v.sigma_values()) sigma_max = std::max(sigma_max, x);
        EXPECT_LE(m.deviation, 1e-6 * sigma_max) << "bilinear field not fitted " << where;
      }
    }
  }
  if (GetParam()) {
    EXPECT_GT(checked, 10000);
  }
}

// lower·σ <= ε <= upper·σ at dense random points (corners, faces, interior) of every node's box,
// stored or inheriting its stored ancestor's bounds, in long double with no slack; and tight:
// with ε = k·σ exactly (no noise, no odd samples) the bounds are k up to float rounding.
TEST_P(RectHierarchyLayouts, RatioBoundsHoldAtDenselySampledPoints) {
  std::mt19937 rng(kSeed + 8);
  int finite = 0, tight = 0, exact_cases = 0;
  for (int trial = 0; trial < 40; ++trial) {
    const double noise = trial % 3 == 0 ? 0 : std::pow(10.0, uniform(rng, -8, -0.5));
    const bool odd = trial % 4 == 1;
    const grid::RectVolume v = trial % 7 == 6 ? random_volume(rng, 12)  // unrelated ε and σ
                                              : ratio_volume(rng, 12, noise, odd);
    const RectHierarchy h(v, options(static_cast<int>(rng() % 4)));
    std::vector<HierarchyNode> nodes;
    all_nodes(h, h.root(), nodes);
    const std::string where = "seed " + std::to_string(kSeed + 8) + " trial " +
                              std::to_string(trial) + replay("RatioBounds*");
    for (const HierarchyNode& n : nodes) {
      const CellBox b = h.box(n);
      const RatioBound r = h.emission_ratio(n);
      ASSERT_GE(r.lower, 0) << describe(n, b) << " " << where;
      ASSERT_LE(r.lower, r.upper) << describe(n, b) << " " << where;
      if (r.upper < std::numeric_limits<double>::infinity()) ++finite;
      if (noise == 0 && !odd && trial % 7 != 6 && r.upper > 0 &&
          r.upper < std::numeric_limits<double>::infinity()) {
        ++exact_cases;
        // Stored floats of the ratios of one node's samples: k varies by k_slope per cell, so
        // compare with the extremes over the node's own samples.
        double lo = std::numeric_limits<double>::infinity(), hi = 0;
        const CellBox sb = h.box(n);
        for (int k = sb.lo[2]; k <= sb.hi[2]; ++k)
          for (int j = sb.lo[1]; j <= sb.hi[1]; ++j)
            for (int i = sb.lo[0]; i <= sb.hi[0]; ++i)
              if (v.sigma(i, j, k) > 0) {
                lo = std::min(lo, v.emission(i, j, k) / v.sigma(i, j, k));
                hi = std::max(hi, v.emission(i, j, k) / v.sigma(i, j, k));
              }
        // Inherited bounds cover the ancestor's box, so only stored nodes must be this tight.
        if (h.is_stored(n) && r.upper <= hi * (1 + 1e-6) && r.lower >= lo * (1 - 1e-6))
          ++tight;
        else if (h.is_stored(n))
          ADD_FAILURE() << "loose ratio bounds [" << r.lower << ", " << r.upper
                        << "] against samples [" << lo << ", " << hi << "] " << describe(n, b)
                        << " " << where;
      }
      for (int p = 0; p < 40; ++p) {
        const Eigen::Vector3d g = box_point(rng, b, p);
        const auto [sigma, emission] = interpolate(v, g);
        if (r.upper < std::numeric_limits<double>::infinity()) {
          ASSERT_LE(emission, static_cast<long double>(r.upper) * sigma)
              << describe(n, b) << " at " << g.transpose() << " " << where;
        }
        ASSERT_GE(emission, static_cast<long double>(r.lower) * sigma)
            << describe(n, b) << " at " << g.transpose() << " " << where;
      }
    }
  }
  EXPECT_GT(finite, 1000);  // the bounds are mostly usable, not just valid
  EXPECT_GT(exact_cases, 100);
  EXPECT_GT(tight, 50);
}

// A sample with emission but no absorption leaves its nodes without a finite upper ratio (and
// every ancestor of them), and a hierarchy built without the option says nothing.
TEST_P(RectHierarchyLayouts, RatioBoundsOfEmissionWithoutAbsorption) {
  grid::RectVolume v({6, 5, 4}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  for (int k = 0; k < 4; ++k)
    for (int j = 0; j < 5; ++j)
      for (int i = 0; i < 6; ++i) v.set(i, j, k, 0.5, 0.25);
  v.set(5, 4, 3, 0, 0.25);
  const RectHierarchy h(v, options());
  EXPECT_EQ(h.emission_ratio(h.root()).upper, std::numeric_limits<double>::infinity());
  std::vector<HierarchyNode> nodes;
  all_nodes(h, h.root(), nodes);
  int clean = 0;
  for (const HierarchyNode& n : nodes) {
    const CellBox b = h.box(n);
    const bool has_odd = b.hi[0] == 5 && b.hi[1] == 4 && b.hi[2] == 3;
    const RatioBound r = h.emission_ratio(n);
    if (has_odd) {
      EXPECT_EQ(r.upper, std::numeric_limits<double>::infinity()) << describe(n, b);
    } else if (h.is_stored(n)) {
      ++clean;
      EXPECT_LE(r.lower, 0.5) << describe(n, b);
      EXPECT_GE(r.upper, 0.5) << describe(n, b);
      EXPECT_LT(r.upper, 0.5 * (1 + 1e-6)) << describe(n, b);
    }
  }
  EXPECT_GT(clean, GetParam() ? 2 : 5);  // adaptive: nodes of up to 8 cells are not stored
  RectHierarchy::Options without = options();
  without.emission_ratio = false;
  const RectHierarchy plain(v, without);
  EXPECT_EQ(plain.emission_ratio(plain.root()).lower, 0);
  EXPECT_EQ(plain.emission_ratio(plain.root()).upper, std::numeric_limits<double>::infinity());
}

TEST_P(RectHierarchyLayouts, AffineFieldHasTightRootModel) {
  grid::RectVolume v({33, 20, 17}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  for (int k = 0; k < 17; ++k)
    for (int j = 0; j < 20; ++j)
      for (int i = 0; i < 33; ++i) v.set(i, j, k, 0.5 + 0.02 * i + 0.01 * j + 0.03 * k, 0);
  const RectHierarchy h(v, options());
  const LinearBound root = h.linear_sigma(h.root());
  const FieldBounds zero = h.bounds(h.root());
  // Range of σ over the volume: 0.02·32 + 0.01·19 + 0.03·16 = 1.31; the model is exact up to
  // float rounding, so its deviation is five orders of magnitude below the range.
  EXPECT_NEAR(zero.sigma.upper - zero.sigma.lower, 1.31, 1e-6);
  EXPECT_LE(root.deviation, 1e-6);
  EXPECT_NEAR(root.gradient[0], 0.02, 1e-7);
  EXPECT_NEAR(root.gradient[1], 0.01, 1e-7);
  EXPECT_NEAR(root.gradient[2], 0.03, 1e-7);
  // Without first_order there is no model.
  RectHierarchy::Options zero_order = options();
  zero_order.first_order = false;
  const RectHierarchy plain(v, zero_order);
  EXPECT_FALSE(plain.linear_sigma(plain.root()).valid);
}

TEST_P(RectHierarchyLayouts, ParallelBuildEqualsSerial) {
  std::mt19937 rng(kSeed + 3);
  for (int trial = 0; trial < 2; ++trial) {
    const grid::RectVolume v = trial ? kinked_volume(rng, 40) : random_volume(rng, 40);
    const RectHierarchy serial(v, options(1, false)), parallel(v, options(1, true));
    std::vector<HierarchyNode> nodes;
    all_nodes(serial, serial.root(), nodes);
    for (const HierarchyNode& n : nodes) {
      ASSERT_EQ(serial.node_id(n), parallel.node_id(n));
      ASSERT_EQ(serial.box(n).lo, parallel.box(n).lo);
      ASSERT_EQ(serial.box(n).hi, parallel.box(n).hi);
      const FieldBounds a = serial.bounds(n), b = parallel.bounds(n);
      ASSERT_EQ(a.sigma.lower, b.sigma.lower);
      ASSERT_EQ(a.sigma.mean, b.sigma.mean);
      ASSERT_EQ(a.sigma.upper, b.sigma.upper);
      ASSERT_EQ(a.emission.upper, b.emission.upper);
      const LinearBound la = serial.linear_sigma(n), lb = parallel.linear_sigma(n);
      ASSERT_EQ(la.value, lb.value);
      ASSERT_EQ(la.gradient, lb.gradient);
      ASSERT_EQ(la.deviation, lb.deviation);
      ASSERT_EQ(serial.emission_ratio(n).lower, parallel.emission_ratio(n).lower);
      ASSERT_EQ(serial.emission_ratio(n).upper, parallel.emission_ratio(n).upper);
    }
    EXPECT_EQ(serial.memory_bytes(), parallel.memory_bytes());
  }
}

TEST_P(RectHierarchyLayouts, MemoryWithinSixteenBytesPerVoxel) {
  for (const std::array<int, 3> dims :
       {std::array<int, 3>{64, 64, 64}, {65, 33, 17}, {97, 97, 116}, {2, 2, 2}}) {
    grid::RectVolume v(dims, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
    const RectHierarchy h(v, options());
    const double per_voxel =
        static_cast<double>(h.memory_bytes()) / static_cast<double>(v.sample_count());
    // The tiny volume is dominated by the fixed level table; the budget is about real volumes.
    RectHierarchy::Options zero_order = options();
    zero_order.first_order = zero_order.emission_ratio = false;
    const RectHierarchy plain(v, zero_order);
    const double plain_per_voxel =
        static_cast<double>(plain.memory_bytes()) / static_cast<double>(v.sample_count());
    if (v.sample_count() >= 1000) {
      EXPECT_LE(per_voxel, 16.0) << dims[0] << "x" << dims[1] << "x" << dims[2];
      EXPECT_LE(per_voxel, 14.0)
          << "default layout (first-order models, ratio bounds) should be ~13 bytes per voxel";
      EXPECT_LE(plain_per_voxel, 8.0) << "zero-order layout should be ~6 bytes per voxel";
    }
    // Balanced: every level keeps the cells, the deepest level's node count is the cell count.
    if (!GetParam()) {
      EXPECT_TRUE(h.box(HierarchyNode{h.max_depth(), {0, 0, 0}}).is_cell());
    }
  }
}

}  // namespace
}  // namespace echo4d::recon
