// The k-d layout of a hierarchy behind one type: the implicit balanced layout
// (recon/hierarchy/hierarchy_layout.h) or the data-adaptive one
// (recon/hierarchy/adaptive_layout.h). A hierarchy asks it for boxes, splits, ids and storage slots
// and never branches on which layout it has; the one branch per query is here (a predictable one: a
// hierarchy never changes layout). Both layouts number the stored nodes' slots so that depth <
// stored_depths() is is_stored().
#pragma once

#include <cstddef>
#include <cstdint>

#include "recon/hierarchy/adaptive_layout.h"
#include "recon/hierarchy/hierarchy_layout.h"

namespace echo4d::recon {

class KdLayout {
 public:
  KdLayout() = default;
  explicit KdLayout(HierarchyLayout balanced) : balanced_(std::move(balanced)) {}
  explicit KdLayout(AdaptiveLayout adaptive) : is_adaptive_(true), adaptive_(std::move(adaptive)) {}

  bool adaptive() const { return is_adaptive_; }
  // The layouts themselves, for what only one of them has (the balanced one's bottom-up build,
  // the adaptive one's statistics); each is empty unless it is the one in use.
  const HierarchyLayout& balanced_layout() const { return balanced_; }
  const AdaptiveLayout& adaptive_layout() const { return adaptive_; }

  // Depth of the single cells (balanced); adaptive: the tree's height.
  int max_depth() const { return is_adaptive_ ? adaptive_.max_depth() : balanced_.max_depth(); }
  int stored_depths() const {
    return is_adaptive_ ? adaptive_.stored_depths() : balanced_.stored_depths();
  }
  std::size_t stored_count() const {
    return is_adaptive_ ? adaptive_.stored_count() : balanced_.stored_count();
  }
  bool is_stored(const HierarchyNode& node) const {
    return is_adaptive_ ? adaptive_.is_stored(node) : node.depth < balanced_.stored_depths();
  }
  CellBox box(const HierarchyNode& node) const {
    return is_adaptive_ ? adaptive_.box(node) : balanced_.box(node);
  }
  HierarchySplit split(const HierarchyNode& node) const {
    return is_adaptive_ ? adaptive_.split(node) : balanced_.split(node);
  }
  std::uint64_t node_id(const HierarchyNode& node) const {
    return is_adaptive_ ? adaptive_.node_id(node) : balanced_.node_id(node);
  }
  // The slot of a stored node (requires is_stored(node)).
  std::size_t storage_index(const HierarchyNode& node) const {
    return is_adaptive_ ? adaptive_.storage_index(node) : balanced_.storage_index(node);
  }
  // The slot of the node if stored, else of its deepest stored ancestor, and that one's box.
  std::size_t ancestor_slot(const HierarchyNode& node, CellBox* ancestor_box) const {
    if (is_adaptive_) {
      const std::size_t slot = adaptive_.storage_index(node);
      if (ancestor_box) *ancestor_box = adaptive_.stored_box(slot);
      return slot;
    }
    const HierarchyNode stored = balanced_.stored_ancestor(node);
    if (ancestor_box) *ancestor_box = balanced_.box(stored);
    return balanced_.storage_index(stored);
  }
  std::size_t memory_bytes() const {
    return is_adaptive_ ? adaptive_.memory_bytes() : balanced_.memory_bytes();
  }

 private:
  bool is_adaptive_ = false;
  HierarchyLayout balanced_;
  AdaptiveLayout adaptive_;
};

}  // namespace echo4d::recon
