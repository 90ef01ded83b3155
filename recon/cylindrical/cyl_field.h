// The cylindrical volume as the casters see it: σ and ε trilinear in (r, y, φ) index
// coordinates, the fields' largest values, which cells are provably clear, and the coarse
// occupancy levels cylpc skips empty space with. Shared by cylpc, cylcp, cylaeb and cylmip, and
// by the per-piece numerics (cyl_piece.h), which therefore include this header, not a caster's.
#pragma once

#include <Eigen/Geometry>
#include <array>
#include <cstdint>
#include <vector>

#include "recon/cylindrical/cyl_occupancy.h"
#include "recon/grid/cylindrical.h"
#include "render/segment.h"

namespace echo4d::recon {

// Fine cells per coarse occupancy cell along r and y (and along φ the largest divisor of nphi not
// above it), per level, finest first. Chosen by measurement on the thesis-scale phase (256 × 481
// × 124, docs/results/thesis_scale.md): the walk of a level costs about as much per segment as
// a step costs per sample, so a single fine level (4) walks too long and a single coarse one
// (32) samples too much; {8, 32} beat {16}, {32}, {4, 16}, {4, 32}, {16, 64} and three-level
// {2, 8, 32}. On 124 half-planes the 32-level groups 31 of them (4 coarse half-planes: few φ
// crossings), the 8-level 4.
inline constexpr std::array<int, 2> kCylPcSkipBlocks = {8, 32};

// A cylindrical volume with fields `absorption` and `emission`, checked once (every sample finite
// and >= 0, else InputError naming the field and sample) and with the fields' largest values.
// The volume must outlive it.
class CylField {
 public:
  explicit CylField(const grid::CylindricalVolume& volume);
  const grid::CylindricalGrid& grid() const { return volume_->grid(); }
  // σ and ε at continuous index coordinates; r and y are clamped into the grid, φ wraps.
  void sample(double ri, double yj, double pk, double& sigma, double& emission) const;
  double sigma_max() const { return sigma_max_; }
  double emission_max() const { return emission_max_; }
  // The 8 corner samples of cell (i, j, k) (i <= nr−2, j <= ny−2, k wrapping); corner a + 2b + 4c
  // takes i + a, j + b, k + c.
  render::CellValues cell_values(int i, int j, int k) const;
  // Whether every sample of cell (i, j, k) and of its neighbours one cell away in each index
  // (all k for i <= 1, where the half-planes meet) is zero in both fields: then the interpolant
  // is exactly zero at every point within one index unit of the cell, so a piece labelled with
  // this cell has I = 0 and T = 1 exactly even with its crossing parameters rounded.
  bool clear(int i, int j, int k) const {
    return clear_[static_cast<std::size_t>(i) +
                  static_cast<std::size_t>(grid().nr) *
                      (static_cast<std::size_t>(j) +
                       static_cast<std::size_t>(grid().ny) * static_cast<std::size_t>(k))] != 0;
  }
  // The coarse occupancy levels over clear() that cylpc skips empty space with (blocks
  // kCylPcSkipBlocks, finest first).
  const std::vector<CylOccupancy>& occupancy() const { return occupancy_; }

 private:
  const grid::CylindricalVolume* volume_;
  const float* sigma_ = nullptr;
  const float* emission_ = nullptr;
  double sigma_max_ = 0, emission_max_ = 0;
  std::vector<std::uint8_t> clear_;  // per sample index (i, j, k) of the cell's first corner
  std::vector<CylOccupancy> occupancy_;
  void compute_clear();
};

// The world box of the volume (for Camera::framing / parse).
Eigen::AlignedBox3d cylindrical_bounds(const grid::CylindricalGrid& grid);

}  // namespace echo4d::recon
