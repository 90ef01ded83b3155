#include "recon/hierarchy/hierarchy_layout.h"

#include <algorithm>

#include "render/image.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

int ceil_log2(int n) {
  int l = 0;
  while ((1L << l) < n) ++l;
  return l;
}

}  // namespace

HierarchyLayout::HierarchyLayout(const std::array<int, 3>& cells, int implicit_levels)
    : cells_(cells) {
  ECHO4D_CHECK_MSG(cells_[0] >= 1 && cells_[1] >= 1 && cells_[2] >= 1,
                   "hierarchy of a volume without cells");
  ECHO4D_CHECK_MSG(implicit_levels >= 0, "implicit_levels " << implicit_levels);
  for (int a = 0; a < 3; ++a) axis_levels_[a] = ceil_log2(cells_[a]);

  // The split schedule: one axis per depth, the one with the most levels left (ties 0, 1, 2).
  Level level;
  std::uint64_t id = 0;
  while (true) {
    for (int a = 0; a < 3; ++a) {
      const int size = 1 << (axis_levels_[a] - level.axis_level[a]);
      level.count[a] = (cells_[a] + size - 1) / size;
    }
    level.id_offset = id;
    id += static_cast<std::uint64_t>(level.count[0]) * static_cast<std::uint64_t>(level.count[1]) *
          static_cast<std::uint64_t>(level.count[2]);
    int axis = -1, left = 0;
    for (int a = 0; a < 3; ++a) {
      const int r = axis_levels_[a] - level.axis_level[a];
      if (r > left) left = r, axis = a;
    }
    level.split_axis = axis;
    levels_.push_back(level);
    if (axis < 0) break;
    ++level.axis_level[axis];
  }
  stored_depths_ = std::max(1, static_cast<int>(levels_.size()) - implicit_levels);
  std::size_t offset = 0;
  for (int d = 0; d < stored_depths_; ++d) {
    levels_[static_cast<std::size_t>(d)].storage_offset = offset;
    offset += node_count(d);
  }
}

std::size_t HierarchyLayout::node_count(int depth) const {
  const Level& l = levels_[static_cast<std::size_t>(depth)];
  return static_cast<std::size_t>(l.count[0]) * static_cast<std::size_t>(l.count[1]) *
         static_cast<std::size_t>(l.count[2]);
}

CellBox HierarchyLayout::box(const HierarchyNode& node) const {
  const Level& level = levels_[static_cast<std::size_t>(node.depth)];
  CellBox b;
  for (int a = 0; a < 3; ++a) {
    const int size = 1 << (axis_levels_[a] - level.axis_level[a]);
    b.lo[a] = node.index[a] * size;
    b.hi[a] = std::min(cells_[a], b.lo[a] + size);
  }
  return b;
}

HierarchySplit HierarchyLayout::split(const HierarchyNode& node) const {
  ECHO4D_CHECK_MSG(node.depth >= 0 && node.depth < max_depth(), "split at depth " << node.depth);
  const Level& level = levels_[static_cast<std::size_t>(node.depth)];
  HierarchySplit s;
  s.axis = level.split_axis;
  const int child_size = 1 << (axis_levels_[s.axis] - level.axis_level[s.axis] - 1);
  s.low.depth = s.high.depth = node.depth + 1;
  s.low.index = s.high.index = node.index;
  s.low.index[s.axis] = 2 * node.index[s.axis];
  s.high.index[s.axis] = 2 * node.index[s.axis] + 1;
  s.plane = s.high.index[s.axis] * child_size;
  s.has_high = s.plane < cells_[s.axis];
  return s;
}

std::uint64_t HierarchyLayout::node_id(const HierarchyNode& node) const {
  const Level& level = levels_[static_cast<std::size_t>(node.depth)];
  return level.id_offset + level_index(level, node.index);
}

HierarchyNode HierarchyLayout::stored_ancestor(const HierarchyNode& node) const {
  if (node.depth < stored_depths_) return node;
  // Per axis, drop the splits made below the deepest stored depth.
  HierarchyNode up;
  up.depth = stored_depths_ - 1;
  const Level& own = levels_[static_cast<std::size_t>(node.depth)];
  const Level& stored = levels_[static_cast<std::size_t>(up.depth)];
  for (int a = 0; a < 3; ++a)
    up.index[a] = node.index[a] >> (own.axis_level[a] - stored.axis_level[a]);
  return up;
}

void HierarchyLayout::build_bottom_up(bool parallel, const StoredVisitor& visit) const {
  for (int d = stored_depths_ - 1; d >= 0; --d) {
    const Level& level = levels_[static_cast<std::size_t>(d)];
    const long count = static_cast<long>(level.count[0]) * level.count[1] * level.count[2];
    const bool deepest = d == stored_depths_ - 1;
#pragma omp parallel for schedule(static) if (parallel && count > 256)
    for (long n = 0; n < count; ++n) {
      HierarchyNode node;
      node.depth = d;
      node.index = {static_cast<int>(n % level.count[0]),
                    static_cast<int>((n / level.count[0]) % level.count[1]),
                    static_cast<int>(n / (static_cast<long>(level.count[0]) * level.count[1]))};
      visit(node, level.storage_offset + static_cast<std::size_t>(n), deepest);
    }
  }
}

std::size_t HierarchyLayout::memory_bytes() const {
  return levels_.capacity() * sizeof(Level);
}

StoredFieldBounds StoredFieldBounds::quantise(const FieldBounds& f) {
  StoredFieldBounds s;
  s.sigma_min = render::float_down(f.sigma.lower);
  s.sigma_max = render::float_up(f.sigma.upper);
  s.sigma_mean = std::clamp(static_cast<float>(f.sigma.mean), s.sigma_min, s.sigma_max);
  s.emission_min = render::float_down(f.emission.lower);
  s.emission_max = render::float_up(f.emission.upper);
  s.emission_mean = std::clamp(static_cast<float>(f.emission.mean), s.emission_min, s.emission_max);
  return s;
}

void build_stored_bounds(const HierarchyLayout& layout, bool parallel,
                         std::vector<StoredFieldBounds>& stored,
                         const std::function<FieldBounds(const CellBox&)>& from_samples,
                         const std::function<void(const HierarchyNode&, std::size_t)>& also) {
  ECHO4D_CHECK(stored.size() == layout.stored_count());
  const auto from_children = [&](const HierarchyNode& node) {
    const HierarchySplit s = layout.split(node);
    FieldBounds f = stored[layout.storage_index(s.low)].load();
    if (s.has_high) {
      const FieldBounds h = stored[layout.storage_index(s.high)].load();
      const double wl = static_cast<double>(layout.box(s.low).cell_count());
      const double wh = static_cast<double>(layout.box(s.high).cell_count());
      const auto merge = [&](render::ConstantRange& a, const render::ConstantRange& c) {
        a.lower = std::min(a.lower, c.lower);
        a.upper = std::max(a.upper, c.upper);
        a.mean = std::clamp((wl * a.mean + wh * c.mean) / (wl + wh), a.lower, a.upper);
      };
      merge(f.sigma, h.sigma);
      merge(f.emission, h.emission);
    }
    return f;
  };
  layout.build_bottom_up(parallel, [&](const HierarchyNode& node, std::size_t slot, bool deepest) {
    stored[slot] =
        StoredFieldBounds::quantise(deepest ? from_samples(layout.box(node)) : from_children(node));
    if (also) also(node, slot);
  });
}

}  // namespace echo4d::recon
