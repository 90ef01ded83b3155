// A coarse occupancy grid for exact empty-space skipping on a rectilinear volume (issue 4's `pc`
// and the uncertified marchers built on it): the volume's cells grouped into blocks of `block`³
// cells, each block marked clear when every sample of its cells AND of a one-sample halo around
// them is zero in both σ and ε. The coarse grid is itself a RectVolume geometry (same origin,
// spacing × block, its fields unused), so recon::RectTraversal walks it unchanged.
//
// Why the halo: a step the marcher skips because the coarse traversal put its parameter in a
// clear block is, after the rounding of the crossing parameters and of the sample point, within a
// tiny fraction of a cell of that block, so the interpolant at the point the marcher WOULD have
// sampled reads only samples of the block's cells or of the halo: all zero, so σ = ε = 0 there
// exactly, and the skipped step would have added exactly 0 to the intensity and multiplied the
// transparency by exactly e^0 = 1. Skipping is therefore exact, not an approximation.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "recon/grid/rect_volume.h"

namespace echo4d::recon {

class RectOccupancy {
 public:
  RectOccupancy() = default;
  // block >= 1 (fine cells per coarse cell along each axis).
  RectOccupancy(const grid::RectVolume& fine, int block);

  // The coarse geometry: ceil(cells / block) coarse cells per axis, so its box holds the fine
  // box (it may reach up to block − 1 cells beyond it; those parts hold no fine cells and are
  // marked by the fine cells next to them).
  const grid::RectVolume& grid() const { return coarse_; }
  int block() const { return block_; }
  bool clear(const std::array<int, 3>& coarse_cell) const {
    const auto c = coarse_.cells();
    return clear_[static_cast<std::size_t>(coarse_cell[0]) +
                  static_cast<std::size_t>(c[0]) *
                      (static_cast<std::size_t>(coarse_cell[1]) +
                       static_cast<std::size_t>(c[1]) *
                           static_cast<std::size_t>(coarse_cell[2]))] != 0;
  }
  // Fraction of coarse cells marked clear (for reports and benchmarks).
  double clear_fraction() const;

 private:
  grid::RectVolume coarse_;
  int block_ = 1;
  std::vector<std::uint8_t> clear_;  // per coarse cell, x fastest
};

}  // namespace echo4d::recon
