// The span tree against independent answers: the root must enclose the exact front-to-back
// composite of any values inside the leaves' intervals (computed here in long double from the
// leaves in order, not through the tree), the estimates must follow scalar compositing, and
// selection must respect closed leaves, the weights and the front/back bounds it reports.
#include "render/span_tree.h"

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "tests/random_uniform.h"

namespace echo4d::render {
namespace {

constexpr unsigned kSeed = 20240605u;

using testing::uniform;

// A random leaf: intensity within [0, 2], transparency within [0, 1], widths from 0 up.
Composite random_leaf(std::mt19937& rng) {
  Composite c;
  const double i_lo = uniform(rng, 0, 1), i_w = (rng() % 4 == 0) ? 0 : uniform(rng, 0, 1);
  c.intensity = {i_lo, i_lo + 0.5 * i_w, i_lo + i_w};
  const double t_lo = uniform(rng, 0, 1), t_hi = std::min(1.0, t_lo + uniform(rng, 0, 0.5));
  c.transparency = {t_lo, 0.5 * (t_lo + t_hi), t_hi};
  return c;
}

// Leaves in front-to-back order (in-order walk).
void leaves_in_order(const SpanTree& tree, int n, std::vector<int>& out) {
  if (tree.is_leaf(n)) {
    out.push_back(n);
    return;
  }
  leaves_in_order(tree, tree.node(n).front, out);
  leaves_in_order(tree, tree.node(n).back, out);
}

// Random splits and updates of random leaves.
SpanTree random_tree(std::mt19937& rng, int steps) {
  SpanTree tree;
  tree.reset(random_leaf(rng), 0, true);
  for (int s = 0; s < steps; ++s) {
    std::vector<int> leaves;
    leaves_in_order(tree, 0, leaves);
    const int leaf = leaves[rng() % leaves.size()];
    if (rng() % 3 == 0) {
      tree.update(leaf, random_leaf(rng), rng() % 4 != 0);
    } else {
      SpanTree::Part f{random_leaf(rng), 0, rng() % 4 != 0, 1};
      SpanTree::Part b{random_leaf(rng), 0, rng() % 4 != 0, 1};
      tree.split(leaf, f, b);
    }
  }
  return tree;
}

TEST(SpanTree, RootEnclosesEveryCompositeOfLeafValues) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < 300; ++trial) {
    const SpanTree tree = random_tree(rng, 1 + static_cast<int>(rng() % 40));
    std::vector<int> leaves;
    leaves_in_order(tree, 0, leaves);
    const Composite& root = tree.total();
    // Extreme and random picks inside the leaves' intervals, composited exactly enough.
    for (int pick = 0; pick < 20; ++pick) {
      long double intensity = 0, transparency = 1, est_i = 0, est_t = 1;
      for (int leaf : leaves) {
        const Composite& c = tree.node(leaf).value;
        const int mode = pick % 3;  // 0: lower ends, 1: upper ends, 2: random inside
        const double i = mode == 0   ? c.intensity.lower
                         : mode == 1 ? c.intensity.upper
                                     : uniform(rng, c.intensity.lower, c.intensity.upper);
        const double t = mode == 0   ? c.transparency.lower
                         : mode == 1 ? c.transparency.upper
                                     : uniform(rng, c.transparency.lower, c.transparency.upper);
        intensity += transparency * static_cast<long double>(i);
        transparency *= t;
        est_i += est_t * c.intensity.estimate;
        est_t *= c.transparency.estimate;
      }
      ASSERT_LE(root.intensity.lower, intensity) << "seed " << kSeed << " trial " << trial;
      ASSERT_GE(root.intensity.upper, intensity) << "seed " << kSeed << " trial " << trial;
      ASSERT_LE(root.transparency.lower, transparency) << "seed " << kSeed << " trial " << trial;
      ASSERT_GE(root.transparency.upper, transparency) << "seed " << kSeed << " trial " << trial;
      // Estimates follow scalar compositing (different association: rounding only).
      ASSERT_NEAR(root.intensity.estimate, static_cast<double>(est_i),
                  1e-12 * static_cast<double>(1 + est_i));
      ASSERT_NEAR(root.transparency.estimate, static_cast<double>(est_t), 1e-12);
    }
    // Openness: the root is open iff some leaf is.
    bool any_open = false;
    for (int leaf : leaves) any_open = any_open || tree.node(leaf).open;
    ASSERT_EQ(tree.any_open(), any_open) << "seed " << kSeed << " trial " << trial;
  }
}

