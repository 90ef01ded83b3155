// The implicit k-d layout shared by the view-independent AEB hierarchies (RectHierarchy over a
// RectVolume's cells, CylHierarchy over a cylindrical grid's index-space cells), and the
// vocabulary they share (cell boxes, nodes, zero-order field bounds and their float storage).
//
// Layout (implicit, no pointers): per axis the n cells are split like a binary tree over the
// next power of two 2^L ≥ n, clipped to [0, n); at each depth every node is split along the same
// axis, the one with the most levels left (ties axis 0, 1, 2). A node is (depth, index per axis);
// its box along an axis at level l is [i·2^(L−l), min(n, (i+1)·2^(L−l))). Nodes of a depth are
// numbered contiguously in mixed radix (index 0 fastest), so a node's id and storage slot are
// computed, not looked up.
//
// Stored depths: the deepest `implicit_levels` depths are left to the hierarchies to compute
// from samples on demand; depths 0 .. stored_depths()−1 (at least the root) get storage slots,
// depth by depth from the root. HierarchyLayout knows nothing about what is stored;
// StoredFieldBounds and build_stored_bounds below are the zero-order storage and bottom-up merge
// both hierarchies share (they differ only in how a box's bounds come from samples).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "render/constant_bounds.h"

namespace echo4d::recon {

struct FieldBounds {
  render::ConstantRange sigma;
  render::ConstantRange emission;
  // σ = ε = 0 everywhere in the box: I = 0 and T = 1 exactly.
  bool empty() const { return sigma.upper == 0 && emission.upper == 0; }
};

// Half-open range of cells [lo, hi) per axis.
struct CellBox {
  std::array<int, 3> lo{0, 0, 0};
  std::array<int, 3> hi{0, 0, 0};
  long cell_count() const {
    return static_cast<long>(hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
  }
  bool is_cell() const { return hi[0] - lo[0] == 1 && hi[1] - lo[1] == 1 && hi[2] - lo[2] == 1; }
};

struct HierarchyNode {
  int depth = 0;
  std::array<int, 3> index{0, 0, 0};
};

// How a node divides: along `axis` at grid plane `plane` (a sample index) into the child below
// (`low`, cells < plane) and above (`high`). Near the far faces one child can be empty (has_high
// false): the node's box is then the low child's.
struct HierarchySplit {
  int axis = 0;
  int plane = 0;
  HierarchyNode low, high;
  bool has_high = true;
};

class HierarchyLayout {
 public:
  // No cells (the unused half of a KdLayout that is adaptive).
  HierarchyLayout() = default;
  // Requires cells >= 1 per axis and implicit_levels >= 0 (InternalError otherwise).
  HierarchyLayout(const std::array<int, 3>& cells, int implicit_levels);

  const std::array<int, 3>& cells() const { return cells_; }
  // Depth of the single cells (the deepest level).
  int max_depth() const { return static_cast<int>(levels_.size()) - 1; }
  int stored_depths() const { return stored_depths_; }
  // Storage slots of all stored depths together.
  std::size_t stored_count() const {
    return levels_[static_cast<std::size_t>(stored_depths_ - 1)].storage_offset +
           node_count(stored_depths_ - 1);
  }
  // Nodes at `depth` (all non-empty).
  std::size_t node_count(int depth) const;

  CellBox box(const HierarchyNode& node) const;
  // Requires depth < max_depth().
  HierarchySplit split(const HierarchyNode& node) const;
  // A unique number for every node of every depth (stored or not), dense from 0.
  std::uint64_t node_id(const HierarchyNode& node) const;
  // The slot of a stored node in [0, stored_count()); requires depth < stored_depths().
  std::size_t storage_index(const HierarchyNode& node) const {
    const Level& level = levels_[static_cast<std::size_t>(node.depth)];
    return level.storage_offset + level_index(level, node.index);
  }
  // The node itself if stored, else its deepest stored ancestor (whose box contains its box).
  HierarchyNode stored_ancestor(const HierarchyNode& node) const;

  // Visits every stored node once, depth by depth from the deepest stored one up to the root, so
  // a node's children (if stored) are done before it; the nodes of a depth are visited in
  // parallel (OpenMP, when `parallel` and the depth has enough nodes), each call writing only its
  // own slot. `deepest` is true at depth stored_depths()−1 (children not stored).
  using StoredVisitor =
      std::function<void(const HierarchyNode& node, std::size_t slot, bool deepest)>;
  void build_bottom_up(bool parallel, const StoredVisitor& visit) const;

  // Bytes of the level tables (not counting sizeof(*this)).
  std::size_t memory_bytes() const;

 private:
  struct Level {
    std::array<int, 3> axis_level{};  // per axis: how many times it has been split
    std::array<int, 3> count{};       // non-empty nodes per axis at this depth
    int split_axis = -1;              // axis split going to depth + 1 (-1 for the cells)
    std::uint64_t id_offset = 0;      // first node_id of this depth
    std::size_t storage_offset = 0;   // first stored node of this depth (if stored)
  };
  static std::size_t level_index(const Level& level, const std::array<int, 3>& index) {
    return static_cast<std::size_t>(index[0]) +
           static_cast<std::size_t>(level.count[0]) *
               (static_cast<std::size_t>(index[1]) +
                static_cast<std::size_t>(level.count[1]) * static_cast<std::size_t>(index[2]));
  }

  std::array<int, 3> cells_{};
  std::array<int, 3> axis_levels_{};  // L per axis: 2^L >= cells
  std::vector<Level> levels_;         // depth 0 .. max_depth
  int stored_depths_ = 0;             // depths 0 .. stored_depths_-1 are stored
};

// Zero-order bounds as the hierarchies store them: floats rounded outward (min down, max up),
// the mean clamped into them. 24 bytes.
struct StoredFieldBounds {
  float sigma_min, sigma_mean, sigma_max;
  float emission_min, emission_mean, emission_max;

  static StoredFieldBounds quantise(const FieldBounds& f);
  FieldBounds load() const {
    return {{sigma_min, sigma_mean, sigma_max}, {emission_min, emission_mean, emission_max}};
  }
};

// Fills `stored` (stored_count() slots) bottom-up: the deepest stored nodes from
// `from_samples(box)`, every other one from its stored children by min of mins and max of maxes
// (sound when the children's covers make up the parent's; their float bounds are already
// outward), the mean weighted by the children's cell counts. `also(node, slot)`, if given, is
// called once per stored node, in parallel like the rest (e.g. for per-node models).
void build_stored_bounds(const HierarchyLayout& layout, bool parallel,
                         std::vector<StoredFieldBounds>& stored,
                         const std::function<FieldBounds(const CellBox&)>& from_samples,
                         const std::function<void(const HierarchyNode&, std::size_t)>& also = {});

}  // namespace echo4d::recon
