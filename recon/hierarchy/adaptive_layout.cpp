#include "recon/hierarchy/adaptive_layout.h"

#include <algorithm>
#include <bit>
#include <cmath>
#include <map>

#include "render/util/error.h"

namespace echo4d::recon {
namespace {

constexpr double kFixedScale = 0x1p20;  // D in units of 2^-20 of a field's range
constexpr int kPackBits = 5;
constexpr int kPackMask = (1 << kPackBits) - 1;

// Per axis a, 2D prefix sums over the two other axes (b < c) on each sample plane p of the
// fixed-point second differences D_a and of the number of samples with D_a > 0:
// mass[a][p][u][v] = Σ_{u' < u, v' < v} D_a(p, u', v'), likewise count.
class KinkTables {
 public:
  explicit KinkTables(const grid::RectVolume& volume) : dims_(volume.dims()) {
    const std::vector<double>& sigma = volume.sigma_values();
    const std::vector<double>& emission = volume.emission_values();
    const auto range = [](const std::vector<double>& f) {
      const auto [lo, hi] = std::minmax_element(f.begin(), f.end());
      return *hi - *lo;
    };
    const double rs = range(sigma), re = range(emission);
    const double ws = rs > 0 ? kFixedScale / rs : 0, we = re > 0 ? kFixedScale / re : 0;
    for (int a = 0; a < 3; ++a) {
      const auto [b, c] = others(a);
      const std::size_t nu = static_cast<std::size_t>(dims_[b]) + 1;
      const std::size_t nv = static_cast<std::size_t>(dims_[c]) + 1;
      mass_[a].assign(static_cast<std::size_t>(dims_[a]) * nu * nv, 0);
      count_[a].assign(mass_[a].size(), 0);
      std::array<long, 3> stride{1, dims_[0], static_cast<long>(dims_[0]) * dims_[1]};
      for (int p = 1; p + 1 < dims_[a]; ++p) {  // D_a = 0 on the volume's faces along a
        std::uint64_t* mass = mass_[a].data() + static_cast<std::size_t>(p) * nu * nv;
        std::uint32_t* count = count_[a].data() + static_cast<std::size_t>(p) * nu * nv;
        for (int u = 0; u < dims_[b]; ++u)
          for (int v = 0; v < dims_[c]; ++v) {
            const long s = p * stride[a] + u * stride[b] + v * stride[c];
            const auto second = [&](const std::vector<double>& f) {
              return std::fabs(f[static_cast<std::size_t>(s + stride[a])] -
                               2 * f[static_cast<std::size_t>(s)] +
                               f[static_cast<std::size_t>(s - stride[a])]);
            };
            const double d = ws * second(sigma) + we * second(emission);
            const auto q = static_cast<std::uint64_t>(std::min(d, 0x1p40));
            const std::size_t at = (u + 1) * nv + (v + 1), left = u * nv + (v + 1),
                              down = (u + 1) * nv + v, corner = u * nv + v;
            mass[at] = q + mass[left] + mass[down] - mass[corner];
            count[at] = (q > 0) + count[left] + count[down] - count[corner];
          }
      }
    }
  }

  static std::array<int, 2> others(int a) {
    return a == 0   ? std::array<int, 2>{1, 2}
           : a == 1 ? std::array<int, 2>{0, 2}
                    : std::array<int, 2>{0, 1};
  }

  // K_a(p) over the box's samples on plane p.
  std::uint64_t mass(int a, int p, const CellBox& box) const { return sum(mass_[a], a, p, box); }
  // The share of the box's samples on plane p with D_a > 0.
  double coverage(int a, int p, const CellBox& box) const {
    const auto [b, c] = others(a);
    const double samples =
        static_cast<double>(box.hi[b] - box.lo[b] + 1) * (box.hi[c] - box.lo[c] + 1);
    return static_cast<double>(sum(count_[a], a, p, box)) / samples;
  }

 private:
  template <class T>
  T sum(const std::vector<T>& table, int a, int p, const CellBox& box) const {
    const auto [b, c] = others(a);
    const std::size_t nu = static_cast<std::size_t>(dims_[b]) + 1;
    const std::size_t nv = static_cast<std::size_t>(dims_[c]) + 1;
    const T* plane = table.data() + static_cast<std::size_t>(p) * nu * nv;
    const std::size_t u0 = static_cast<std::size_t>(box.lo[b]),
                      u1 = static_cast<std::size_t>(box.hi[b]) + 1;
    const std::size_t v0 = static_cast<std::size_t>(box.lo[c]),
                      v1 = static_cast<std::size_t>(box.hi[c]) + 1;
    return plane[u1 * nv + v1] - plane[u0 * nv + v1] - plane[u1 * nv + v0] + plane[u0 * nv + v0];
  }

