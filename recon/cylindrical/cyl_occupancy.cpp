#include "recon/cylindrical/cyl_occupancy.h"

#include <algorithm>

#include "render/util/error.h"

namespace echo4d::recon {

CylOccupancy::CylOccupancy(const grid::CylindricalGrid& fine, int block,
                           const std::function<bool(int, int, int)>& fine_clear) {
  ECHO4D_CHECK_MSG(block >= 1, "occupancy block " << block);
  coarse_ = fine;
  if (fine.nr < 2 || fine.ny < 2 || fine.nphi < 1) return;  // no cells: every ray misses
  int block_phi = std::min(block, fine.nphi);
  while (fine.nphi % block_phi != 0) --block_phi;  // coarse half-planes must be fine ones
  block_ = {block, block, block_phi};
  // floor(cells / block) + 1 coarse cells: at least one fine cell more than the fine grid has.
  coarse_.nr = (fine.nr - 1) / block + 2;
  coarse_.ny = (fine.ny - 1) / block + 2;
  coarse_.nphi = fine.nphi / block_phi;
  coarse_.dr = block * fine.dr;
  coarse_.dy = block * fine.dy;
  const int cr = coarse_.nr - 1, cy = coarse_.ny - 1;
  clear_.assign(static_cast<std::size_t>(cr) * cy * coarse_.nphi, 0);
  // A coarse cell's fine cells, clamped into the fine grid (past its end: the last fine cell).
  auto range = [block](int coarse, int last) {
    return std::array<int, 2>{std::min(coarse * block, last),
                              std::min(coarse * block + block - 1, last)};
  };
  std::size_t n = 0;
  for (int kc = 0; kc < coarse_.nphi; ++kc)
    for (int jc = 0; jc < cy; ++jc)
      for (int ic = 0; ic < cr; ++ic, ++n) {
        const auto ri = range(ic, fine.nr - 2), rj = range(jc, fine.ny - 2);
        bool all = true;
        for (int k = kc * block_phi; all && k < (kc + 1) * block_phi; ++k)
          for (int j = rj[0]; all && j <= rj[1]; ++j)
            for (int i = ri[0]; all && i <= ri[1]; ++i) all = fine_clear(i, j, k);
        clear_[n] = all;
      }
}

double CylOccupancy::clear_fraction() const {
  if (clear_.empty()) return 1;
  return static_cast<double>(std::count(clear_.begin(), clear_.end(), 1)) /
         static_cast<double>(clear_.size());
}

}  // namespace echo4d::recon
