#include "recon/cylindrical/cyl_hierarchy.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/image.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

// Validates the grid before the layout is built from it.
std::array<int, 3> cells_of(const grid::CylindricalGrid& g) {
  ECHO4D_CHECK_MSG(g.nr >= 2 && g.ny >= 2 && g.nphi >= 1,
                   "cylindrical hierarchy of a grid without cells: " << g.to_string());
  return {g.nr - 1, g.ny - 1, g.nphi};
}

}  // namespace

CylHierarchy::CylHierarchy(const grid::CylindricalVolume& volume, Options options)
    : volume_(&volume), layout_(cells_of(volume.grid()), options.implicit_levels) {
  const grid::CylindricalGrid& g = volume.grid();
  sigma_ = volume.field(volume.field_index("absorption")).data();
  emission_ = volume.field(volume.field_index("emission")).data();
  stored_.resize(layout_.stored_count());

  constexpr double inf = std::numeric_limits<double>::infinity();
  axis_.assign(static_cast<std::size_t>(g.ny), AxisRow{inf, 0, inf, 0});
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < 2; ++i) {
        const std::size_t n = g.index(i, j, k);
        AxisRow& a = axis_[static_cast<std::size_t>(j)];
        a.sigma_min = std::min(a.sigma_min, static_cast<double>(sigma_[n]));
        a.sigma_max = std::max(a.sigma_max, static_cast<double>(sigma_[n]));
        a.emission_min = std::min(a.emission_min, static_cast<double>(emission_[n]));
        a.emission_max = std::max(a.emission_max, static_cast<double>(emission_[n]));
      }
  for (int k = 0; k <= g.nphi; ++k)
    phi_direction_.emplace_back(std::cos(g.phi(k)), std::sin(g.phi(k)));
  build(options.parallel);
}

std::size_t CylHierarchy::memory_bytes() const {
  return stored_.capacity() * sizeof(StoredFieldBounds) + layout_.memory_bytes() +
         axis_.capacity() * sizeof(AxisRow) +
         phi_direction_.capacity() * sizeof(std::pair<double, double>) + sizeof(*this);
}

FieldBounds CylHierarchy::bounds(const HierarchyNode& node) const {
  if (node.depth < layout_.stored_depths()) return stored_[layout_.storage_index(node)].load();
  return bounds_from_samples(box(node));
}

FieldBounds CylHierarchy::bounds_from_samples(const CellBox& b) const {
  const grid::CylindricalGrid& g = volume_->grid();
  constexpr double inf = std::numeric_limits<double>::infinity();
  double s_min = inf, s_max = 0, e_min = inf, e_max = 0;
  const auto extend = [&](double s, double e) {
    s_min = std::min(s_min, s);
    s_max = std::max(s_max, s);
    e_min = std::min(e_min, e);
    e_max = std::max(e_max, e);
  };
  // The halo: one cell more on each side, r and y clamped, φ wrapping (the whole turn once the
  // grown range reaches it).
  const int i0 = std::max(0, b.lo[0] - 1), i1 = std::min(g.nr - 1, b.hi[0] + 1);
  const int j0 = std::max(0, b.lo[1] - 1), j1 = std::min(g.ny - 1, b.hi[1] + 1);
  int k0 = b.lo[2] - 1, k1 = b.hi[2] + 1;
  if (k1 - k0 + 1 >= g.nphi) k0 = 0, k1 = g.nphi - 1;
  const std::size_t row = static_cast<std::size_t>(g.nr);
  const std::size_t plane = row * static_cast<std::size_t>(g.ny);
  for (int k = k0; k <= k1; ++k) {
    const std::size_t base = static_cast<std::size_t>(g.wrap_k(k)) * plane;
    for (int j = j0; j <= j1; ++j) {
      const std::size_t start = base + static_cast<std::size_t>(j) * row;
      for (int i = i0; i <= i1; ++i) extend(sigma_[start + i], emission_[start + i]);
    }
  }
  if (b.lo[0] == 0)
    for (int j = j0; j <= j1; ++j) {
      const AxisRow& a = axis_[static_cast<std::size_t>(j)];
      extend(a.sigma_min, a.emission_min);
      extend(a.sigma_max, a.emission_max);
    }
  // The mean over the node's own cells of the cells' corner means (RectHierarchy's weights: per
  // axis 1 at the ends, 2 inside); along φ the sample hi may be nphi, i.e. sample 0.
  double s_sum = 0, e_sum = 0;
  for (int k = b.lo[2]; k <= b.hi[2]; ++k) {
    const int wk = (k > b.lo[2]) + (k < b.hi[2]);
    const std::size_t base = static_cast<std::size_t>(g.wrap_k(k)) * plane;
    for (int j = b.lo[1]; j <= b.hi[1]; ++j) {
      const int wjk = wk * ((j > b.lo[1]) + (j < b.hi[1]));
      const std::size_t start = base + static_cast<std::size_t>(j) * row;
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double w = wjk * ((i > b.lo[0]) + (i < b.hi[0]));
        s_sum += w * sigma_[start + i];
        e_sum += w * emission_[start + i];
      }
    }
  }
  const double norm = 1.0 / (8.0 * static_cast<double>(b.cell_count()));
  return {{s_min, std::clamp(s_sum * norm, s_min, s_max), s_max},
          {e_min, std::clamp(e_sum * norm, e_min, e_max), e_max}};
}

void CylHierarchy::build(bool parallel) {
  // The children's covers make up the parent's (halo and axis alike), so merging stays sound.
  const auto from_samples = [&](const CellBox& b) { return bounds_from_samples(b); };
  build_stored_bounds(layout_, parallel, stored_, from_samples);
}

}  // namespace echo4d::recon
