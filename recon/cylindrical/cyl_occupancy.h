// A coarse occupancy grid for exact empty-space skipping on a cylindrical (r, y, φ) grid
// (issue 6, cylpc): the fine cells grouped into blocks of `block` cells along r and y and the
// largest divisor of nphi not above `block` along φ, each block marked clear when every fine
// cell in it is clear in the sense of CylField::clear (the interpolant is exactly zero within one
// index unit of the cell, also at the axis for every φ). The coarse grid is itself a
// CylindricalGrid (r_I = I·block·dr, y_J = y0 + J·block·dy, φ_K = φ0 + K·2π/(nphi/block_φ)), so
// the cylindrical DDA (recon/cylindrical/cyl_traversal.h) walks it unchanged, φ wrapping included.
//
// Soundness: a point the DDA places in a clear coarse cell is, up to the rounding of the crossing
// parameters and of the point, inside that cell's fine cells; the one-index-unit halo of
// CylField::clear covers that rounding (near the axis, where rounding moves φ arbitrarily, the
// fine cells i <= 1 are clear only if clear for every φ, which the coarse cells at I = 0 inherit).
// The coarse cylinder reaches at least one fine cell beyond the fine one in r and y (so the fine
// clip lies inside the coarse clip); coarse cells past the last fine cell take the last fine
// cell's state (the interpolant clamps r and y into the grid the same way).
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <vector>

#include "recon/grid/cylindrical.h"

namespace echo4d::recon {

class CylOccupancy {
 public:
  CylOccupancy() = default;
  // fine_clear(i, j, k) for fine cells i <= nr−2, j <= ny−2, 0 <= k < nphi. block >= 1.
  CylOccupancy(const grid::CylindricalGrid& fine, int block,
               const std::function<bool(int, int, int)>& fine_clear);

  const grid::CylindricalGrid& grid() const { return coarse_; }
  // Fine cells per coarse cell along r, y, φ.
  const std::array<int, 3>& block() const { return block_; }
  // Coarse cell (I, J, K) as CylSegment::cell gives it (I <= nr−2, J <= ny−2, K < nphi).
  bool clear(int i, int j, int k) const {
    return clear_[static_cast<std::size_t>(i) +
                  static_cast<std::size_t>(coarse_.nr - 1) *
                      (static_cast<std::size_t>(j) + static_cast<std::size_t>(coarse_.ny - 1) *
                                                         static_cast<std::size_t>(k))] != 0;
  }
  // Fraction of coarse cells marked clear (for reports and benchmarks).
  double clear_fraction() const;

 private:
  grid::CylindricalGrid coarse_;
  std::array<int, 3> block_{1, 1, 1};
  std::vector<std::uint8_t> clear_;  // per coarse cell, I fastest
};

}  // namespace echo4d::recon
