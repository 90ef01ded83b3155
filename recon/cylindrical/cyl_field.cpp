#include "recon/cylindrical/cyl_field.h"

#include <algorithm>
#include <cmath>
#include <string>

#include "render/util/error.h"

namespace echo4d::recon {

CylField::CylField(const grid::CylindricalVolume& volume) : volume_(&volume) {
  const int fs = volume.field_index("absorption"), fe = volume.field_index("emission");
  sigma_ = volume.field(fs).data();
  emission_ = volume.field(fe).data();
  const auto& g = volume.grid();
  auto check = [&](const float* v, const char* name, double& largest) {
    for (std::size_t n = 0; n < g.sample_count(); ++n) {
      if (!(std::isfinite(v[n]) && v[n] >= 0)) {
        const std::size_t i = n % g.nr, j = (n / g.nr) % g.ny, k = n / (g.nr * std::size_t(g.ny));
        // The file it came from, when it came from one (read_cylindrical_nrrd sets it).
        const std::string where = volume.source().empty() ? "" : volume.source() + ": ";
        throw InputError(where + "field '" + name + "' sample (i=" + std::to_string(i) +
                         ", j=" + std::to_string(j) + ", k=" + std::to_string(k) + ") is " +
                         std::to_string(v[n]) + ": must be finite and >= 0");
      }
      largest = std::max(largest, static_cast<double>(v[n]));
    }
  };
  check(sigma_, "absorption", sigma_max_);
  check(emission_, "emission", emission_max_);
  compute_clear();
  for (int block : kCylPcSkipBlocks)
    occupancy_.emplace_back(g, block, [this](int i, int j, int k) { return clear(i, j, k); });
}

// clear_ by separable dilation of the non-zero samples: a cell's corners and its neighbours'
// are the samples i−1..i+2, j−1..j+2, k−1..k+2 (clamped in i and j, wrapping in k).
void CylField::compute_clear() {
  const auto& g = grid();
  const std::size_t count = g.sample_count();
  std::vector<std::uint8_t> a(count), b(count);
  for (std::size_t n = 0; n < count; ++n) a[n] = sigma_[n] != 0 || emission_[n] != 0;
  auto at = [&](int i, int j, int k) { return g.index(i, j, k); };
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        std::uint8_t v = 0;
        for (int m = std::max(0, i - 1); m <= std::min(g.nr - 1, i + 2); ++m) v |= a[at(m, j, k)];
        b[at(i, j, k)] = v;
      }
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        std::uint8_t v = 0;
        for (int m = std::max(0, j - 1); m <= std::min(g.ny - 1, j + 2); ++m) v |= b[at(i, m, k)];
        a[at(i, j, k)] = v;
      }
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        std::uint8_t v = 0;
        for (int m = k - 1; m <= k + 2; ++m) v |= a[at(i, j, m)];
        b[at(i, j, k)] = v;
      }
  // Near the axis the half-planes meet: a piece of cell i <= 1 may be mislabelled in k by more
  // than one cell when its φ crossings are rounded close to the axis; take every k there.
  for (int j = 0; j < g.ny; ++j)
    for (int i = 0; i < std::min(g.nr, 2); ++i) {
      std::uint8_t v = 0;
      for (int k = 0; k < g.nphi; ++k) v |= b[at(i, j, k)];
      for (int k = 0; k < g.nphi; ++k) b[at(i, j, k)] = v;
    }
  clear_.resize(count);
  for (std::size_t n = 0; n < count; ++n) clear_[n] = !b[n];
}

render::CellValues CylField::cell_values(int i, int j, int k) const {
  const auto& g = grid();
  render::CellValues c;
  for (int n = 0; n < 8; ++n) {
    const std::size_t s = g.index(i + (n & 1), j + ((n >> 1) & 1), k + ((n >> 2) & 1));
    c.sigma[n] = sigma_[s];
    c.emission[n] = emission_[s];
  }
  return c;
}

void CylField::sample(double ri, double yj, double pk, double& sigma, double& emission) const {
  const auto& g = volume_->grid();
  auto bracket = [](double x, int n, int& lo, double& w) {
    // Clamped into [0, n−1]; the cell below the last sample (w = 1 there).
    if (!(x > 0)) x = 0;
    if (x > n - 1) x = n - 1;
    lo = std::min(static_cast<int>(std::floor(x)), std::max(n - 2, 0));
    w = x - lo;  // exact (Sterbenz)
  };
  int i0, j0;
  double wr, wy;
  bracket(ri, g.nr, i0, wr);
  bracket(yj, g.ny, j0, wy);
  const double kf = std::floor(pk);
  const double wp = pk - kf;
  const int k0 = g.wrap_k(static_cast<int>(static_cast<long>(kf) % g.nphi));
  const int k1 = g.wrap_k(k0 + 1);
  const int i1 = std::min(i0 + 1, g.nr - 1), j1 = std::min(j0 + 1, g.ny - 1);
  // The 8 linear indices (CylindricalGrid::index, computed once for both fields: sampling is
  // cylpc's inner loop).
  const std::size_t nr = static_cast<std::size_t>(g.nr);
  const std::size_t row0 = nr * static_cast<std::size_t>(j0),
                    row1 = nr * static_cast<std::size_t>(j1);
  const std::size_t plane = nr * static_cast<std::size_t>(g.ny);
  const std::size_t base[2] = {plane * static_cast<std::size_t>(k0),
                               plane * static_cast<std::size_t>(k1)};
  auto lerp = [](double p, double q, double w) { return p + w * (q - p); };
  auto value = [&](const float* v) {
    auto plane_value = [&](std::size_t b) {
      const float* q = v + b;
      return lerp(lerp(q[row0 + i0], q[row0 + i1], wr), lerp(q[row1 + i0], q[row1 + i1], wr), wy);
    };
    return lerp(plane_value(base[0]), plane_value(base[1]), wp);
  };
  sigma = value(sigma_);
  emission = value(emission_);
}

Eigen::AlignedBox3d cylindrical_bounds(const grid::CylindricalGrid& g) {
  const double R = g.r(g.nr - 1);
  return Eigen::AlignedBox3d(Eigen::Vector3d(-R, g.y(0), -R), Eigen::Vector3d(R, g.y(g.ny - 1), R));
}

}  // namespace echo4d::recon
