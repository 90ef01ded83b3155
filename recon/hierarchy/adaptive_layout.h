// A data-adaptive k-d layout for RectHierarchy (Options::adaptive_planes): the split planes are
// placed at the data's kinks, so nodes become (nearly) affine and AEB's first-order bounds are
// tight over large nodes, where the balanced layout (recon/hierarchy/hierarchy_layout.h) must
// descend to single cells to isolate a feature that is thin along one axis.
//
// Split choice (top-down, breadth first). For a node and an axis a, the kink mass of an interior
// sample plane p (lo < p < hi) is K_a(p) = Σ over the node's samples s on the plane of
// D_a(s) = |Δ²_a σ(s)|/range(σ) + |Δ²_a ε(s)|/range(ε), the second differences along a. A
// plane with D_a = 0 over the node's samples leaves the interpolant affine along a across it;
// a kink on a box face does not spoil an affine fit inside, so splitting at kink planes makes
// nodes affine. A plane is a kink plane of the node when it is distinct (K at least
// `kink_ratio` times the mean over the axis's interior planes, and `kink_share` of their sum)
// and planar (D > 0 on at least `min_coverage` of its samples): noise, multilinear data and
// curved surfaces, whose second differences are spread over many planes or patches of them,
// offer none. The axis whose best kink is the most distinct (largest K / mean) is split, at its
// kink plane nearest the middle (so a run of kinks gives a balanced tree over them, not a chain).
// Beyond `max_kink_depth` (and wherever no plane is distinct) one more kind of plane is a kink
// plane (`single_kinks`): an axis's only plane with K > 0 (planar as above), if one of the two
// children it makes has no kink on any interior plane along any axis (σ and ε exactly
// multilinear in it: an empty or constant margin, a ramp's last cells). The data bends along
// that axis there and nowhere else in the node; the ratio test cannot see it in a node of fewer
// than `kink_ratio` interior planes (the cloud scene's top ramp ends at z = 57, which the node
// z ∈ [55, 63) must split at to be one exactly bilinear piece and one empty one). Without the
// multilinear-child condition such planes peel thin slabs off curved fields (measured on the
// density scene: 15% more AEB refinements).
// Without a kink plane the node gets balanced_split (below).
// D is kept in fixed point (2^-20 of the range) in per-axis 2D prefix sums (with the counts of
// D > 0), so each K is four exact integer look-ups (build-time scratch only: 36 bytes a sample)
// and the tree does not depend on summation order.
//
// Storage. A node is stored when it has more than `brick_cells` cells (the root always); a split
// is taken only if both children are stored (a balanced split that is not falls back to the
// middle of the longest axis). A stored node without a split (no split leaves both children
// above the threshold) is a stored leaf: its sub-tree, all balanced_split, is computed on demand
// (bounds from samples; models and ratios the leaf's). Stored slots are numbered breadth first from
// the root, the two children of a node consecutively, so a depth's nodes are contiguous.
//
// Node encoding (HierarchyNode is opaque to AEB): a stored node is {depth, {slot, 0, 0}}, depth
// its depth in the tree (< stored_depths()); a node below a stored leaf (computed) is
// {stored_depths() + leaf slot, {lo | hi << 16 per axis}}: its box itself, so that splitting it
// is a few bit operations (AEB's descent splits computed nodes most). So, as in the balanced
// layout, exactly the stored nodes have depth < stored_depths(); a computed node's `depth` is
// not its depth in the tree (max_depth() is). A box determines a node below its leaf, so node
// ids (the slot, or stored_count() + leaf slot·2^30 + the box relative to the leaf's in 5 bits
// per coordinate; a stored leaf spans at most 2·brick_cells + 1 cells along any axis, checked at
// build) are unique.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "recon/grid/rect_volume.h"
#include "recon/hierarchy/hierarchy_layout.h"  // CellBox, HierarchyNode, HierarchySplit