  std::array<int, 3> dims_;
  std::array<std::vector<std::uint64_t>, 3> mass_;
  std::array<std::vector<std::uint32_t>, 3> count_;
};

long cells_below(const CellBox& b, int axis, int plane) {
  CellBox low = b;
  low.hi[axis] = plane;
  return low.cell_count();
}

int pack(const CellBox& leaf, const CellBox& b) {
  int packed = 0;
  for (int a = 0; a < 3; ++a) {
    packed |= (b.lo[a] - leaf.lo[a]) << (kPackBits * a);
    packed |= (b.hi[a] - leaf.lo[a]) << (kPackBits * (a + 3));
  }
  return packed;
}

// A computed node's box is in its index, lo | hi << 16 per axis.
CellBox decode(const HierarchyNode& node) {
  CellBox b;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = node.index[a] & 0xffff;
    b.hi[a] = static_cast<int>(static_cast<unsigned>(node.index[a]) >> 16);
  }
  return b;
}

int encode(int lo, int hi) {
  return static_cast<int>(static_cast<unsigned>(lo) | static_cast<unsigned>(hi) << 16);
}

// Depth of the balanced sub-tree of a box (0 for a cell). balanced_split's planes depend on
// where the box lies, not only on its extent, but not on multiples of 2^kPackBits (a stored
// leaf spans fewer cells than that, so its planes are aligned to smaller powers of two): the
// memo is keyed by the extent and the position modulo 2^kPackBits.
int balanced_depth(const CellBox& b, std::map<std::array<int, 6>, int>& memo) {
  if (b.is_cell()) return 0;
  std::array<int, 6> key{};
  for (int a = 0; a < 3; ++a) {
    key[static_cast<std::size_t>(a)] = b.hi[a] - b.lo[a];
    key[static_cast<std::size_t>(a) + 3] = b.lo[a] & kPackMask;
  }
  const auto it = memo.find(key);
  if (it != memo.end()) return it->second;
  const auto [axis, plane] = balanced_split(b);
  CellBox low = b, high = b;
  low.hi[axis] = high.lo[axis] = plane;
  const int d = 1 + std::max(balanced_depth(low, memo), balanced_depth(high, memo));
  memo[key] = d;
  return d;
}

}  // namespace

std::array<int, 2> balanced_split(const CellBox& box) {
  // The axis with the most power-of-two levels left (ties x, y, z), as the balanced layout.
  const auto levels = [&](int a) {
    return std::bit_width(static_cast<unsigned>(box.hi[a] - box.lo[a] - 1));
  };
  int axis = 0;
  for (int a = 1; a < 3; ++a)
    if (levels(a) > levels(axis)) axis = a;
  // The plane in [lo + 1, hi − 1] that is a multiple of the largest power of two (unique): keep
  // the highest bit where the ends differ and clear the ones below it.
  const auto first = static_cast<unsigned>(box.lo[axis] + 1);
  const auto last = static_cast<unsigned>(box.hi[axis] - 1);
  if (first >= last) return {axis, static_cast<int>(last)};
  const int bit = static_cast<int>(std::bit_width(first ^ last)) - 1;  // highest differing bit
  // `first` wins if it is zero from that bit down, else `last` with the bits below it cleared.
  if ((first & ((2u << bit) - 1)) == 0) return {axis, static_cast<int>(first)};
  return {axis, static_cast<int>(last & ~((1u << bit) - 1))};
}

