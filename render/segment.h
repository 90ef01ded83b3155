// The contract between geometry (which cuts a ray into segments, each inside one trilinear cell)
// and numerics (which integrates one segment with certified bounds). Geometry modules (recon/)
// call integrate_segment; the rules behind it live in render/rules.*.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string_view>

#include "render/amended.h"
#include "render/interval.h"

namespace echo4d::render {

// Corner values of one trilinear cell: corner (i,j,k) at index i + 2j + 4k. Inside the cell,
// at cell coordinates (u,v,w) in [0,1]^3, a value is the trilinear blend of the 8 corners.
struct CellValues {
  std::array<double, 8> sigma{};     // absorption per unit world length, >= 0
  std::array<double, 8> emission{};  // emission per unit world length, >= 0
};

enum class Rule { pcb, trapezoid, simpson, power, automatic };

// Parses "pcb|trapezoid|simpson|power|auto"; throws InputError otherwise.
Rule parse_rule(std::string_view name);
std::string_view rule_name(Rule rule);

// One segment's certified result: lower <= exact <= upper for both the intensity
// I = int eps(t) exp(-int_0^t sigma) dt and the transparency T = exp(-int sigma), including
// floating-point rounding. `met` is true when intensity.width() <= tolerance (and likewise for
// transparency); when false the bounds are still valid (the tolerance is below what double
// precision can certify for this value).
struct SegmentResult {
  Amended intensity;
  Amended transparency;
  bool met = false;
  long evaluations = 0;  // integrand / coefficient evaluations spent (a work measure)
};

// Integrates along the straight segment from -> to, given in cell coordinates [0,1]^3, whose
// length in world units is `world_length` (sigma and emission are per world unit). For the
// `echo4d integrate` contract world_length = |to - from| (cell-edge units).
// Throws InputError for NaN/inf/negative sigma or emission, points outside [0,1]^3, or a
// non-finite/negative tolerance or length.
SegmentResult integrate_segment(const CellValues& cell, const Eigen::Vector3d& from,
                                const Eigen::Vector3d& to, double world_length, Rule rule,
                                double tolerance);

// The certified optical depth ∫σ (world units) along the same segment as integrate_segment's,
// without the intensity (render::optical_depth of its restriction); same validation.
Interval segment_optical_depth(const CellValues& cell, const Eigen::Vector3d& from,
                               const Eigen::Vector3d& to, double world_length);

// The `echo4d integrate` case: world_length is the Euclidean |to - from| in cell-edge units,
// enclosed rigorously (the rounding of the distance itself is part of the bounds). Added for
// the command-line contract; same validation as integrate_segment.
SegmentResult integrate_chord(const CellValues& cell, const Eigen::Vector3d& from,
                              const Eigen::Vector3d& to, Rule rule, double tolerance);

}  // namespace echo4d::render
