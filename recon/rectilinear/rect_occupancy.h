// A coarse occupancy grid for exact empty-space skipping on a rectilinear volume (issue 4's `pc`
// and the uncertified marchers built on it): the volume's cells grouped into blocks of `block`³
// cells, each block marked clear when every sample of its cells AND of a one-sample halo around
// them is zero in both σ and ε. The coarse grid is itself a RectVolume geometry (same origin,
// spacing × block, its fields unused), so recon::RectTraversal walks it unchanged; uncertified
// marchers use the leaner busy_spans below instead (no error-free set-up, no segment points).
//
// Why the halo: a step the marcher skips because the coarse traversal put its parameter in a
// clear block is, after the rounding of the crossing parameters and of the sample point, within a
// tiny fraction of a cell of that block, so the interpolant at the point the marcher WOULD have
// sampled reads only samples of the block's cells or of the halo: all zero, so σ = ε = 0 there
// exactly, and the skipped step would have added exactly 0 to the intensity and multiplied the
// transparency by exactly e^0 = 1. Skipping is therefore exact, not an approximation.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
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

  // The lean walk of uncertified marchers (pc): the ray g(t) = g0 + t·dg in the FINE volume's
  // grid coordinates, over t in [t_enter, t_exit] (the ray's part in the fine box), cut at the
  // coarse planes (multiples of block() in fine coordinates) by an incremental DDA.
  // busy(lo, hi) is called front to back for each maximal run of coarse cells not clear (the
  // runs cover [t_enter, t_exit] less the clear cells' parameter ranges; busy returns false to
  // stop the walk). Any part the walk cannot place (rounding carrying it out of the coarse
  // grid before t_exit) is reported busy.
  //
  // Exact for skipping: a parameter t between two runs lies in a clear cell's range, i.e.
  // between that cell's computed crossings, and the computed g(t) is monotone in t per axis
  // (rounding is monotone), so g(t) lies in the cell's box up to how far the computed crossings
  // are from the planes (they accumulate by addition: some ulps of t per crossing walked, times
  // |dg|; ~1e-12 of a cell for rays of ordinary length), far inside the one-sample halo that the
  // clear marking includes. So the trilinear σ and ε at g(t), computed from the same g0 and dg,
  // are exactly 0. No error-free set-up nor segment end points: per coarse cell a few
  // comparisons, an addition and a flag read.
  template <class Busy>
  void busy_spans(const Eigen::Vector3d& g0, const Eigen::Vector3d& dg, double t_enter,
                  double t_exit, Busy&& busy) const;

 private:
  grid::RectVolume coarse_;
  int block_ = 1;
  std::vector<std::uint8_t> clear_;  // per coarse cell, x fastest
};

template <class Busy>
void RectOccupancy::busy_spans(const Eigen::Vector3d& g0, const Eigen::Vector3d& dg, double t_enter,
                               double t_exit, Busy&& busy) const {
  if (!(t_enter < t_exit)) return;
  constexpr double kInf = std::numeric_limits<double>::infinity();
  const auto cells = coarse_.cells();
  const double block = block_;
  std::array<int, 3> cell{}, step{};
  std::array<std::ptrdiff_t, 3> stride{1, cells[0],
                                       static_cast<std::ptrdiff_t>(cells[0]) * cells[1]};
  double t_next[3], t_delta[3];
  std::ptrdiff_t flat = 0;
  for (int a = 0; a < 3; ++a) {
    const double d = dg[a];
    const double entry = (g0[a] + t_enter * d) / block;
    // On a coarse plane, the cell the ray moves into (any choice within rounding is exact).
    const double c = d < 0 ? std::ceil(entry) - 1 : std::floor(entry);
    cell[a] = static_cast<int>(std::clamp(c, 0.0, static_cast<double>(cells[a] - 1)));
    flat += cell[a] * stride[a];
    if (d > 0) {
      step[a] = 1;
      t_delta[a] = block / d;
      t_next[a] = ((cell[a] + 1) * block - g0[a]) / d;
    } else if (d < 0) {
      step[a] = -1;
      t_delta[a] = -block / d;
      t_next[a] = (cell[a] * block - g0[a]) / d;
    } else {
      step[a] = 0;
      t_delta[a] = t_next[a] = kInf;
    }
  }
  double t = t_enter, run_start = t_enter;
  bool in_run = false;
  // Crosses the next plane along axis a; false when the walk ends. Called with constant axes
  // only, so the per-axis state can live in registers.
  const auto cross = [&](int a) {
    if (t_next[a] >= t_exit) return false;  // this cell reaches the exit
    cell[a] += step[a];
    if (cell[a] < 0 || cell[a] >= cells[a]) {
      // Rounding left the coarse grid a hair before t_exit: the rest counts as busy.
      if (!in_run) run_start = std::max(t, t_next[a]);
      in_run = true;
      return false;
    }
    flat += step[a] * stride[a];
    t = std::max(t, t_next[a]);
    t_next[a] += t_delta[a];
    return true;
  };
  for (;;) {
    const bool is_clear = clear_[static_cast<std::size_t>(flat)] != 0;
    if (!is_clear && !in_run) {
      run_start = t;
      in_run = true;
    } else if (is_clear && in_run) {
      in_run = false;
      if (!busy(run_start, t)) return;
    }
    // The nearest crossing (ties in axis order).
    const bool more = t_next[0] <= t_next[1] && t_next[0] <= t_next[2] ? cross(0)
                      : t_next[1] <= t_next[2]                         ? cross(1)
                                                                       : cross(2);
    if (!more) break;
  }
  if (in_run) busy(run_start, t_exit);
}

}  // namespace echo4d::recon