AdaptiveLayout::AdaptiveLayout(const grid::RectVolume& volume, const Options& options) {
  const std::array<int, 3> cells = volume.cells();
  ECHO4D_CHECK_MSG(options.brick_cells >= 1 && options.brick_cells <= 15,
                   "brick_cells " << options.brick_cells);
  ECHO4D_CHECK_MSG(cells[0] <= 65535 && cells[1] <= 65535 && cells[2] <= 65535,
                   "adaptive hierarchy of more than 65535 cells along an axis");
  const KinkTables kinks(volume);
  const long brick = options.brick_cells;

  // The split of a stored node: the most distinct kink plane with both children stored, else
  // the balanced split if both its children are stored, else none (a stored leaf).
  const auto choose = [&](const CellBox& b, int depth, int& axis, int& plane, bool& kink) {
    kink = false;
    axis = -1;
    const long cells_total = b.cell_count();
    const auto stores_both = [&](int a, int p) {
      const long low = cells_below(b, a, p);
      return low > brick && cells_total - low > brick;
    };
    // Whether the data is affine along every axis line in the box (no kink on any interior
    // plane): σ and ε are then exactly multilinear there.
    const auto kink_free = [&](const CellBox& box) {
      for (int a = 0; a < 3; ++a)
        for (int p = box.lo[a] + 1; p < box.hi[a]; ++p)
          if (kinks.mass(a, p, box) > 0) return false;
      return true;
    };
    // Two passes: the distinct kink planes (top levels only), then, at any depth, an axis's
    // only kink plane (all of its kink mass on one plane: the data bends along the axis there
    // and nowhere else in the node, so both children are affine along it) if a child is then
    // kink_free.
    for (int pass = 0; pass < 2 && axis < 0; ++pass) {
      if (pass == 0 && depth >= options.max_kink_depth) continue;
      if (pass == 1 && !options.single_kinks) continue;
      double best = 0;
      for (int a = 0; a < 3; ++a) {
        const int lo = b.lo[a], hi = b.hi[a];
        if (hi - lo < 2) continue;
        std::uint64_t sum = 0;
        int kinked = 0;
        for (int p = lo + 1; p < hi; ++p) {
          const std::uint64_t k = kinks.mass(a, p, b);
          sum += k;
          kinked += k > 0;
        }
        if (pass == 1 && kinked != 1) continue;
        const double mean = static_cast<double>(sum) / (hi - lo - 1);
        const auto is_kink = [&](int p, std::uint64_t k) {
          if (k == 0 || !stores_both(a, p)) return false;
          // Distinct: K >= ratio × the mean over the axis's hi − lo − 1 interior planes.
          if (pass == 0 && (static_cast<double>(k) < options.kink_ratio * mean ||
                            static_cast<double>(k) < options.kink_share * static_cast<double>(sum)))
            return false;
          return options.min_coverage <= 0 || kinks.coverage(a, p, b) >= options.min_coverage;
        };
        std::uint64_t top = 0;
        int top_plane = -1;
        for (int p = lo + 1; p < hi; ++p) {
          const std::uint64_t k = kinks.mass(a, p, b);
          if (k > top && is_kink(p, k)) top = k, top_plane = p;
        }
        if (top_plane < 0) continue;
        // Only where a child becomes exactly multilinear (an empty margin, a ramp's last
        // cells): elsewhere (measured on the density scene) such planes peel thin slabs off
        // curved fields and cost refinements.
        if (pass == 1) {
          CellBox low = b, high = b;
          low.hi[a] = high.lo[a] = top_plane;
          if (!kink_free(low) && !kink_free(high)) continue;
        }
        const double score = options.axis_by_distinctness ? static_cast<double>(top) / mean
                                                          : static_cast<double>(top);
        if (!(score > best)) continue;
        best = score;
        axis = a;
        plane = top_plane;
        if (!options.central) continue;
        // The distinct plane nearest the middle: a tree balanced over the kinks.
        const double middle = 0.5 * (lo + hi);
        for (int p = lo + 1; p < hi; ++p) {
          if (std::fabs(p - middle) >= std::fabs(plane - middle)) continue;
          if (is_kink(p, kinks.mass(a, p, b))) plane = p;
        }
      }
      if (axis >= 0) {
        kink = true;
        return;
      }
    }
    // Balanced, else (the aligned plane would leave a child unstored) the middle of the longest
    // axis, which keeps stored leaves at most 2·brick_cells + 1 cells wide.
    const auto [a, p] = balanced_split(b);
    if (stores_both(a, p)) {
      axis = a, plane = p;
      return;
    }
    int longest = 0;
    for (int c = 1; c < 3; ++c)
      if (b.hi[c] - b.lo[c] > b.hi[longest] - b.lo[longest]) longest = c;
    const int middle = b.lo[longest] + (b.hi[longest] - b.lo[longest]) / 2;
    if (stores_both(longest, middle)) axis = longest, plane = middle;
  };

  Node root{};
  for (int a = 0; a < 3; ++a) {
    root.lo[a] = 0;
    root.hi[a] = static_cast<std::uint16_t>(cells[a]);
  }
  nodes_.push_back(root);
  depth_begin_ = {0};
  std::map<std::array<int, 6>, int> memo;
  // Breadth first: the nodes of one depth are [begin, end); their children are appended.
  for (std::size_t begin = 0, depth = 0; begin < nodes_.size(); ++depth) {
    const std::size_t end = nodes_.size();
    depth_begin_.push_back(end);
    for (std::size_t n = begin; n < end; ++n) {
      const CellBox b = stored_box(n);
      int axis = -1, plane = 0;
      bool kink = false;
      choose(b, static_cast<int>(depth), axis, plane, kink);
      if (axis < 0) {
        for (int a = 0; a < 3; ++a)
          ECHO4D_CHECK_MSG(b.hi[a] - b.lo[a] <= kPackMask, "stored leaf too wide to pack");
        max_depth_ = std::max(max_depth_, static_cast<int>(depth) + balanced_depth(b, memo));
        continue;
      }
      ECHO4D_CHECK_MSG(nodes_.size() + 2 < (std::size_t{1} << 31), "adaptive hierarchy too large");
      if (kink) ++kink_splits_;
      Node low = nodes_[n], high = nodes_[n];
      low.hi[axis] = high.lo[axis] = static_cast<std::uint16_t>(plane);
      low.low_child = high.low_child = 0;  // stored leaves until split in turn
      nodes_[n].low_child = static_cast<std::uint32_t>(nodes_.size());
      nodes_[n].axis = static_cast<std::uint8_t>(axis);
      nodes_[n].plane = static_cast<std::uint16_t>(plane);
      nodes_.push_back(low);
      nodes_.push_back(high);
    }
    begin = end;
  }
  stored_depths_ = static_cast<int>(depth_begin_.size()) - 1;
  ECHO4D_CHECK_MSG(
      nodes_.size() + static_cast<std::size_t>(stored_depths_) < (std::size_t{1} << 31),
      "adaptive hierarchy too large");
  nodes_.shrink_to_fit();
}

