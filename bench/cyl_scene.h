// The synthetic cylindrical scene of the cylindrical benchmarks (bench/cyl_bench.cpp,
// bench/cylaeb_bench.cpp): a mapped phase of a thick ellipsoidal "ventricle" shell of echo
// intensity sampled on a cylindrical grid around the probe axis (r <= 31.5 mm, y in [0, 63.5] mm
// at any resolution), then map_echo (Levoy opacity, Phong emission), seen from eye=60,70,80.
#pragma once

#include <algorithm>
#include <cmath>
#include <memory>

#include "recon/cylindrical/cyl_raycast.h"
#include "recon/mapping/echo_mapping.h"
#include "render/camera.h"

namespace echo4d::bench {

// Echo intensity of a thick ellipsoidal shell (semi-axes 14, 22, 12 mm, wall ~4 mm) with a little
// smooth texture, at Cartesian point p; background 0.05.
inline double shell_intensity(const Eigen::Vector3d& p) {
  const Eigen::Vector3d c(1.5, 30, -1.0);
  const Eigen::Vector3d q((p.x() - c.x()) / 14, (p.y() - c.y()) / 22, (p.z() - c.z()) / 12);
  const double distance_mm = (q.norm() - 1) * 14;
  const double wall = std::exp(-0.5 * (distance_mm / 2.0) * (distance_mm / 2.0));
  const double texture = 0.1 * std::sin(0.7 * p.x()) * std::cos(0.5 * p.z() + 0.3 * p.y());
  return std::clamp(0.05 + 0.6 * wall + texture * wall, 0.0, 1.0);
}

struct CylScene {
  grid::CylindricalVolume mapped;
  std::unique_ptr<recon::CylField> field;
  render::Camera camera = render::Camera::perspective({0, 0, 10}, {0, 0, 0}, {0, 1, 0}, 30);
};

// The scene on an nr × ny × nphi grid (64 × 128 × 124 at 0.5 mm is cyl_bench's; 256 × 512 × 124
// the thesis's scale).
inline std::unique_ptr<CylScene> make_shell_scene(int nr, int ny, int nphi) {
  auto scene = std::make_unique<CylScene>();
  grid::CylindricalGrid g;
  g.nr = nr;
  g.ny = ny;
  g.nphi = nphi;
  g.dr = 31.5 / (nr - 1);
  g.y0 = 0;
  g.dy = 63.5 / (ny - 1);
  g.phi0 = 0;
  grid::CylindricalVolume echo(g, {"intensity"});
#pragma omp parallel for schedule(static)
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i)
        echo.at(0, i, j, k) = static_cast<float>(shell_intensity(g.cartesian(i, j, k)));
  for (auto& c : echo.coverage()) c = grid::kMeasured;
  echo.unify_axis();
  scene->mapped = recon::map_echo(echo, recon::EchoMapping{});
  scene->field = std::make_unique<recon::CylField>(scene->mapped);
  scene->camera = render::Camera::parse("eye=60,70,80", recon::cylindrical_bounds(g), 1.0);
  return scene;
}

}  // namespace echo4d::bench
