// Cavity volume and ejection fraction on a study's own cylindrical grid (issue 16): the number a
// clinician reads off a 4D echo. The cavity is the connected region of data samples darker than
// an echo level, grown from a seed inside it; each sample counts with its true cylindrical cell
// volume, so no resampling error enters the number.
#pragma once

#include <Eigen/Core>
#include <span>
#include <vector>

#include "recon/grid/cylindrical.h"

namespace echo4d::measure {

// The volume (mm³) of sample (i, j, k)'s cell: r ∈ [r_i − Δr/2, r_i + Δr/2] and y ∈ [y_j − Δy/2,
// y_j + Δy/2], both clipped to the grid, and φ ∈ [φ_k − Δφ/2, φ_k + Δφ/2], i.e.
// (r_hi² − r_lo²)/2 · Δφ · (y_hi − y_lo). The axis sample (i = 0) is one point stored once per k,
// so each copy gets its wedge of the disc r < Δr/2; the cells tile the grid's cylinder exactly.
double cell_volume_mm3(const grid::CylindricalGrid& g, int i, int j);

// The default echo level of the cavity: between blood and the tissue around the ventricle (0.05
// and 0.18 in the phantom), not the classification's 0.35, which the surrounding tissue is also
// below (docs/formats.md, "Cavity volumes").
inline constexpr double kDefaultCavityLevel = 0.08;

// The default seed: on the probe axis at mid-depth of the grid (the cavity of a ventricle imaged
// along its long axis), in the study's Cartesian frame (x = r cos φ, y = depth, z = r sin φ).
Eigen::Vector3d default_seed_mm(const grid::CylindricalGrid& g);

struct CavityMeasure {
  double volume_ml = 0;          // the region's volume
  long samples = 0;              // samples in the region
  long no_data_border = 0;       // not-data samples next to the region (excluded from it)
  double no_data_border_ml = 0;  // their cells' volume: how much the region might miss
};

// The cavity: the connected region (6-neighbour in (i, j, k), φ periodic, every copy of an axis
// sample one point) of data samples whose despeckled field `field` (the median of each 3 x 3 x 3
// neighbourhood) is below `level`, grown from the sample nearest to `seed_mm`, with the holes it
// encloses filled (bright speckle, a valve leaflet). Throws InputError when the seed lies outside
// the grid, on a not-data sample, or on a sample at or above the level (the message gives its
// value).
CavityMeasure measure_cavity(const grid::CylindricalVolume& volume, int field, double level,
                             const Eigen::Vector3d& seed_mm);

struct EjectionFraction {
  int ed_phase = 0, es_phase = 0;  // the phases of the largest and smallest volume
  double edv_ml = 0, esv_ml = 0;
  double ef = 0;  // (EDV − ESV) / EDV, a fraction
};
// End-diastolic and end-systolic volumes (the largest and smallest of the phases) and the
// ejection fraction. Requires at least one volume and a positive EDV (InputError otherwise).
EjectionFraction ejection_fraction(std::span<const double> volumes_ml);

}  // namespace echo4d::measure