TEST(SpanTree, SelectReturnsOpenLeafWithTrueFrontAndBackBounds) {
  std::mt19937 rng(kSeed + 1);
  for (int trial = 0; trial < 300; ++trial) {
    const SpanTree tree = random_tree(rng, 1 + static_cast<int>(rng() % 40));
    const SpanTree::Selection sel = tree.select();
    if (!tree.any_open()) {
      EXPECT_EQ(sel.leaf, -1);
      continue;
    }
    ASSERT_GE(sel.leaf, 0);
    ASSERT_TRUE(tree.is_leaf(sel.leaf));
    ASSERT_TRUE(tree.node(sel.leaf).open) << "seed " << kSeed + 1 << " trial " << trial;
    // Upper bounds of the composite in front of and behind the leaf, from the leaves in order.
    std::vector<int> leaves;
    leaves_in_order(tree, 0, leaves);
    long double t_front = 1, i_back = 0, t_acc = 1;
    bool behind = false;
    for (int leaf : leaves) {
      const Composite& c = tree.node(leaf).value;
      if (leaf == sel.leaf) {
        behind = true;
        continue;
      }
      if (!behind) {
        t_front *= c.transparency.upper;
      } else {
        i_back += t_acc * c.intensity.upper;
        t_acc *= c.transparency.upper;
      }
    }
    EXPECT_GE(sel.front_transparency_upper, t_front) << "trial " << trial;
    EXPECT_GE(sel.back_intensity_upper, i_back) << "trial " << trial;
    EXPECT_GE(sel.error_estimate, 0);
  }
}

// One leaf carrying nearly all of the uncertainty is found wherever it sits.
TEST(SpanTree, SelectFindsDominantLeaf) {
  std::mt19937 rng(kSeed + 2);
  for (int trial = 0; trial < 200; ++trial) {
    SpanTree tree;
    const Composite tight{{0.5, 0.5, 0.5}, {0.9, 0.9, 0.9}};
    tree.reset(tight, 0, true);
    for (int s = 0; s < 30; ++s) {
      std::vector<int> leaves;
      leaves_in_order(tree, 0, leaves);
      const int leaf = leaves[rng() % leaves.size()];
      Composite a = tight, b = tight;
      a.intensity = {0.5, 0.5, 0.5 + 1e-6 * uniform(rng, 0, 1)};
      b.intensity = {0.5, 0.5, 0.5 + 1e-6 * uniform(rng, 0, 1)};
      tree.split(leaf, {a, 0, true, 1}, {b, 0, true, 1});
    }
    std::vector<int> leaves;
    leaves_in_order(tree, 0, leaves);
    const int dominant = leaves[rng() % leaves.size()];
    Composite wide = tight;
    wide.intensity = {0.0, 0.5, 1.0};
    tree.update(dominant, wide, true);
    EXPECT_EQ(tree.select().leaf, dominant) << "seed " << kSeed + 2 << " trial " << trial;
  }
}

TEST(SpanTree, ClosedLeavesAreNeverSelected) {
  SpanTree tree;
  const Composite wide{{0, 0.5, 1}, {0, 0.5, 1}};
  tree.reset(wide, 0, true);
  const auto [f, b] =
      tree.split(0, {wide, 1, false, 1}, {Composite{{0, 0, 1e-9}, {1, 1, 1}}, 2, true, 1});
  EXPECT_EQ(tree.select().leaf, b);  // the wide front leaf is closed
  tree.update(b, Composite{}, false);
  EXPECT_FALSE(tree.any_open());
  EXPECT_EQ(tree.select().leaf, -1);
  EXPECT_EQ(tree.node(f).payload, 1u);
}

TEST(SpanTree, WeightsDecideBetweenEqualErrors) {
  SpanTree tree;
  const Composite leaf{{0, 0.5, 1}, {1, 1, 1}};
  tree.reset(leaf, 0, true);
  const auto [f, b] = tree.split(0, {leaf, 1, true, 0.1f}, {leaf, 2, true, 1.0f});
  // Unweighted: equal E, ties go back (the thesis's "if E_f > E_b then front").
  EXPECT_EQ(tree.select(false).leaf, b);
  tree.update(f, leaf, true, 2.0f);
  EXPECT_EQ(tree.select(true).leaf, f);
  EXPECT_EQ(tree.depth(), 1);
}

