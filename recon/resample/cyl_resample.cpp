#include "recon/resample/cyl_resample.h"

#include <cmath>

#include "render/util/error.h"

namespace echo4d::recon {

grid::RectVolume resample_to_rectilinear(const grid::CylindricalVolume& cyl,
                                         const ResampleOptions& options) {
  const grid::CylindricalGrid& g = cyl.grid();
  const int fs = cyl.field_index("absorption"), fe = cyl.field_index("emission");
  const double h = options.spacing_mm > 0 ? options.spacing_mm : g.dr;
  if (!std::isfinite(h)) throw InputError("resample: spacing must be finite");
  const double radius = (g.nr - 1) * g.dr;
  const double depth = (g.ny - 1) * g.dy;
  // One sample more than the box needs on each side of the axis keeps the cylinder inside.
  const int nxz = 2 * static_cast<int>(std::ceil(radius / h)) + 1;
  const int ny = static_cast<int>(std::ceil(depth / h)) + 1;
  const double half = (nxz - 1) / 2 * h;
  grid::RectVolume rect({nxz, std::max(ny, 2), nxz}, Eigen::Vector3d(-half, g.y0, -half),
                        Eigen::Vector3d(h, h, h));
  const auto dims = rect.dims();
#pragma omp parallel for schedule(static)
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) {
        const Eigen::Vector3d p = rect.origin() + Eigen::Vector3d(i * h, j * h, k * h);
        const Eigen::Vector3d ryp = grid::cylindrical_from_cartesian(p);
        const Eigen::Vector3d idx = g.to_index(ryp.x(), ryp.y(), ryp.z());
        if (!g.contains_index(idx.x(), idx.y())) continue;  // outside the cylinder: empty
        rect.set(i, j, k, cyl.sample(fs, idx.x(), idx.y(), idx.z()),
                 cyl.sample(fe, idx.x(), idx.y(), idx.z()));
      }
  return rect;
}

std::vector<std::size_t> samples_per_cell_histogram(const grid::CylindricalGrid& g,
                                                    const grid::RectVolume& rect,
                                                    std::size_t max_bin) {
  const auto cells = rect.cells();
  const std::size_t cell_count =
      static_cast<std::size_t>(cells[0]) * cells[1] * static_cast<std::size_t>(cells[2]);
  std::vector<std::size_t> counts(cell_count, 0);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        if (i == 0 && k > 0) continue;  // the axis sample is one point per j
        const Eigen::Vector3d c = rect.to_grid(g.cartesian(i, j, k));
        const int ci = static_cast<int>(std::floor(c.x())),
                  cj = static_cast<int>(std::floor(c.y())),
                  ck = static_cast<int>(std::floor(c.z()));
        if (ci < 0 || cj < 0 || ck < 0 || ci >= cells[0] || cj >= cells[1] || ck >= cells[2])
          continue;
        ++counts[static_cast<std::size_t>(ci) +
                 static_cast<std::size_t>(cells[0]) *
                     (static_cast<std::size_t>(cj) + static_cast<std::size_t>(cells[1]) * ck)];
      }
  std::vector<std::size_t> histogram(max_bin + 1, 0);
  for (std::size_t n : counts) ++histogram[std::min(n, max_bin)];
  return histogram;
}

}  // namespace echo4d::recon
