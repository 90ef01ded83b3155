// The view-independent hierarchy of adaptive error bracketing (method notes §5, thesis §5.2.5):
// an axis-aligned binary space partition of a RectVolume's cells whose every node bounds σ and ε
// over its box by amended intervals [min, mean, max].
//
// Bounds are conservative for the trilinear interpolant: inside a cell it is a convex
// combination of the cell's 8 corners, so its minimum and maximum over any box of whole cells are
// attained at samples, and min/max over the node's samples bound every value it takes. The mean
// is the average over the node's cells of the cells' corner means (an estimate only).
//
// Layout: the implicit k-d layout of recon/hierarchy/hierarchy_layout.h over the volume's cells
// (ties x, y, z), shared with CylHierarchy; or, with Options::adaptive_planes, the data-adaptive
// k-d layout of recon/hierarchy/adaptive_layout.h (split planes at the data's kinks, nodes of at
// most 8 cells not stored, their balanced sub-trees computed on demand; every stored node keeps the
// same bounds, model and ratios as below, plus 20 bytes of box and split: about 9 bytes per voxel
// on the AEB benchmark scenes, since stored nodes have more than 8 cells). HierarchyNode is opaque:
// pass back what root() and split() hand out; is_stored() and box() say what a node is in either
// layout.
//
// Memory: the deepest `implicit_levels` depths (bricks of up to 2^implicit_levels cells and
// below, down to single cells) are not stored: their bounds are computed from the volume's
// samples when asked (at most 27 samples per field with the default 3). The stored nodes keep
// float bounds rounded outward (min down, max up), 24 bytes a node; with the default this is
// about 6 bytes per voxel (the thesis's tree: 2N−1 nodes of 36 bytes, 72 bytes per voxel).
//
// First-order bounds of σ (beyond the thesis; Options::first_order): every stored node also
// keeps an affine model a(p) = value + gradient·(p − centre) of σ over its box, fitted to its
// samples by least squares, and a certified deviation bound ρ with |σ(p) − a(p)| <= ρ at every
// point p of the box. Why the samples suffice: trilinear interpolation reproduces affine
// functions, so inside a cell σ − a is the trilinear interpolant of the corner values of σ − a, a
// convex combination of them; its extremes over the box are at samples. With it, ∫σ along a
// straight segment of length L in the box is L·a(midpoint) ± L·ρ, so a large node of a smooth
// (nearly linear) field bounds the segment's transparency tightly, where [σmin, σmax] cannot.
// Five more floats per stored node (44 bytes a node, about 11 bytes per voxel); nodes below the
// stored depths use their deepest stored ancestor's model, valid in every sub-box (or, asked
// with their box, fit their own from their samples).
//
// Multilinear bounds of σ (beyond the thesis; Options::multilinear, adaptive layout only): every
// stored node also keeps the trilinear interpolant m over its whole box of 8 corner values,
// fitted to its samples by least squares, and a certified deviation |σ − m| <= ρ in the box
// (m restricted to a cell is trilinear, so σ − m is the cell's trilinear interpolant of the
// sample differences and its extremes are at samples). A field bilinear across a box (the
// cloud's soft faces: a linear density times a ramp) is fitted exactly, where no affine model
// fits. 36 bytes a stored node (about 4.6 bytes per voxel on the AEB scenes); AEB's
// transparency walk integrates it exactly along a chord (a cubic).
//
// Emission ratio bounds (beyond the thesis; Options::emission_ratio, RatioBound): every stored
// node also keeps float bounds of ε/σ over its samples, which bound ε between multiples of σ at
// every point of its box; two more floats (52 bytes a node, about 13 bytes per voxel).
// Building them reads every sample twice per stored depth (fit, then deviation): O(N · depth),
// about 7× the zero-order build (tens to hundreds of ms for the scenes of docs/results/aeb.md).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "recon/grid/rect_volume.h"
#include "recon/hierarchy/adaptive_layout.h"
#include "recon/hierarchy/hierarchy_layout.h"  // FieldBounds, CellBox, HierarchyNode
#include "recon/hierarchy/kd_layout.h"