CellBox AdaptiveLayout::stored_box(std::size_t slot) const {
  const Node& n = nodes_[slot];
  CellBox b;
  for (int a = 0; a < 3; ++a) {
    b.lo[a] = n.lo[a];
    b.hi[a] = n.hi[a];
  }
  return b;
}

CellBox AdaptiveLayout::box(const HierarchyNode& node) const {
  return is_stored(node) ? stored_box(static_cast<std::size_t>(node.index[0])) : decode(node);
}

HierarchySplit AdaptiveLayout::implicit_split(int leaf_depth, const CellBox& b) const {
  ECHO4D_CHECK_MSG(!b.is_cell(), "split of a single cell");
  const auto [axis, plane] = balanced_split(b);
  HierarchySplit s;
  s.axis = axis;
  s.plane = plane;
  s.low.depth = s.high.depth = leaf_depth;
  for (int a = 0; a < 3; ++a) s.low.index[a] = s.high.index[a] = encode(b.lo[a], b.hi[a]);
  s.low.index[axis] = encode(b.lo[axis], plane);
  s.high.index[axis] = encode(plane, b.hi[axis]);
  return s;
}

HierarchySplit AdaptiveLayout::split(const HierarchyNode& node) const {
  if (!is_stored(node)) return implicit_split(node.depth, decode(node));
  const auto slot = static_cast<std::size_t>(node.index[0]);
  const Node& n = nodes_[slot];
  if (n.low_child == 0)
    return implicit_split(stored_depths_ + static_cast<int>(slot), stored_box(slot));
  HierarchySplit s;
  s.axis = n.axis;
  s.plane = n.plane;
  s.low = {node.depth + 1, {static_cast<int>(n.low_child), 0, 0}};
  s.high = {node.depth + 1, {static_cast<int>(n.low_child + 1), 0, 0}};
  return s;
}

std::uint64_t AdaptiveLayout::node_id(const HierarchyNode& node) const {
  const std::size_t slot = storage_index(node);
  if (is_stored(node)) return slot;
  return nodes_.size() + (static_cast<std::uint64_t>(slot) << 30) +
         static_cast<std::uint64_t>(pack(stored_box(slot), decode(node)));
}

void AdaptiveLayout::build_bottom_up(bool parallel, const StoredVisitor& visit) const {
  for (int d = stored_depths() - 1; d >= 0; --d) {
    const auto begin = static_cast<long>(depth_begin_[static_cast<std::size_t>(d)]);
    const auto end = static_cast<long>(depth_begin_[static_cast<std::size_t>(d) + 1]);
#pragma omp parallel for schedule(dynamic, 64) if (parallel && end - begin > 256)
    for (long n = begin; n < end; ++n) {
      const auto slot = static_cast<std::size_t>(n);
      visit(HierarchyNode{d, {static_cast<int>(n), 0, 0}}, slot, is_stored_leaf(slot));
    }
  }
}

std::size_t AdaptiveLayout::memory_bytes() const {
  return nodes_.capacity() * sizeof(Node) + depth_begin_.capacity() * sizeof(std::size_t);
}

}  // namespace echo4d::recon
