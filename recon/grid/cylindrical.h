// The cylindrical (r, y, φ) grid of a rotating-probe study, and a volume of named float fields on
// it. This is the one cylindrical grid type of echo4d: acquisition/ produces it, recon/ renders it.
//
// Samples: r_i = i·dr (i = 0..nr-1), y_j = y0 + j·dy (j = 0..ny-1), φ_k = φ0 + k·2π/nphi with k
// periodic. Cartesian position: x = r cos φ, y = y, z = r sin φ (millimetres). Values between
// samples are trilinear in the index coordinates (r/dr, (y-y0)/dy, (φ-φ0)/Δφ) with φ wrapping;
// the samples at r = 0 are one point per j, so a volume keeps them identical for every k.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace echo4d::grid {

struct CylindricalGrid {
  int nr = 0, ny = 0, nphi = 0;
  double dr = 1.0;    // mm
  double y0 = 0.0;    // mm
  double dy = 1.0;    // mm
  double phi0 = 0.0;  // radians

  double dphi() const;  // 2π / nphi
  double r(int i) const { return i * dr; }
  double y(int j) const { return y0 + j * dy; }
  double phi(int k) const;  // φ0 + k·Δφ for any integer k (not reduced)

  std::size_t sample_count() const;
  // Linear index of sample (i, j, k): r fastest, then y, then φ. k is wrapped into [0, nphi).
  std::size_t index(int i, int j, int k) const;
  int wrap_k(int k) const;

  // World (r, y, φ) to continuous index coordinates; φ is reduced into [0, nphi).
  Eigen::Vector3d to_index(double r, double y, double phi) const;
  // Continuous index coordinates to world (r, y, φ), φ not reduced.
  Eigen::Vector3d to_world(const Eigen::Vector3d& index) const;
  // Cartesian position (x, y, z) of sample (i, j, k).
  Eigen::Vector3d cartesian(int i, int j, int k) const;

  // Whether continuous index coordinates lie inside the sampled r and y range (φ always does).
  bool contains_index(double ri, double yj) const;

  // Throws InputError (prefixed by `what`) unless sizes are positive and spacings finite, > 0.
  void validate(const std::string& what) const;
  bool operator==(const CylindricalGrid&) const = default;
  std::string to_string() const;
};

// Cylindrical (x, y, z) → (r, y, φ) with φ in [0, 2π).
Eigen::Vector3d cylindrical_from_cartesian(const Eigen::Vector3d& xyz);

// Coverage mask values: which samples are data.
enum Coverage : std::uint8_t {
  kNotData = 0,    // outside every slice's sector: the value means nothing
  kMeasured = 1,   // from the slices (interpolated within a slice, or resampled in φ)
  kGapFilled = 2,  // filled from the neighbouring angles across a missing slice (--allow-gaps)
};

class CylindricalVolume {
 public:
  CylindricalVolume() = default;
  // All fields start at 0 and the coverage at kNotData.
  CylindricalVolume(const CylindricalGrid& grid, std::vector<std::string> field_names);

  const CylindricalGrid& grid() const { return grid_; }
  const std::vector<std::string>& field_names() const { return names_; }
  int field_count() const { return static_cast<int>(names_.size()); }
  // Index of a field by name; throws InputError listing the names it has (after the source,
  // when the volume has one).
  int field_index(const std::string& name) const;
  // Where the volume was read from (a file), which its errors name; empty for a computed one.
  const std::string& source() const { return source_; }
  void set_source(std::string source) { source_ = std::move(source); }

  std::span<float> field(int f);
  std::span<const float> field(int f) const;
  std::span<std::uint8_t> coverage() { return coverage_; }
  std::span<const std::uint8_t> coverage() const { return coverage_; }

  float at(int f, int i, int j, int k) const { return fields_[f][grid_.index(i, j, k)]; }
  float& at(int f, int i, int j, int k) { return fields_[f][grid_.index(i, j, k)]; }
  std::uint8_t coverage_at(int i, int j, int k) const { return coverage_[grid_.index(i, j, k)]; }

  // Trilinear value of field f at continuous index coordinates (ri, yj, pk), φ wrapping.
  // Requires contains_index(ri, yj) (an InternalError otherwise: callers decide what outside
  // means).
  double sample(int f, double ri, double yj, double pk) const;
  // Whether every sample with a nonzero trilinear weight at (ri, yj, pk) is data.
  bool covered(double ri, double yj, double pk) const;

  // Sets the r = 0 samples of every field (and the coverage) of row j to their mean over k, so the
  // axis is one point per j as the geometry requires.
  void unify_axis();

 private:
  CylindricalGrid grid_;
  std::vector<std::string> names_;
  std::vector<std::vector<float>> fields_;
  std::vector<std::uint8_t> coverage_;
  std::string source_;
};

}  // namespace echo4d::grid