namespace echo4d::recon {

// |σ(p) − (value + gradient·(p − centre))| <= deviation for every point p (grid coordinates:
// sample (i, j, k) at (i, j, k)) of the node's box, including the rounding of the stored floats.
struct LinearBound {
  bool valid = false;  // false: no model (Options::first_order off)
  std::array<double, 3> centre{0, 0, 0};
  double value = 0;
  std::array<double, 3> gradient{0, 0, 0};
  double deviation = 0;
};

// Emission-to-absorption ratio bounds (beyond the thesis): lower·σ(p) <= ε(p) <= upper·σ(p) at
// every point p of the node's box. Why the samples suffice: upper·σ − ε is the trilinear
// interpolant of its sample values, a convex combination of them inside each cell, so it is
// >= 0 everywhere when it is at every sample (likewise ε − lower·σ). A sample with σ = ε = 0
// constrains nothing; one with ε > 0 = σ leaves no finite upper (upper = inf). With them the
// intensity of any piece of path in the box obeys lower·(1 − T) <= I <= upper·(1 − T), since
// ∫σ e^{−τ} = 1 − T (albedo-type bound: the intensity of a node of any length stays below
// `upper`, where PCB's grows with the length when σ can be 0).
// |σ(p) − m(p)| <= deviation at every point p of `box` (grid coordinates), m the trilinear
// interpolant over the whole box of `corner` (box corner i + 2j + 4k takes x from hi if i, y from
// hi if j, z from hi if k), including the rounding of the stored floats.
struct MultilinearBound {
  bool valid = false;  // false: no model (not stored for this node, or Options::multilinear off)
  CellBox box;
  std::array<double, 8> corner{};
  double deviation = 0;
};

struct RatioBound {
  double lower = 0;
  double upper = std::numeric_limits<double>::infinity();
};

class RectHierarchy {
 public:
  struct Options {
    int implicit_levels = 3;     // deepest depths computed from samples instead of stored
    bool parallel = true;        // OpenMP build; the result is identical either way
    bool first_order = true;     // also store affine models of σ (LinearBound)
    bool emission_ratio = true;  // also store ε/σ ratio bounds (RatioBound), 8 bytes a node
    // With adaptive_planes and first_order: also store multilinear models of σ
    // (MultilinearBound), 36 bytes a
    // stored node (the balanced layout stores twice the nodes, which would pass 16 bytes a
    // voxel).
    bool multilinear = true;
    // The data-adaptive layout (recon/hierarchy/adaptive_layout.h) instead of the balanced one;
    // implicit_levels is then unused (nodes of at most 8 cells are computed). Worth it where a
    // hierarchy serves many renders (views, progressive passes): on the AEB benchmark scenes AEB
    // takes 0.6× the balanced tree's time on the cloud and the same on bone and density, but
    // the build (with the multilinear models) is ~3× slower, which outweighs the gain for one
    // render per volume (echo4d demo: resample-aeb 0.25 → 0.8 s a phase), hence not the default.
    bool adaptive_planes = false;
    AdaptiveLayout::Options adaptive;  // the adaptive layout's knobs
  };

  // Builds the stored levels (bottom-up, OpenMP over nodes). The volume must outlive the
  // hierarchy (it is referenced, not copied).
  explicit RectHierarchy(const grid::RectVolume& volume) : RectHierarchy(volume, Options{}) {}
  RectHierarchy(const grid::RectVolume& volume, Options options);

  const grid::RectVolume& volume() const { return *volume_; }
  HierarchyNode root() const { return {}; }
  // Depth of the single cells (the deepest level); adaptive: the tree's height (cells lie at
  // many depths).
  int max_depth() const { return layout_.max_depth(); }
  // Depths 0 .. stored_depths()−1 are the stored nodes' (adaptive: computed nodes are numbered
  // from stored_depths() on, recon/hierarchy/adaptive_layout.h), so depth < stored_depths() is
  // is_stored() in both layouts.
  int stored_depths() const { return layout_.stored_depths(); }
  bool adaptive() const { return layout_.adaptive(); }
  // The adaptive layout (empty unless adaptive()), e.g. for its statistics.
  const AdaptiveLayout& adaptive_layout() const { return layout_.adaptive_layout(); }
  // Whether the node's bounds (and models) are stored, not computed from samples.
  bool is_stored(const HierarchyNode& node) const { return layout_.is_stored(node); }

