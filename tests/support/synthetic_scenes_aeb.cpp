#include "tests/support/synthetic_scenes_aeb.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "render/util/error.h"

namespace echo4d::recon {
namespace {

struct Atom {
  Eigen::Vector3d centre;
  double radius = 1;  // Gaussian standard deviation, voxels
  double weight = 1;
};

// A uniform double in [0, 1) from mt19937's specified output (std::uniform_real_distribution
// is implementation-defined, so it would make the scene differ between standard libraries).
double unit(std::mt19937& rng) {
  return static_cast<double>(rng()) / 4294967296.0;
}

std::vector<Atom> make_atoms(const Eigen::Vector3d& size) {
  std::mt19937 rng(19930501u);  // any fixed seed; the thesis's year
  std::vector<Atom> atoms;
  const Eigen::Vector3d centre = 0.5 * size;
  const Eigen::Vector3d semi = 0.36 * size;
  // Chains of atoms (a random walk with bond length ~ 1.6 radii), like a folded protein, kept
  // inside an ellipsoid.
  for (int chain = 0; chain < 6; ++chain) {
    Eigen::Vector3d p(centre.x() + semi.x() * (2 * unit(rng) - 1) * 0.6,
                      centre.y() + semi.y() * (2 * unit(rng) - 1) * 0.6,
                      centre.z() + semi.z() * (2 * unit(rng) - 1) * 0.6);
    for (int n = 0; n < 22; ++n) {
      Atom a;
      a.radius = 2.2 + 2.3 * unit(rng);
      a.weight = 0.7 + 0.6 * unit(rng);
      a.centre = p;
      atoms.push_back(a);
      for (int attempt = 0; attempt < 16; ++attempt) {
        const double theta = 2 * M_PI * unit(rng), z = 2 * unit(rng) - 1;
        const Eigen::Vector3d step(std::sqrt(1 - z * z) * std::cos(theta),
                                   std::sqrt(1 - z * z) * std::sin(theta), z);
        const Eigen::Vector3d q = p + 1.6 * a.radius * step;
        if (((q - centre).array() / semi.array()).matrix().squaredNorm() <= 1) {
          p = q;
          break;
        }
      }
    }
  }
  return atoms;
}

}  // namespace

grid::RectVolume electron_density_scene(const std::array<int, 3>& dims) {
  ECHO4D_CHECK(dims[0] >= 8 && dims[1] >= 8 && dims[2] >= 8);
  grid::RectVolume volume(dims, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  // The layout is defined for the thesis's size and scales with the grid.
  const Eigen::Vector3d size(dims[0] - 1, dims[1] - 1, dims[2] - 1);
  const Eigen::Vector3d reference(96, 96, 115);
  const double scale = std::cbrt(size.prod() / reference.prod());
  std::vector<Atom> atoms = make_atoms(reference);
  for (Atom& a : atoms) {
    a.centre = a.centre.cwiseProduct(size).cwiseQuotient(reference);
    a.radius *= scale;
  }
  const Eigen::Vector3d light = Eigen::Vector3d::UnitZ();
  // Density is in [0, ~2]; σ = 0.06 per voxel at density 1 gives optical depths of a few units
  // through the cluster. Emission: gradient magnitude (normalised by a typical atom's edge
  // slope) times ambient + diffuse.
  const double sigma_per_density = 0.06 / scale;
  const double gradient_unit = 1.0 / (3.0 * scale);
  std::vector<double>& sigma = volume.sigma_values();
  std::vector<double>& emission = volume.emission_values();
#pragma omp parallel for schedule(dynamic, 1)
  for (int k = 0; k < dims[2]; ++k) {
    for (int j = 0; j < dims[1]; ++j) {
      for (int i = 0; i < dims[0]; ++i) {
        const Eigen::Vector3d p(i, j, k);
        double rho = 0;
        Eigen::Vector3d gradient = Eigen::Vector3d::Zero();
        for (const Atom& a : atoms) {
          const Eigen::Vector3d d = p - a.centre;
          const double r2 = d.squaredNorm() / (a.radius * a.radius);
          if (r2 > 25) continue;  // beyond 5 standard deviations: below 4e-6
          const double g = a.weight * std::exp(-0.5 * r2);
          rho += g;
          gradient -= g / (a.radius * a.radius) * d;
        }
        const double slope = gradient.norm();
        double shade = 0;
        if (slope > 0) {
          const double diffuse = std::max(0.0, -gradient.dot(light) / slope);  // outward normal
          shade = std::min(1.0, slope / gradient_unit) * (0.15 + 0.85 * diffuse);
        }
        const std::size_t n = volume.index(i, j, k);
        sigma[n] = sigma_per_density * rho;
        emission[n] = 0.08 * shade;
      }
    }
  }
  return volume;
}

}  // namespace echo4d::recon
