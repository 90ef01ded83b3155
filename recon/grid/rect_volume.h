// A rectilinear (uniform, possibly anisotropic) volume of absorption σ and emission ε samples,
// the data model of issue 4: σ and ε are trilinear between samples, world coordinates follow the
// origin and per-axis spacing. Sample (i, j, k) sits at origin + (i·sx, j·sy, k·sz); cell
// (i, j, k) is the box between samples (i..i+1, j..j+1, k..k+1).
//
// Storage is double. The certified integrals are statements about the interpolated data, so the
// data must be held exactly as the file gives it: every VTK scalar type except 64-bit integers
// beyond 2^53 converts to double exactly (float32 files cost no precision, float64 files keep
// theirs). Doubling the memory of float storage is the price (256³ × 2 arrays = 268 MB).
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <array>
#include <cstddef>
#include <filesystem>
#include <string>
#include <vector>

#include "render/segment.h"

namespace echo4d::grid {

class RectVolume {
 public:
  RectVolume() = default;
  // All samples zero. Every dimension must be >= 2 (at least one cell per axis) and every
  // spacing finite and > 0; throws InputError otherwise.
  RectVolume(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
             const Eigen::Vector3d& spacing);

  const std::array<int, 3>& dims() const { return dims_; }
  // Number of cells per axis (dims - 1).
  std::array<int, 3> cells() const { return {dims_[0] - 1, dims_[1] - 1, dims_[2] - 1}; }
  const Eigen::Vector3d& origin() const { return origin_; }
  const Eigen::Vector3d& spacing() const { return spacing_; }
  std::size_t sample_count() const { return sigma_.size(); }
  // The world box spanned by the samples.
  Eigen::AlignedBox3d bounds() const;

  std::size_t index(int i, int j, int k) const {
    return static_cast<std::size_t>(i) +
           static_cast<std::size_t>(dims_[0]) *
               (static_cast<std::size_t>(j) +
                static_cast<std::size_t>(dims_[1]) * static_cast<std::size_t>(k));
  }
  double sigma(int i, int j, int k) const { return sigma_[index(i, j, k)]; }
  double emission(int i, int j, int k) const { return emission_[index(i, j, k)]; }
  void set(int i, int j, int k, double sigma, double emission) {
    sigma_[index(i, j, k)] = sigma;
    emission_[index(i, j, k)] = emission;
  }
  // Flat arrays, x fastest (VTK's point order).
  std::vector<double>& sigma_values() { return sigma_; }
  std::vector<double>& emission_values() { return emission_; }
  const std::vector<double>& sigma_values() const { return sigma_; }
  const std::vector<double>& emission_values() const { return emission_; }

  // The 8 corners of cell (i, j, k), corner (a, b, c) at index a + 2b + 4c. Requires
  // 0 <= i < cells()[0] etc. (checked).
  render::CellValues cell(int i, int j, int k) const;
  // Same without the range check, for inner loops whose indices come from a traversal.
  render::CellValues cell_unchecked(int i, int j, int k) const;
  // Offsets of a cell's 8 corners from its corner (0, 0, 0) in the flat arrays, corner (a, b, c)
  // at index a + 2b + 4c: the one definition every corner gather uses.
  std::array<std::size_t, 8> corner_offsets() const {
    const std::size_t dx = 1, dy = static_cast<std::size_t>(dims_[0]),
                      dz = static_cast<std::size_t>(dims_[0]) * static_cast<std::size_t>(dims_[1]);
    return {0, dx, dy, dx + dy, dz, dx + dz, dy + dz, dx + dy + dz};
  }

  // Continuous grid coordinates of a world point: sample (i, j, k) is at (i, j, k).
  Eigen::Vector3d to_grid(const Eigen::Vector3d& world) const {
    return ((world - origin_).array() / spacing_.array()).matrix();
  }

  struct Sample {
    double sigma = 0;
    double emission = 0;
  };
  // Trilinear σ and ε at a world point; points outside the box are clamped onto it (callers
  // that integrate only sample inside).
  Sample sample(const Eigen::Vector3d& world) const;
  // Same at continuous grid coordinates.
  Sample sample_grid(const Eigen::Vector3d& grid) const;

  // Throws InputError (prefixed by `what`) if any sample is negative, NaN or infinite.
  void validate(const std::string& what) const;

 private:
  std::array<int, 3> dims_{0, 0, 0};
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d spacing_ = Eigen::Vector3d::Ones();
  std::vector<double> sigma_;
  std::vector<double> emission_;
};

// Reads VTK XML ImageData with point-data arrays `absorption` and `emission` (one component
// each, any numeric type, any encoding VTK writes: ascii, binary, appended, compressed).
// Throws InputError naming the file for: a file that cannot be read or parsed, a missing
// array, a wrong component count, fewer than 2 samples along an axis, non-positive spacing,
// and negative, NaN or infinite values (with the first offending sample's index).
RectVolume read_vti(const std::filesystem::path& path);

// Writes the volume as .vti (float64 arrays, zlib-compressed appended binary), atomically.
void write_vti(const std::filesystem::path& path, const RectVolume& volume);

}  // namespace echo4d::grid
