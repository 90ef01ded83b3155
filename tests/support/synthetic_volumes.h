// Small deterministic σ, ε volumes with known structure, for tests and benchmarks. Every
// generator depends only on its arguments (no global random state), so a test or benchmark
// can rebuild exactly the same data anywhere.
#pragma once

#include <Eigen/Core>
#include <array>

#include "recon/grid/rect_volume.h"

namespace echo4d::recon {

// σ and ε the same at every sample.
grid::RectVolume constant_volume(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
                                 const Eigen::Vector3d& spacing, double sigma, double emission);

// σ(x) = sigma0 + sigma_gradient·(x − origin), ε(x) = emission0 + emission_gradient·(x − origin)
// (world units). Trilinear interpolation reproduces a linear function exactly, so the
// interpolated field is this linear field everywhere in the box. Throws InputError if either
// would be negative somewhere in the box.
grid::RectVolume linear_volume(const std::array<int, 3>& dims, const Eigen::Vector3d& origin,
                               const Eigen::Vector3d& spacing, double sigma0,
                               const Eigen::Vector3d& sigma_gradient, double emission0,
                               const Eigen::Vector3d& emission_gradient);

// A CT-like phantom for thesis Fig. 4.13 (the thesis's pelvis was 192×112×73): a weakly
// absorbing, faint soft-tissue ellipsoid around "bone" — a ring, two heads and a column — whose
// surface is steep (σ rises from tissue to 6 per voxel over one voxel: bone is opaque within
// a fraction of a voxel, like classified CT). Bone emission
// is Phong-like diffuse shading of the bone's distance-field normal, lit from the default
// camera's side (+z), as the thesis shaded its CT data. Unit spacing, origin 0.
grid::RectVolume ct_phantom(const std::array<int, 3>& dims = {192, 112, 73});

// Issue 5's scene 1 (thesis §5.2 cloud-in-front-of-grid), 64³ by default, unit spacing: a
// uniformly emissive grid of bars (every 8 samples along x and y, 2 samples thick) in the slab
// z ∈ [4, 10], behind — for the default camera, which looks along −z from +z — a purely
// absorbing cloud in z ∈ [24, 56] whose density rises linearly with x, from 0 at x = 0 to an
// optical depth of about 4 through the slab at the far side.
grid::RectVolume cloud_grid_scene(int n = 64);

}  // namespace echo4d::recon
