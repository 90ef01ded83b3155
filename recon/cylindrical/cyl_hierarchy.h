// The view-independent hierarchy of cylindrical AEB (issue 6, method 3c): the layout of
// recon/hierarchy/hierarchy_layout.h (as in RectHierarchy) over the cells of a cylindrical grid in
// index space — i along r (nr−1 cells), j along y (ny−1 cells), k along φ (nphi cells, the last one
// wrapping to sample 0) — every node bounding σ and ε by amended intervals [min, mean, max].
//
// Soundness: the interpolant is trilinear in index space, a convex combination of its cell's
// corners, so its extremes over whole cells are at samples. A node's [min, max] covers more than
// its own cells, because a ray piece assigned to a node from rounded crossing parameters can have
// exact points just outside it:
// - the halo: the samples of the node's cells grown by one cell on each side (φ wrapping; r and y
//   clamped to the grid, as the interpolant clamps), so any point within less than one cell of
//   the node is covered;
// - the axis: near r = 0 a rounding of the position moves φ arbitrarily, so a node holding cells
//   at i = 0 also covers the samples i = 0 and 1 of every half-plane (over its halo's j range).
// The union of the children's covers is the parent's cover, so stored levels merge bottom-up as
// in RectHierarchy. The mean (an estimate only) is over the node's own cells, as in
// RectHierarchy.
//
// Memory: the deepest `implicit_levels` depths are computed from samples on demand (at most
// 4³ = 64 samples per field with the default 3, plus a per-j table for the axis); the stored
// nodes keep outward-rounded float bounds, 24 bytes a node, about 6 bytes per voxel with the
// default; the axis table adds 32 bytes per y sample.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "recon/hierarchy/hierarchy_layout.h"

namespace echo4d::recon {

class CylHierarchy {
 public:
  struct Options {
    int implicit_levels = 3;  // deepest depths computed from samples instead of stored
    bool parallel = true;     // OpenMP build; the result is identical either way
  };

  // Reads the fields `absorption` and `emission` (InputError if missing); their values are
  // validated by CylField (construct that first: the bounds assume finite samples >= 0). The
  // volume must outlive the hierarchy (it is referenced, not copied). Requires nr >= 2, ny >= 2.
  explicit CylHierarchy(const grid::CylindricalVolume& volume) : CylHierarchy(volume, Options{}) {}
  CylHierarchy(const grid::CylindricalVolume& volume, Options options);

  const grid::CylindricalGrid& grid() const { return volume_->grid(); }
  HierarchyNode root() const { return {}; }
  int max_depth() const { return layout_.max_depth(); }
  int stored_depths() const { return layout_.stored_depths(); }
  // Cells per axis: {nr − 1, ny − 1, nphi}.
  const std::array<int, 3>& cells() const { return layout_.cells(); }

  // The node's cells; along k, [lo, hi) with 0 <= lo < hi <= nphi (cell nphi−1 ends at sample 0).
  CellBox box(const HierarchyNode& node) const { return layout_.box(node); }
  // Bounds over the node's cover (halo, axis), see above.
  FieldBounds bounds(const HierarchyNode& node) const;

  // How a node divides: along `axis` (0 r, 1 y, 2 φ) at sample index `plane` into `low` (cells
  // < plane) and `high`. For a split along φ of a node spanning the whole turn, the children
  // also meet at the half-plane of sample `low`'s lo (= 0). has_high false: the high child is
  // empty (near the far faces) and the node's box is the low child's.
  using Split = HierarchySplit;
  // Requires depth < max_depth().
  Split split(const HierarchyNode& node) const { return layout_.split(node); }

  // (cos φ_k, sin φ_k) of the half-plane of sample k, 0 <= k <= nphi (the split surfaces).
  const std::pair<double, double>& phi_direction(int k) const {
    return phi_direction_[static_cast<std::size_t>(k)];
  }

  // A unique number for every node of every depth (stored or not).
  std::uint64_t node_id(const HierarchyNode& node) const { return layout_.node_id(node); }

  // Bytes held by the hierarchy (stored bounds, level tables, axis table; not the volume).
  std::size_t memory_bytes() const;

 private:
  // Per j: σ and ε extremes over the samples i = 0, 1 of every k.
  struct AxisRow {
    double sigma_min, sigma_max, emission_min, emission_max;
  };

  FieldBounds bounds_from_samples(const CellBox& box) const;
  void build(bool parallel);

  const grid::CylindricalVolume* volume_ = nullptr;
  const float* sigma_ = nullptr;
  const float* emission_ = nullptr;
  HierarchyLayout layout_;
  std::vector<StoredFieldBounds> stored_;
  std::vector<AxisRow> axis_;
  std::vector<std::pair<double, double>> phi_direction_;
};

}  // namespace echo4d::recon
