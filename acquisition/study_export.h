// Export of a sorted study as a ParaView time series, so a user can check the geometry: one
// structured grid (.vts) per phase at the samples' Cartesian points x = r cos φ, y, z = r sin φ,
// carrying every field and the coverage mask, and a .pvd collection naming them by phase time.
#pragma once

#include <filesystem>

#include "acquisition/study.h"

namespace echo4d::acquisition {

// Writes out_dir/study.pvd and out_dir/phase_NN.vts atomically (the folder appears complete or
// not at all). The φ axis gets one extra layer, a copy of k = 0 at φ0 + 2π, so the cells close the
// cylinder without a seam; the grid's dimensions are therefore (nr, ny, nphi + 1). An existing
// out_dir is replaced only if it is an earlier export (holds study.pvd).
void export_pvd(const Study& study, const std::filesystem::path& out_dir);

}  // namespace echo4d::acquisition
