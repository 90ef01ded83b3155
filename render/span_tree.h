// The span tree of adaptive error bracketing (method notes §5, thesis §5.2.2–5.2.4): a binary tree
// over the contiguous segments of one ray, front to back. Every leaf holds the amended intervals
// [min, estimate, max] of one segment's intensity I and transparency T; every internal node holds
// the composite of its span ([I_f, T_f] over [I_b, T_b]), so the root holds the whole ray's
// certified interval at every step.
//
//   select  descends from the root by the error estimate E = T_front·(|I| + |T|·I_back) of the
//           front and back child (O(depth)); not guaranteed to find the global maximum.
//   split   turns a leaf into an internal node with two new leaves (its front and back part),
//   update  replaces a leaf's intervals; both recomposite from the leaf to the root (O(depth)).
//
// Generic: the tree knows nothing of grids; a leaf carries a 32-bit payload the caller uses to
// find its own description of the segment. Leaves can be closed (nothing more to refine, e.g.
// integrated to machine precision or exactly empty): select never returns a closed leaf.
// Memory is a flat vector reused across rays (reset keeps the capacity).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

#include "render/compositing.h"

namespace echo4d::render {

class SpanTree {
 public:
  struct Node {
    Composite value;
    int parent = -1;
    int front = -1;  // -1 for a leaf
    int back = -1;
    std::uint32_t payload = 0;  // leaves only
    // Leaf: may still be refined. Internal: some leaf below is open.
    bool open = true;
    // Cost-aware selection: a leaf's priority weight (expected error removed per unit of work is
    // E·weight when weight = 1/cost); an internal node keeps the largest weight of its open
    // leaves (optimistic). With all weights 1 this is the thesis's selection.
    float weight = 1;
  };

  // What select found: the leaf and, for the caller's tolerance choice, the composite in front of
  // it and behind it (estimates as the thesis uses them, and certified upper bounds).
  struct Selection {
    int leaf = -1;  // -1: no open leaf left
    double error_estimate = 0;
    double front_transparency_estimate = 1;
    double back_intensity_estimate = 0;
    double front_transparency_upper = 1;
    double back_intensity_upper = 0;
  };

  // One open or closed leaf spanning the whole ray.
  void reset(const Composite& whole, std::uint32_t payload, bool open, float weight = 1);

  const Composite& total() const { return nodes_[0].value; }
  const Node& node(int n) const { return nodes_[static_cast<std::size_t>(n)]; }
  int size() const { return static_cast<int>(nodes_.size()); }
  bool is_leaf(int n) const { return node(n).front < 0; }
  bool any_open() const { return nodes_[0].open; }

  // `weighted`: compare E·weight instead of E (cost-aware selection).
  Selection select(bool weighted = false) const;

  // Splits open or closed leaf `leaf` into front and back leaves; returns their indices
  // {front, back}. With propagate = false the ancestors are left stale (for building many
  // splits at once; call recompute_all() afterwards).
  struct Part {
    Composite value;
    std::uint32_t payload = 0;
    bool open = true;
    float weight = 1;
  };
  std::pair<int, int> split(int leaf, const Part& front, const Part& back, bool propagate = true);

  // New intervals for a leaf (after a quadrature), recomposited to the root.
  void update(int leaf, const Composite& value, bool open, float weight = 1);

  // Recomposites every internal node (children always come after their parent in the array).
  void recompute_all();

  // Largest number of edges from the root to a leaf (for statistics). `scratch` is working
  // memory the caller keeps between rays (a fresh vector per ray was a malloc per pixel); the
  // form without it allocates its own.
  int depth(std::vector<int>& scratch) const;
  int depth() const;

  // Heap bytes held (the node array's capacity), e.g. to budget trees kept between passes.
  std::size_t memory_bytes() const { return nodes_.capacity() * sizeof(Node); }

 private:
  void recompute(Node& n);
  void propagate_from(int n);
  std::vector<Node> nodes_;
};

}  // namespace echo4d::render
