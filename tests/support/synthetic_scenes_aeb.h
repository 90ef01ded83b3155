// Issue 5's scene 3: a blobby, electron-density-like field (the thesis's SOD enzyme map was
// 97×97×116) — a cluster of Gaussian "atoms" — with absorption proportional to the density and
// gradient-shaded emission (Lambertian diffuse of the density's outward normal, lit from the
// default camera's side +z, weighted by the gradient magnitude so that the blobs' surfaces
// glow). Absorption is low enough that rays penetrate deep into the cluster and high enough that
// few keep any transparency through its core. Deterministic (a fixed-seed mt19937, whose output
// the C++ standard specifies), unit spacing, origin 0.
#pragma once

#include <array>

#include "recon/grid/rect_volume.h"

namespace echo4d::recon {

grid::RectVolume electron_density_scene(const std::array<int, 3>& dims = {97, 97, 116});

}  // namespace echo4d::recon
