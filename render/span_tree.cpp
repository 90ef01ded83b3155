#include "render/span_tree.h"

#include <algorithm>
#include <limits>

#include "render/float_bits.h"
#include "render/util/error.h"

namespace echo4d::render {
namespace {

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// over() for finite, nonnegative operands (every value the AEB casters put in the tree:
// intensities >= 0, transparencies in [0, 1]) is over_nonnegative (two products instead of
// eight; the same bounds bit for bit at any magnitude above 2^-1020). Recomposition runs for
// every ancestor of every split leaf, the span tree's main cost in profiles. Anything else
// (negative or infinite bounds, where 0·inf may arise) goes to over() itself.
Composite over_fast(const Composite& front, const Composite& back) {
  const Amended& fi = front.intensity;
  const Amended& ft = front.transparency;
  const Amended& bi = back.intensity;
  const Amended& bt = back.transparency;
  const bool plain = fi.lower >= 0 && ft.lower >= 0 && bi.lower >= 0 && bt.lower >= 0 &&
                     fi.upper < kInfinity && ft.upper < kInfinity && bi.upper < kInfinity &&
                     bt.upper < kInfinity;
  return plain ? over_nonnegative(front, back) : over(front, back);
}

}  // namespace

void SpanTree::reset(const Composite& whole, std::uint32_t payload, bool open, float weight) {
  nodes_.clear();
  Node root;
  root.value = whole;
  root.payload = payload;
  root.open = open;
  root.weight = weight;
  nodes_.push_back(root);
}

SpanTree::Selection SpanTree::select(bool weighted) const {
  Selection s;
  if (!nodes_[0].open) return s;
  int n = 0;
  double t_front = 1, i_back = 0;        // estimates (the thesis's descent)
  double t_front_hi = 1, i_back_hi = 0;  // certified upper bounds, rounded up
  double error = 0;
  while (!is_leaf(n)) {
    const Node& f = node(node(n).front);
    const Node& b = node(node(n).back);
    const double i_mid = b.value.intensity.estimate + b.value.transparency.estimate * i_back;
    const double t_mid = t_front * f.value.transparency.estimate;
    const double e_f = t_front * (f.value.intensity.width() + f.value.transparency.width() * i_mid);
    const double e_b = t_mid * (b.value.intensity.width() + b.value.transparency.width() * i_back);
    bool go_front;
    if (!f.open) {
      go_front = false;
    } else if (!b.open) {
      go_front = true;
    } else if (weighted) {
      go_front = e_f * f.weight > e_b * b.weight;
    } else {
      go_front = e_f > e_b;
    }
    if (go_front) {
      i_back_hi =
          next_up(b.value.intensity.upper + next_up(b.value.transparency.upper * i_back_hi));
      i_back = i_mid;
      error = e_f;
      n = node(n).front;
    } else {
      t_front_hi = std::min(1.0, next_up(t_front_hi * f.value.transparency.upper));
      t_front = t_mid;
      error = e_b;
      n = node(n).back;
    }
  }
  if (n == 0) {
    error = nodes_[0].value.intensity.width();
  }
  s.leaf = n;
  s.error_estimate = error;
  s.front_transparency_estimate = t_front;
  s.back_intensity_estimate = i_back;
  s.front_transparency_upper = t_front_hi;
  s.back_intensity_upper = i_back_hi;
  return s;
}

void SpanTree::recompute(Node& n) {
  const Node& f = nodes_[static_cast<std::size_t>(n.front)];
  const Node& b = nodes_[static_cast<std::size_t>(n.back)];
  n.value = over_fast(f.value, b.value);
  n.open = f.open || b.open;
  n.weight = std::max(f.open ? f.weight : 0.0f, b.open ? b.weight : 0.0f);
}

void SpanTree::propagate_from(int n) {
  while (n >= 0) {
    Node& node = nodes_[static_cast<std::size_t>(n)];
    if (node.front >= 0) recompute(node);
    n = node.parent;
  }
}

std::pair<int, int> SpanTree::split(int leaf, const Part& front, const Part& back, bool propagate) {
  ECHO4D_CHECK_MSG(leaf >= 0 && leaf < size() && is_leaf(leaf), "span tree split of node " << leaf);
  const int f = size(), b = size() + 1;
  for (const Part* part : {&front, &back}) {
    Node child;
    child.value = part->value;
    child.parent = leaf;
    child.payload = part->payload;
    child.open = part->open;
    child.weight = part->weight;
    nodes_.push_back(child);
  }
  Node& parent = nodes_[static_cast<std::size_t>(leaf)];
  parent.front = f;
  parent.back = b;
  if (propagate) propagate_from(leaf);
  return {f, b};
}

void SpanTree::update(int leaf, const Composite& value, bool open, float weight) {
  ECHO4D_CHECK_MSG(leaf >= 0 && leaf < size() && is_leaf(leaf),
                   "span tree update of node " << leaf);
  Node& n = nodes_[static_cast<std::size_t>(leaf)];
  n.value = value;
  n.open = open;
  n.weight = weight;
  propagate_from(n.parent);
}

void SpanTree::recompute_all() {
  for (int n = size() - 1; n >= 0; --n) {
    Node& node = nodes_[static_cast<std::size_t>(n)];
    if (node.front >= 0) recompute(node);
  }
}

int SpanTree::depth() const {
  std::vector<int> scratch;
  return depth(scratch);
}

int SpanTree::depth(std::vector<int>& d) const {
  // Parents precede children, so one forward pass gives every node's depth.
  d.assign(nodes_.size(), 0);
  int deepest = 0;
  for (std::size_t n = 1; n < nodes_.size(); ++n) {
    d[n] = d[static_cast<std::size_t>(nodes_[n].parent)] + 1;
    deepest = std::max(deepest, d[n]);
  }
  return deepest;
}

}  // namespace echo4d::render
