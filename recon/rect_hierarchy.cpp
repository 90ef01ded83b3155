#include "recon/rect_hierarchy.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/float_bits.h"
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

RectHierarchy::RectHierarchy(const grid::RectVolume& volume, Options options)
    : volume_(&volume), cells_(volume.cells()) {
  ECHO4D_CHECK_MSG(cells_[0] >= 1 && cells_[1] >= 1 && cells_[2] >= 1,
                   "hierarchy of a volume without cells");
  ECHO4D_CHECK_MSG(options.implicit_levels >= 0, "implicit_levels " << options.implicit_levels);
  for (int a = 0; a < 3; ++a) axis_levels_[a] = ceil_log2(cells_[a]);

  // The split schedule: one axis per depth, the one with the most levels left (ties x, y, z).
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
  stored_depths_ = std::max(1, static_cast<int>(levels_.size()) - options.implicit_levels);
  std::size_t offset = 0;
  for (int d = 0; d < stored_depths_; ++d) {
    Level& l = levels_[static_cast<std::size_t>(d)];
    l.storage_offset = offset;
    offset += static_cast<std::size_t>(l.count[0]) * static_cast<std::size_t>(l.count[1]) *
              static_cast<std::size_t>(l.count[2]);
  }
  stored_.resize(offset);
  if (options.first_order) linear_.resize(offset);
  build(options.parallel);
}

CellBox RectHierarchy::box(const HierarchyNode& node) const {
  const Level& level = levels_[static_cast<std::size_t>(node.depth)];
  CellBox b;
  for (int a = 0; a < 3; ++a) {
    const int size = 1 << (axis_levels_[a] - level.axis_level[a]);
    b.lo[a] = node.index[a] * size;
    b.hi[a] = std::min(cells_[a], b.lo[a] + size);
  }
  return b;
}

RectHierarchy::Split RectHierarchy::split(const HierarchyNode& node) const {
  ECHO4D_CHECK_MSG(node.depth >= 0 && node.depth < max_depth(), "split at depth " << node.depth);
  const Level& level = levels_[static_cast<std::size_t>(node.depth)];
  Split s;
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

std::uint64_t RectHierarchy::node_id(const HierarchyNode& node) const {
  const Level& level = levels_[static_cast<std::size_t>(node.depth)];
  return level.id_offset + level_index(level, node.index);
}

std::size_t RectHierarchy::memory_bytes() const {
  return stored_.capacity() * sizeof(StoredBounds) + linear_.capacity() * sizeof(StoredLinear) +
         levels_.capacity() * sizeof(Level) + sizeof(*this);
}

FieldBounds RectHierarchy::bounds(const HierarchyNode& node) const {
  if (node.depth < stored_depths_) {
    const Level& level = levels_[static_cast<std::size_t>(node.depth)];
    const StoredBounds& s = stored_[level.storage_offset + level_index(level, node.index)];
    return {{s.sigma_min, s.sigma_mean, s.sigma_max},
            {s.emission_min, s.emission_mean, s.emission_max}};
  }
  return bounds_from_samples(box(node));
}

LinearBound RectHierarchy::linear_sigma(const HierarchyNode& node) const {
  LinearBound out;
  if (linear_.empty()) return out;
  HierarchyNode stored = node;
  if (node.depth >= stored_depths_) {
    // The deepest stored ancestor: per axis, drop the splits made below it.
    stored.depth = stored_depths_ - 1;
    const Level& own = levels_[static_cast<std::size_t>(node.depth)];
    const Level& up = levels_[static_cast<std::size_t>(stored.depth)];
    for (int a = 0; a < 3; ++a)
      stored.index[a] = node.index[a] >> (own.axis_level[a] - up.axis_level[a]);
  }
  const Level& level = levels_[static_cast<std::size_t>(stored.depth)];
  const StoredLinear& l = linear_[level.storage_offset + level_index(level, stored.index)];
  const CellBox b = box(stored);
  out.valid = true;
  out.value = l.value;
  out.deviation = l.deviation;
  for (int a = 0; a < 3; ++a) {
    out.centre[a] = 0.5 * (b.lo[a] + b.hi[a]);  // exact: half-integers
    out.gradient[a] = l.gradient[a];
  }
  return out;
}

RectHierarchy::StoredLinear RectHierarchy::linear_from_samples(const CellBox& b) const {
  const grid::RectVolume& v = *volume_;
  const std::vector<double>& sigma = v.sigma_values();
  std::array<double, 3> c{}, n{};
  for (int a = 0; a < 3; ++a) {
    c[a] = 0.5 * (b.lo[a] + b.hi[a]);
    n[a] = b.hi[a] - b.lo[a] + 1;  // samples along the axis, >= 2
  }
  // Least squares on a full tensor grid of samples decouples: the value at the centre is the
  // mean and each gradient component is Σ(x − c)·s / Σ(x − c)² (the fit only needs to be good;
  // the deviation below is what is certified).
  double sum = 0, sx = 0, sy = 0, sz = 0;
  for (int k = b.lo[2]; k <= b.hi[2]; ++k)
    for (int j = b.lo[1]; j <= b.hi[1]; ++j)
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double s = sigma[v.index(i, j, k)];
        sum += s;
        sx += (i - c[0]) * s;
        sy += (j - c[1]) * s;
        sz += (k - c[2]) * s;
      }
  const auto second_moment = [&](int a) { return n[a] * (n[a] * n[a] - 1) / 12; };
  const double count = n[0] * n[1] * n[2];
  StoredLinear l;
  l.value = static_cast<float>(sum / count);
  l.gradient[0] = static_cast<float>(sx / (second_moment(0) * n[1] * n[2]));
  l.gradient[1] = static_cast<float>(sy / (second_moment(1) * n[0] * n[2]));
  l.gradient[2] = static_cast<float>(sz / (second_moment(2) * n[0] * n[1]));
  // The deviation of the float model, evaluated in double: (x − c) is exact (half-integers) and
  // each float × (x − c) product is exact (24 + 29 bits for axes below 2^28 cells), the three
  // additions and the
  // subtraction round by at most 2^-53 of the magnitudes involved each; 2^-48 of their sum
  // covers all of them with room.
  double deviation = 0;
  for (int k = b.lo[2]; k <= b.hi[2]; ++k)
    for (int j = b.lo[1]; j <= b.hi[1]; ++j)
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double s = sigma[v.index(i, j, k)];
        const double gx = l.gradient[0] * (i - c[0]), gy = l.gradient[1] * (j - c[1]),
                     gz = l.gradient[2] * (k - c[2]);
        const double model = static_cast<double>(l.value) + gx + gy + gz;
        const double slack = 0x1p-48 * (std::fabs(l.value) + std::fabs(gx) + std::fabs(gy) +
                                        std::fabs(gz) + std::fabs(s));
        deviation = std::max(deviation, std::fabs(s - model) + slack);
      }
  l.deviation = render::float_up(render::next_up(deviation));
  return l;
}

