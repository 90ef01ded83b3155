// The implicit k-d layout shared by RectHierarchy and CylHierarchy, against brute force over
// every node reached from the root: children partition their parent's box (split plane strictly
// inside it, or an empty high child at the far face), the leaves are the single cells, each
// reached exactly once; node ids are unique and dense per depth; storage slots are unique and
// dense over the stored depths; stored_ancestor is the real ancestor; the bottom-up build visits
// every slot once, children before parents. Random cell counts include 1 and non-powers of two.
#include "recon/hierarchy/hierarchy_layout.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <random>
#include <string>
#include <vector>

namespace echo4d::recon {
namespace {

constexpr unsigned kSeed = 7321u;

std::string describe(const std::array<int, 3>& cells, int implicit_levels) {
  std::string out = "cells ";
  for (int a = 0; a < 3; ++a) {
    if (a > 0) out += "x";
    out += std::to_string(cells[a]);
  }
  out += " implicit_levels ";
  out += std::to_string(implicit_levels);
  out += "; replay: recon_tests --gtest_filter='HierarchyLayout*'";
  return out;
}

struct Visited {
  HierarchyNode node;
  CellBox box;
  std::vector<HierarchyNode> path;  // ancestors, root first
};

void walk(const HierarchyLayout& layout, const HierarchyNode& n, std::vector<HierarchyNode>& path,
          std::vector<Visited>& out) {
  out.push_back({n, layout.box(n), path});
  if (n.depth == layout.max_depth()) return;
  const HierarchySplit s = layout.split(n);
  path.push_back(n);
  walk(layout, s.low, path, out);
  if (s.has_high) walk(layout, s.high, path, out);
  path.pop_back();
}

// Splits needed per axis: the smallest L with 2^L >= n (independent of the layout's loop).
int splits_for(int n) {
  int l = 0;
  for (long size = 1; size < n; size *= 2) ++l;
  return l;
}

void check_layout(const std::array<int, 3>& cells, int implicit_levels) {
  SCOPED_TRACE(describe(cells, implicit_levels));
  const HierarchyLayout layout(cells, implicit_levels);
  ASSERT_EQ(layout.cells(), cells);
  const int depths = splits_for(cells[0]) + splits_for(cells[1]) + splits_for(cells[2]) + 1;
  ASSERT_EQ(layout.max_depth() + 1, depths);
  ASSERT_EQ(layout.stored_depths(), std::max(1, depths - implicit_levels));

  std::vector<Visited> nodes;
  std::vector<HierarchyNode> path;
  walk(layout, HierarchyNode{}, path, nodes);

  const CellBox root = layout.box(HierarchyNode{});
  EXPECT_EQ(root.lo, (std::array<int, 3>{0, 0, 0}));
  EXPECT_EQ(root.hi, cells);

  std::vector<int> cell_hits(static_cast<std::size_t>(cells[0]) * cells[1] * cells[2], 0);
  std::vector<std::vector<std::uint64_t>> ids(static_cast<std::size_t>(depths));
  std::vector<int> slot_hits(layout.stored_count(), 0);
  std::vector<int> split_axis(static_cast<std::size_t>(depths), -2);
  for (const Visited& v : nodes) {
    const HierarchyNode& n = v.node;
    const CellBox& b = v.box;
    for (int a = 0; a < 3; ++a) {
      ASSERT_LE(0, b.lo[a]);
      ASSERT_LT(b.lo[a], b.hi[a]);
      ASSERT_LE(b.hi[a], cells[a]);
    }
    ids[static_cast<std::size_t>(n.depth)].push_back(layout.node_id(n));
    if (n.depth < layout.stored_depths()) {
      const std::size_t slot = layout.storage_index(n);
      ASSERT_LT(slot, layout.stored_count());
      ++slot_hits[slot];
    }
    // The deepest stored ancestor is the real one (the node itself when stored).
    const HierarchyNode up = layout.stored_ancestor(n);
    const HierarchyNode& expect =
        n.depth < layout.stored_depths() ? n : v.path[static_cast<std::size_t>(up.depth)];
    EXPECT_EQ(up.depth, std::min(n.depth, layout.stored_depths() - 1));
    EXPECT_EQ(up.depth, expect.depth);
    EXPECT_EQ(up.index, expect.index);

    if (n.depth == layout.max_depth()) {
      ASSERT_TRUE(b.is_cell());
      ++cell_hits[static_cast<std::size_t>(b.lo[0]) +
                  static_cast<std::size_t>(cells[0]) *
                      (static_cast<std::size_t>(b.lo[1]) +
                       static_cast<std::size_t>(cells[1]) * static_cast<std::size_t>(b.lo[2]))];
      continue;
    }
    const HierarchySplit s = layout.split(n);
    // Every node of a depth splits along the same axis.
    int& axis = split_axis[static_cast<std::size_t>(n.depth)];
    if (axis == -2) axis = s.axis;
    EXPECT_EQ(s.axis, axis);
    EXPECT_EQ(s.low.depth, n.depth + 1);
    CellBox low = b, high = b;
    if (s.has_high) {
      EXPECT_LT(b.lo[s.axis], s.plane);
      EXPECT_LT(s.plane, b.hi[s.axis]);
      low.hi[s.axis] = s.plane;
      high.lo[s.axis] = s.plane;
      const CellBox hb = layout.box(s.high);
      EXPECT_EQ(hb.lo, high.lo);
      EXPECT_EQ(hb.hi, high.hi);
      EXPECT_EQ(hb.cell_count() + layout.box(s.low).cell_count(), b.cell_count());
    } else {
      EXPECT_GE(s.plane, b.hi[s.axis]);
      EXPECT_EQ(b.hi[s.axis], cells[s.axis]);
    }
    const CellBox lb = layout.box(s.low);
    EXPECT_EQ(lb.lo, low.lo);
    EXPECT_EQ(lb.hi, low.hi);
  }
  for (const int hits : cell_hits) ASSERT_EQ(hits, 1);
  for (const int hits : slot_hits) ASSERT_EQ(hits, 1);

  // Ids: dense per depth, the depths one after another from 0.
  std::uint64_t next = 0;
  std::size_t stored = 0;
  for (int d = 0; d < depths; ++d) {
    std::vector<std::uint64_t>& v = ids[static_cast<std::size_t>(d)];
    ASSERT_EQ(v.size(), layout.node_count(d)) << "depth " << d;
    std::sort(v.begin(), v.end());
    for (std::size_t i = 0; i < v.size(); ++i) ASSERT_EQ(v[i], next + i) << "depth " << d;
    next += v.size();
    if (d < layout.stored_depths()) stored += v.size();
  }
  EXPECT_EQ(stored, layout.stored_count());

  // The bottom-up build: every slot once, serial order children before parents (by slot: a
  // node's children are stored after it, or not at all).
  for (const bool parallel : {false, true}) {
    std::vector<std::atomic<int>> visits(layout.stored_count());
    std::vector<int> done(layout.stored_count(), 0);
    layout.build_bottom_up(parallel, [&](const HierarchyNode& n, std::size_t slot, bool deepest) {
      ++visits[slot];
      EXPECT_EQ(slot, layout.storage_index(n));
      EXPECT_EQ(deepest, n.depth == layout.stored_depths() - 1);
      if (!parallel && !deepest) {
        const HierarchySplit s = layout.split(n);
        EXPECT_EQ(done[layout.storage_index(s.low)], 1);
        if (s.has_high) {
          EXPECT_EQ(done[layout.storage_index(s.high)], 1);
        }
      }
      if (!parallel) done[slot] = 1;
    });
    for (const auto& count : visits) ASSERT_EQ(count.load(), 1) << "parallel " << parallel;
  }
}

TEST(HierarchyLayout, HardCases) {
  for (const std::array<int, 3>& cells : {std::array<int, 3>{1, 1, 1},
                                          {1, 7, 1},
                                          {2, 1, 1},
                                          {1, 1, 33},
                                          {64, 3, 17},
                                          {5, 5, 5},
                                          {16, 16, 16},
                                          {9, 1, 2}})
    for (int implicit_levels : {0, 1, 3, 50}) check_layout(cells, implicit_levels);
}

TEST(HierarchyLayout, RandomCellCounts) {
  std::mt19937 rng(kSeed);
  for (int trial = 0; trial < 120; ++trial) {
    std::array<int, 3> cells{};
    // 1 one time in five, else 1..45 (non-powers of two dominate; small enough for ASan).
    for (int& c : cells) c = rng() % 5 == 0 ? 1 : 1 + static_cast<int>(rng() % 45);
    const int implicit_levels = static_cast<int>(rng() % 6);
    std::string trace = "seed ";
    trace += std::to_string(kSeed);
    trace += " trial ";
    trace += std::to_string(trial);
    SCOPED_TRACE(trace);
    check_layout(cells, implicit_levels);
    if (HasFatalFailure()) return;
  }
}

TEST(HierarchyLayout, RejectsEmptyAxesAndNegativeImplicitLevels) {
  EXPECT_ANY_THROW(HierarchyLayout({0, 3, 3}, 3));
  EXPECT_ANY_THROW(HierarchyLayout({3, 3, 3}, -1));
}

}  // namespace
}  // namespace echo4d::recon