namespace echo4d::recon {

class AdaptiveLayout {
 public:
  // Defaults measured on the AEB benchmark scenes (docs/results/aeb.md): kink splits pay where
  // they separate large regions of different kind (the cloud scene's emissive bars from its
  // absorbing cloud, the cloud's ramps) and cost refinements where they peel thin slabs off
  // curved surfaces (the bone and density scenes), hence strict distinctness, coverage and
  // depth limits.
  struct Options {
    long brick_cells = 8;        // nodes of at most this many cells are not stored
    double kink_ratio = 8;       // a kink plane has K >= kink_ratio × its axis's mean K ...
    double kink_share = 0;       // ... and K >= kink_share × its axis's total K ...
    double min_coverage = 0.25;  // ... and D > 0 on at least this share of its samples
    int max_kink_depth = 4;      // distinct kink splits only at depths below this
    // At any depth, split at an axis's only kink plane (see the header comment).
    bool single_kinks = true;
    bool central = true;  // of an axis's kink planes the one nearest the middle (else largest K)
    bool axis_by_distinctness = true;  // the axis of the largest K / mean K (else largest K)
  };

  AdaptiveLayout() = default;
  // Requires brick_cells in [1, 15] (the packed boxes) and at most 65535 cells per axis.
  AdaptiveLayout(const grid::RectVolume& volume, const Options& options);

  std::size_t stored_count() const { return nodes_.size(); }
  // The tree's height: the depth of its deepest node (single cells are at depths up to this).
  int max_depth() const { return max_depth_; }
  // Depths that hold stored nodes (0 .. stored_depths()−1).
  int stored_depths() const { return stored_depths_; }

  bool is_stored(const HierarchyNode& node) const { return node.depth < stored_depths_; }
  // The node's slot if stored, else its stored leaf's (whose box contains the node's box).
  std::size_t storage_index(const HierarchyNode& node) const {
    return static_cast<std::size_t>(is_stored(node) ? node.index[0] : node.depth - stored_depths_);
  }
  // Whether a stored slot's children are computed (not stored).
  bool is_stored_leaf(std::size_t slot) const { return nodes_[slot].low_child == 0; }
  CellBox stored_box(std::size_t slot) const;
  CellBox box(const HierarchyNode& node) const;
  // Requires a box of more than one cell.
  HierarchySplit split(const HierarchyNode& node) const;
  std::uint64_t node_id(const HierarchyNode& node) const;

  // Visits every stored node once, deepest depth first, so a node's stored children are done
  // before it; a depth's nodes in parallel (OpenMP) when `parallel`, each call writing only its
  // own slot. `leaf`: the slot's children are not stored.
  using StoredVisitor = std::function<void(const HierarchyNode& node, std::size_t slot, bool leaf)>;
  void build_bottom_up(bool parallel, const StoredVisitor& visit) const;

  // Bytes of the node table (not counting sizeof(*this)).
  std::size_t memory_bytes() const;
  // How many stored nodes were split at a kink plane (the others: balanced or stored leaves).
  std::size_t kink_splits() const { return kink_splits_; }

 private:
  // 20 bytes: the box (to answer box() and the σ models' centres without walking the tree), the
  // split, and the first child (0: stored leaf, since the root is never a child).
  struct Node {
    std::uint16_t lo[3], hi[3];
    std::uint32_t low_child;
    std::uint16_t plane;
    std::uint8_t axis;
  };

  HierarchySplit implicit_split(int leaf_depth, const CellBox& b) const;

  std::vector<Node> nodes_;
  std::vector<std::size_t> depth_begin_;  // slots of depth d: [depth_begin_[d], depth_begin_[d+1])
  int max_depth_ = 0;
  int stored_depths_ = 0;
  std::size_t kink_splits_ = 0;
};

// The balanced split of a box of more than one cell: along the axis with the most power-of-two
// levels left (ceil(log2(cells)); ties x, y, z), at the plane inside it that is a multiple of
// the largest power of two (the middle of a
// power-of-two box; elsewhere it returns to the balanced layout's planes as soon as it can, so
// sub-trees below kink planes stay aligned like recon/hierarchy/hierarchy_layout.h's). Returns
// {axis, plane}.
std::array<int, 2> balanced_split(const CellBox& box);

}  // namespace echo4d::recon