// depth with the caller's scratch (reused across trees, as the casters do) equals depth().
TEST(SpanTree, DepthWithScratchEqualsDepth) {
  std::mt19937 rng(kSeed + 7);
  std::vector<int> scratch;
  for (int trial = 0; trial < 20; ++trial) {
    SpanTree tree;
    tree.reset(random_leaf(rng), 0, true);
    for (int step = 0; step < trial * 3; ++step) {
      const int leaf = tree.select().leaf;
      if (leaf < 0) break;
      tree.split(leaf, {random_leaf(rng), 0, true}, {random_leaf(rng), 0, true});
    }
    EXPECT_EQ(tree.depth(scratch), tree.depth()) << "trial " << trial;
  }
}

TEST(SpanTree, DeferredPropagationMatchesImmediate) {
  std::mt19937 rng(kSeed + 3);
  for (int trial = 0; trial < 100; ++trial) {
    SpanTree eager, lazy;
    const Composite first = random_leaf(rng);
    eager.reset(first, 0, true);
    lazy.reset(first, 0, true);
    for (int s = 0; s < 25; ++s) {
      const int leaf = static_cast<int>(rng() % static_cast<unsigned>(eager.size()));
      if (!eager.is_leaf(leaf)) continue;
      const SpanTree::Part f{random_leaf(rng), 0, true, 1}, b{random_leaf(rng), 0, true, 1};
      eager.split(leaf, f, b, true);
      lazy.split(leaf, f, b, false);
    }
    lazy.recompute_all();
    EXPECT_EQ(eager.total().intensity.lower, lazy.total().intensity.lower);
    EXPECT_EQ(eager.total().intensity.upper, lazy.total().intensity.upper);
    EXPECT_EQ(eager.total().transparency.estimate, lazy.total().transparency.estimate);
  }
}

// Recomposition uses a two-product form of over() for nonnegative finite bounds; it must be
// over() bit for bit (the bounds of AEB do not change with it), including bounds at 0 and 1,
// point intervals, tiny and huge magnitudes, and the fallback for infinite upper bounds.
TEST(SpanTree, RecompositionIsOverBitForBit) {
  std::mt19937 rng(kSeed + 4);
  const auto pick = [&](double lo, double hi) {
    switch (rng() % 6) {
      case 0:
        return lo;
      case 1:
        return hi;
      case 2:
        return lo + (hi - lo) * std::ldexp(uniform(rng, 0, 1), -static_cast<int>(rng() % 60));
      default:
        return uniform(rng, lo, hi);
    }
  };
  for (int trial = 0; trial < 200000; ++trial) {
    Composite parts[2];
    for (Composite& c : parts) {
      const double scale = std::ldexp(1.0, static_cast<int>(rng() % 80) - 60);
      const double i_lo = pick(0, 1) * scale, i_hi = i_lo + pick(0, 1) * scale;
      c.intensity = {i_lo, pick(i_lo, i_hi), i_hi};
      if (rng() % 500 == 0) c.intensity.upper = std::numeric_limits<double>::infinity();
      const double t_lo = pick(0, 1), t_hi = std::min(1.0, t_lo + pick(0, 1));
      c.transparency = {t_lo, pick(t_lo, t_hi), t_hi};
    }
    SpanTree tree;
    tree.reset(Composite{}, 0, true);
    tree.split(0, {parts[0], 0, true, 1}, {parts[1], 1, true, 1});
    const Composite want = over(parts[0], parts[1]);
    const Composite& got = tree.total();
    const std::string where = "seed " + std::to_string(kSeed + 4) + " trial " +
                              std::to_string(trial) +
                              " (replay: --gtest_filter=SpanTree.RecompositionIsOverBitForBit)";
    // (0·inf in the fallback can give NaN; then over() itself gives NaN too.)
    const auto same = [](double a, double b) {
      return std::bit_cast<std::uint64_t>(a) == std::bit_cast<std::uint64_t>(b) ||
             (std::isnan(a) && std::isnan(b));
    };
    ASSERT_TRUE(same(got.intensity.lower, want.intensity.lower))
        << got.intensity.lower << " vs " << want.intensity.lower << " " << where;
    ASSERT_TRUE(same(got.intensity.estimate, want.intensity.estimate)) << where;
    ASSERT_TRUE(same(got.intensity.upper, want.intensity.upper))
        << got.intensity.upper << " vs " << want.intensity.upper << " " << where;
    ASSERT_TRUE(same(got.transparency.lower, want.transparency.lower)) << where;
    ASSERT_TRUE(same(got.transparency.estimate, want.transparency.estimate)) << where;
    ASSERT_TRUE(same(got.transparency.upper, want.transparency.upper)) << where;
  }
}

}  // namespace
}  // namespace echo4d::render
