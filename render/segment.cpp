#include "render/segment.h"

#include <cmath>
#include <cstring>
#include <limits>
#include <string>

#include "render/rules.h"
#include "render/trilinear_line.h"
#include "render/util/error.h"

namespace echo4d::render {

namespace {

std::string number_text(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

void validate_field(const std::array<double, 8>& values, const char* name) {
  for (int i = 0; i < 8; ++i) {
    const double v = values[i];
    if (std::isnan(v) || std::isinf(v))
      throw InputError(std::string(name) + "[" + std::to_string(i) + "] is " + number_text(v) +
                       ": corner values must be finite");
    if (v < 0)
      throw InputError(std::string(name) + "[" + std::to_string(i) + "] = " + number_text(v) +
                       " is negative: absorption and emission must be >= 0");
  }
}

void validate_point(const Eigen::Vector3d& p, const char* name) {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(p[i]))
      throw InputError(std::string(name) + "[" + std::to_string(i) + "] is " + number_text(p[i]) +
                       ": coordinates must be finite");
    if (p[i] < 0 || p[i] > 1)
      throw InputError(std::string(name) + "[" + std::to_string(i) + "] = " + number_text(p[i]) +
                       " is outside the cell: cell coordinates must lie in [0, 1]");
  }
}

// One branch-free pass for the common all-valid case (the per-value checks below build messages
// and cost as much as a low-precision integral): v ∈ [0, DBL_MAX] is false for NaN, ±∞ and
// negatives alike.
bool all_valid(const CellValues& cell, const Eigen::Vector3d& from, const Eigen::Vector3d& to,
               double tolerance) {
  using Pair = double __attribute__((vector_size(16)));
  using Mask = long long __attribute__((vector_size(16)));
  constexpr double kMax = std::numeric_limits<double>::max();
  // Two values per comparison (lane masks are all ones where true), no branches.
  Mask ok = {-1, -1};
  for (int i = 0; i < 8; i += 2) {
    Pair s, e;
    std::memcpy(&s, &cell.sigma[i], sizeof s);
    std::memcpy(&e, &cell.emission[i], sizeof e);
    ok &= (s >= 0) & (s <= kMax) & (e >= 0) & (e <= kMax);
  }
  const Pair p = {from[0], from[1]}, q = {from[2], to[0]}, r = {to[1], to[2]};
  ok &= (p >= 0) & (p <= 1) & (q >= 0) & (q <= 1) & (r >= 0) & (r <= 1);
  return (ok[0] & ok[1]) != 0 && tolerance >= 0 && tolerance <= kMax;
}

void validate(const CellValues& cell, const Eigen::Vector3d& from, const Eigen::Vector3d& to,
              double tolerance) {
  if (all_valid(cell, from, to, tolerance)) return;
  validate_field(cell.sigma, "sigma");
  validate_field(cell.emission, "emission");
  validate_point(from, "from");
  validate_point(to, "to");
  if (!std::isfinite(tolerance) || tolerance < 0)
    throw InputError("tolerance " + number_text(tolerance) + " must be finite and >= 0");
}

// A segment of length exactly zero: I = 0 and T = 1 exactly.
SegmentResult empty_segment() {
  SegmentResult r;
  r.intensity = {0, 0, 0};
  r.transparency = {1, 1, 1};
  r.met = true;
  return r;
}

}  // namespace

Rule parse_rule(std::string_view name) {
  if (name == "pcb") return Rule::pcb;
  if (name == "trapezoid") return Rule::trapezoid;
  if (name == "simpson") return Rule::simpson;
  if (name == "power") return Rule::power;
  if (name == "auto") return Rule::automatic;
  throw InputError("unknown rule '" + std::string(name) +
                   "' (expected pcb, trapezoid, simpson, power or auto)");
}

std::string_view rule_name(Rule rule) {
  switch (rule) {
    case Rule::pcb:
      return "pcb";
    case Rule::trapezoid:
      return "trapezoid";
    case Rule::simpson:
      return "simpson";
    case Rule::power:
      return "power";
    case Rule::automatic:
      return "auto";
  }
  return "?";
}

SegmentResult integrate_segment(const CellValues& cell, const Eigen::Vector3d& from,
                                const Eigen::Vector3d& to, double world_length, Rule rule,
                                double tolerance) {
  validate(cell, from, to, tolerance);
  if (!std::isfinite(world_length) || world_length < 0)
    throw InputError("segment length " + number_text(world_length) + " must be finite and >= 0");
  if (world_length == 0) return empty_segment();
  return integrate_polynomials(restrict_to_segment(cell, from, to, Ball(world_length)), rule,
                               tolerance);
}

Interval segment_optical_depth(const CellValues& cell, const Eigen::Vector3d& from,
                               const Eigen::Vector3d& to, double world_length) {
  validate(cell, from, to, 0);
  if (!std::isfinite(world_length) || world_length < 0)
    throw InputError("segment length " + number_text(world_length) + " must be finite and >= 0");
  if (world_length == 0) return Interval(0.0, 0.0);
  return optical_depth(restrict_to_segment(cell, from, to, Ball(world_length)));
}

SegmentResult integrate_chord(const CellValues& cell, const Eigen::Vector3d& from,
                              const Eigen::Vector3d& to, Rule rule, double tolerance) {
  validate(cell, from, to, tolerance);
  if (from == to) return empty_segment();
  return integrate_polynomials(restrict_to_segment(cell, from, to, euclidean_length(from, to)),
                               rule, tolerance);
}

}  // namespace echo4d::render
