#include "recon/rectilinear/rect_occupancy.h"

#include <algorithm>

#include "render/util/error.h"

namespace echo4d::recon {

RectOccupancy::RectOccupancy(const grid::RectVolume& fine, int block) : block_(block) {
  ECHO4D_CHECK_MSG(block >= 1, "occupancy block " << block);
  const auto cells = fine.cells();
  std::array<int, 3> coarse_dims{};
  for (int a = 0; a < 3; ++a) coarse_dims[a] = (cells[a] + block - 1) / block + 1;
  coarse_ = grid::RectVolume(coarse_dims, fine.origin(), fine.spacing() * block);
  const auto& dims = fine.dims();
  // Non-zero flag per fine sample first: the block scan below reads each sample ~(1 + 3/block)³
  // times, and one byte per sample is cheaper to read than two doubles.
  std::vector<std::uint8_t> live(fine.sample_count());
  const auto& sigma = fine.sigma_values();
  const auto& emission = fine.emission_values();
  const long samples = static_cast<long>(live.size());
#pragma omp parallel for schedule(static)
  for (long n = 0; n < samples; ++n) live[n] = sigma[n] != 0 || emission[n] != 0;
  const auto c = coarse_.cells();
  clear_.assign(static_cast<std::size_t>(c[0]) * c[1] * c[2], 0);
  // Samples of coarse cell I along one axis: those of its fine cells (I·block … (I+1)·block) and
  // one more on each side, clamped into the volume.
  auto range = [&](int coarse, int axis) {
    return std::array<int, 2>{std::max(0, coarse * block - 1),
                              std::min(dims[axis] - 1, (coarse + 1) * block + 1)};
  };
#pragma omp parallel for schedule(dynamic, 1)
  for (int kc = 0; kc < c[2]; ++kc) {
    const auto rk = range(kc, 2);
    for (int jc = 0; jc < c[1]; ++jc) {
      const auto rj = range(jc, 1);
      for (int ic = 0; ic < c[0]; ++ic) {
        const auto ri = range(ic, 0);
        bool all_zero = true;
        for (int k = rk[0]; all_zero && k <= rk[1]; ++k)
          for (int j = rj[0]; all_zero && j <= rj[1]; ++j) {
            const std::size_t row = fine.index(0, j, k);
            for (int i = ri[0]; all_zero && i <= ri[1]; ++i) all_zero = !live[row + i];
          }
        clear_[static_cast<std::size_t>(ic) +
               static_cast<std::size_t>(c[0]) *
                   (static_cast<std::size_t>(jc) +
                    static_cast<std::size_t>(c[1]) * static_cast<std::size_t>(kc))] = all_zero;
      }
    }
  }
}

double RectOccupancy::clear_fraction() const {
  if (clear_.empty()) return 0;
  return static_cast<double>(std::count(clear_.begin(), clear_.end(), 1)) /
         static_cast<double>(clear_.size());
}

}  // namespace echo4d::recon
