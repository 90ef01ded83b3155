// Method 1 of the cylindrical comparison (thesis §6): resample a cylindrical σ, ε volume onto a
// rectilinear grid, then render it with any rectilinear renderer. Each rectilinear sample takes
// the trilinear (r, y, φ) value at its position; samples outside the sampled cylinder are empty
// (σ = ε = 0). Not-data samples of the input already carry σ = ε = 0 (map_echo), so every method
// of the comparison renders one and the same continuous model.
#pragma once

#include <cstddef>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "recon/grid/rect_volume.h"

namespace echo4d::recon {

struct ResampleOptions {
  // Rectilinear spacing in mm along x, y, z; 0 means the radial spacing dr (the thesis default).
  double spacing_mm = 0;
};

// The box of the cylinder: x, z in [−R, R] with R = (nr − 1)·dr, y over the sampled depths.
// Sample counts are chosen so the box is covered with the given spacing (rounded up).
grid::RectVolume resample_to_rectilinear(const grid::CylindricalVolume& cyl,
                                         const ResampleOptions& options = {});

// Thesis Fig. 6.5: how many cylindrical samples fall in each rectilinear cell (over-sampled core,
// empty periphery). Returns a histogram: histogram[n] = number of rectilinear cells inside the
// cylinder's box that contain exactly n cylindrical samples (the last bin collects >=).
std::vector<std::size_t> samples_per_cell_histogram(const grid::CylindricalGrid& cyl,
                                                    const grid::RectVolume& rect,
                                                    std::size_t max_bin = 64);

}  // namespace echo4d::recon