FieldBounds RectHierarchy::bounds_from_samples(const CellBox& b) const {
  const grid::RectVolume& v = *volume_;
  constexpr double inf = std::numeric_limits<double>::infinity();
  double s_min = inf, s_max = 0, e_min = inf, e_max = 0, s_sum = 0, e_sum = 0;
  // Sample weight = number of the box's cells sharing it, per axis 1 at the ends, 2 inside
  // (1 per end of a one-cell-wide axis): Σ w·v / (8·cells) is the mean over cells of the
  // cells' corner means.
  for (int k = b.lo[2]; k <= b.hi[2]; ++k) {
    const int wk = (k > b.lo[2]) + (k < b.hi[2]);
    for (int j = b.lo[1]; j <= b.hi[1]; ++j) {
      const int wjk = wk * ((j > b.lo[1]) + (j < b.hi[1]));
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double w = wjk * ((i > b.lo[0]) + (i < b.hi[0]));
        const std::size_t n = v.index(i, j, k);
        const double s = v.sigma_values()[n], e = v.emission_values()[n];
        s_min = std::min(s_min, s);
        s_max = std::max(s_max, s);
        e_min = std::min(e_min, e);
        e_max = std::max(e_max, e);
        s_sum += w * s;
        e_sum += w * e;
      }
    }
  }
  const double norm = 1.0 / (8.0 * static_cast<double>(b.cell_count()));
  return {{s_min, std::clamp(s_sum * norm, s_min, s_max), s_max},
          {e_min, std::clamp(e_sum * norm, e_min, e_max), e_max}};
}

void RectHierarchy::build(bool parallel) {
  const auto quantise = [](const FieldBounds& f) {
    StoredBounds s;
    s.sigma_min = render::float_down(f.sigma.lower);
    s.sigma_max = render::float_up(f.sigma.upper);
    s.sigma_mean = std::clamp(static_cast<float>(f.sigma.mean), s.sigma_min, s.sigma_max);
    s.emission_min = render::float_down(f.emission.lower);
    s.emission_max = render::float_up(f.emission.upper);
    s.emission_mean =
        std::clamp(static_cast<float>(f.emission.mean), s.emission_min, s.emission_max);
    return s;
  };
  for (int d = stored_depths_ - 1; d >= 0; --d) {
    const Level& level = levels_[static_cast<std::size_t>(d)];
    const long count = static_cast<long>(level.count[0]) * level.count[1] * level.count[2];
    const bool from_samples = d == stored_depths_ - 1;
#pragma omp parallel for schedule(static) if (parallel && count > 256)
    for (long n = 0; n < count; ++n) {
      HierarchyNode node;
      node.depth = d;
      node.index = {static_cast<int>(n % level.count[0]),
                    static_cast<int>((n / level.count[0]) % level.count[1]),
                    static_cast<int>(n / (static_cast<long>(level.count[0]) * level.count[1]))};
      FieldBounds f;
      if (from_samples) {
        f = bounds_from_samples(box(node));
      } else {
        // From the stored children: their float bounds are already outward, so min of mins
        // and max of maxes stay conservative; the mean is weighted by cell counts.
        const Split s = split(node);
        f = bounds(s.low);
        if (s.has_high) {
          const FieldBounds h = bounds(s.high);
          const double wl = static_cast<double>(box(s.low).cell_count());
          const double wh = static_cast<double>(box(s.high).cell_count());
          const auto merge = [&](render::ConstantRange& a, const render::ConstantRange& b) {
            a.lower = std::min(a.lower, b.lower);
            a.upper = std::max(a.upper, b.upper);
            a.mean = std::clamp((wl * a.mean + wh * b.mean) / (wl + wh), a.lower, a.upper);
          };
          merge(f.sigma, h.sigma);
          merge(f.emission, h.emission);
        }
      }
      stored_[level.storage_offset + static_cast<std::size_t>(n)] = quantise(f);
      if (!linear_.empty())
        linear_[level.storage_offset + static_cast<std::size_t>(n)] =
            linear_from_samples(box(node));
    }
  }
}

}  // namespace echo4d::recon