  CellBox box(const HierarchyNode& node) const { return layout_.box(node); }
  FieldBounds bounds(const HierarchyNode& node) const;
  // The same, given the node's box (== box(node)) when the caller already has it (AEB's descent
  // carries boxes down, so nodes below the stored depths need not recompute theirs).
  FieldBounds bounds(const HierarchyNode& node, const CellBox& node_box) const {
    if (is_stored(node)) return stored_[stored_slot(node)].load();
    return bounds_from_samples(node_box, nullptr);
  }
  // The emission ratio bounds valid over the node's box (its own if stored, else its deepest
  // stored ancestor's); the trivial [0, inf] when built without Options::emission_ratio or
  // when no sample of the box has σ > 0.
  RatioBound emission_ratio(const HierarchyNode& node) const;
  // The first-order bound of σ valid over the node's box (its own if stored, else its deepest
  // stored ancestor's); invalid when built without first_order.
  LinearBound linear_sigma(const HierarchyNode& node) const;
  // The same, but a node below the stored depths gets its own model, fitted to its samples on
  // demand (at most 27 for the default 3 implicit levels; two passes): much tighter where σ
  // bends inside the stored ancestor (a kink) but is nearly affine over the small node.
  // `node_box` must be box(node).
  LinearBound linear_sigma(const HierarchyNode& node, const CellBox& node_box) const;
  // The multilinear bound of σ of a stored node (invalid for computed nodes, or when none are
  // stored).
  MultilinearBound multilinear_sigma(const HierarchyNode& node) const;

  // How a node divides: along `axis` at grid plane `plane` (a sample index) into the child below
  // (`low`, cells < plane) and above (`high`). Near the volume's far faces one child can be
  // empty (has_high false): the node's box is then the low child's.
  using Split = HierarchySplit;
  // Requires a node of more than one cell. Adaptive: has_high is always true.
  Split split(const HierarchyNode& node) const { return layout_.split(node); }

  // A unique number for every node of every depth (stored or not), e.g. for sets of nodes.
  std::uint64_t node_id(const HierarchyNode& node) const { return layout_.node_id(node); }

  // Bytes held by the hierarchy (stored bounds and level tables; not the volume).
  std::size_t memory_bytes() const;

 private:
  struct StoredLinear {
    float value;
    float gradient[3];
    float deviation;  // rounded up, covers the float model's evaluation
  };

  // Float ratio bounds, rounded outward; lower = inf, upper = 0 when no sample constrains them.
  struct StoredRatio {
    float lower, upper;
  };

  // `ratio` (if non-null) gets the box's ratio bounds in the same pass.
  FieldBounds bounds_from_samples(const CellBox& box, StoredRatio* ratio) const;
  StoredLinear linear_from_samples(const CellBox& box) const;
  struct StoredMultilinear {
    float corner[8];
    float deviation;  // rounded up, covers the float model's evaluation
  };
  StoredMultilinear multilinear_from_samples(const CellBox& box) const;
  void build(bool parallel);
  void build_adaptive(bool parallel);
  // The slot of a stored node (requires is_stored(node)).
  std::size_t stored_slot(const HierarchyNode& node) const { return layout_.storage_index(node); }

  const grid::RectVolume* volume_ = nullptr;
  KdLayout layout_;  // balanced, or adaptive with Options::adaptive_planes
  std::vector<StoredFieldBounds> stored_;
  // A stored node's σ model and ratio bounds side by side: AEB reads both for the same node
  // (its stored ancestor), so one cache line serves both (separate arrays cost AEB ~5% on
  // bone and density). Parallel to stored_; empty when neither option is on.
  struct StoredExtra {
    StoredLinear linear;
    StoredRatio ratio;
  };
  std::vector<StoredExtra> extra_;
  std::vector<StoredMultilinear> multilinear_;  // parallel to stored_ (adaptive, if on)
  bool has_linear_ = false;
  bool has_ratio_ = false;
};

}  // namespace echo4d::recon
