#include "tests/support/synthetic_volumes.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "render/util/error.h"

namespace echo4d::recon {
namespace {

// Fills σ, ε at every sample from a function of the world position.
void fill(grid::RectVolume& volume,
          const std::function<grid::RectVolume::Sample(const Eigen::Vector3d&)>& field) {
  const auto d = volume.dims();
#pragma omp parallel for schedule(static)
  for (int k = 0; k < d[2]; ++k)
    for (int j = 0; j < d[1]; ++j)
      for (int i = 0; i < d[0]; ++i) {
        const Eigen::Vector3d p =
            volume.origin() + Eigen::Vector3d(i, j, k).cwiseProduct(volume.spacing());
        const auto s = field(p);
        volume.set(i, j, k, s.sigma, s.emission);
      }
}

double smooth_box(double x, double lo, double hi, double soft) {
  const auto ramp = [&](double v) { return std::clamp(v / soft + 0.5, 0.0, 1.0); };
  return ramp(x - lo) * ramp(hi - x);
}

}  // namespace

grid::RectVolume constant_volume(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
                                 const Eigen::Vector3d& spacing, double sigma, double emission) {
  grid::RectVolume volume(dims, origin, spacing);
  std::fill(volume.sigma_values().begin(), volume.sigma_values().end(), sigma);
  std::fill(volume.emission_values().begin(), volume.emission_values().end(), emission);
  volume.validate("constant_volume");
  return volume;
}

grid::RectVolume linear_volume(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
                               const Eigen::Vector3d& spacing, double sigma0,
                               const Eigen::Vector3d& sigma_gradient, double emission0,
                               const Eigen::Vector3d& emission_gradient) {
  grid::RectVolume volume(dims, origin, spacing);
  fill(volume, [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d r = p - origin;
    return grid::RectVolume::Sample{sigma0 + sigma_gradient.dot(r),
                                    emission0 + emission_gradient.dot(r)};
  });
  volume.validate("linear_volume");
  return volume;
}

grid::RectVolume ct_phantom(const std::array<int, 3>& dims) {
  grid::RectVolume volume(dims, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  const Eigen::Vector3d size(dims[0] - 1, dims[1] - 1, dims[2] - 1);
  const Eigen::Vector3d c = 0.5 * size;
  // Signed distance (voxels, negative inside) of the bone: a union of simple shapes.
  const auto bone_distance = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = p - c;
    // Ring: an elliptical torus in the xy plane (the pelvic ring).
    const double a = 0.30 * size.x(), b = 0.26 * size.y();
    const double ellipse = std::sqrt(q.x() * q.x() / (a * a) + q.y() * q.y() / (b * b));
    const double ring_radial = (ellipse - 1) * std::min(a, b);
    const double ring = std::hypot(ring_radial, q.z()) - 0.07 * size.y();
    // Two heads (femoral heads) low and to the sides.
    const double head_r = 0.085 * size.y();
    const Eigen::Vector3d h1 =
        q - Eigen::Vector3d(0.22 * size.x(), -0.2 * size.y(), 0.1 * size.z());
    const Eigen::Vector3d h2 =
        q - Eigen::Vector3d(-0.22 * size.x(), -0.2 * size.y(), 0.1 * size.z());
    const double heads = std::min(h1.norm(), h2.norm()) - head_r;
    // A column (the spine) along z at the back of the ring.
    const double column = std::hypot(q.x(), q.y() - 0.34 * size.y()) - 0.06 * size.y();
    return std::min({ring, heads, column});
  };
  const Eigen::Vector3d light = Eigen::Vector3d(0.3, 0.5, 1.0).normalized();
  fill(volume, [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = (p - c).cwiseQuotient(0.47 * size);
    const double body = q.squaredNorm() <= 1 ? 1.0 : 0.0;
    const double d = bone_distance(p);
    const double bone = std::clamp(0.5 - d, 0.0, 1.0);  // steep: over one voxel
    double shade = 0;
    if (bone > 0) {
      constexpr double h = 0.5;
      Eigen::Vector3d normal;
      for (int a = 0; a < 3; ++a) {
        Eigen::Vector3d e = Eigen::Vector3d::Zero();
        e[a] = h;
        normal[a] = bone_distance(p + e) - bone_distance(p - e);
      }
      const double len = normal.norm();
      const double diffuse = len > 0 ? std::max(0.0, normal.dot(light) / len) : 0.0;
      shade = 0.2 + 0.8 * diffuse;
    }
    return grid::RectVolume::Sample{0.01 * body + 6.0 * bone, 0.002 * body + 6.0 * bone * shade};
  });
  return volume;
}

grid::RectVolume cloud_grid_scene(int n) {
  ECHO4D_CHECK(n >= 16);
  grid::RectVolume volume({n, n, n}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  const double top = n - 1;
  const double scale = top / 63.0;  // the layout is defined for 64³ and scales with n
  const double cloud_lo = 24 * scale, cloud_hi = 56 * scale;
  const double sigma_max = 4.0 / (cloud_hi - cloud_lo);
  fill(volume, [&](const Eigen::Vector3d& p) {
    grid::RectVolume::Sample s;
    // The grid: bars along x and along y, every 8 (scaled) samples, 2 thick.
    const double period = 8 * scale;
    const auto on_bar = [&](double v) {
      const double m = std::fmod(v + 1 * scale, period);
      return m < 2 * scale;
    };
    if (p.z() >= 4 * scale && p.z() <= 10 * scale && (on_bar(p.x()) || on_bar(p.y()))) {
      s.sigma = 0.3;
      s.emission = 0.3;
    }
    // The cloud: absorption only, linear in x, soft edges in z.
    s.sigma += sigma_max * (p.x() / top) * smooth_box(p.z(), cloud_lo, cloud_hi, 2 * scale);
    return s;
  });
  return volume;
}

}  // namespace echo4d::recon
