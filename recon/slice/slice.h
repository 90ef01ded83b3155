// Slice planes (MPR) through a study's cylindrical volume, sampled from the volume's own model
// (trilinear in (r, y, φ), φ periodic), never from a resampled grid (issue 16). A pixel whose
// trilinear stencil touches a not-data sample, or that lies outside the grid, is "no data":
// it is reported as such and never shown as black tissue.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <cstdint>
#include <string>
#include <vector>

#include "recon/grid/cylindrical.h"

namespace echo4d::slice {

// A rectangle in the study's Cartesian frame (mm; x = r cos φ, y = depth, z = r sin φ): pixel
// (px, py) of a W x H image is centred at corner + (px + ½)·pixel_mm·u + (py + ½)·pixel_mm·v.
// u and v are orthonormal; the image's rows run along +v (for planes containing the probe axis,
// +v is depth, so the image reads like the acquired slices).
struct SlicePlane {
  Eigen::Vector3d corner = Eigen::Vector3d::Zero();
  Eigen::Vector3d u = Eigen::Vector3d::UnitX(), v = Eigen::Vector3d::UnitY();
  double pixel_mm = 1.0;
  Eigen::Vector3d normal() const { return u.cross(v); }
};

// The three orthogonal planes through `centre`: axial (y = centre.y, across the probe axis; u = x,
// v = z), sagittal (z = centre.z; u = x, v = y) and coronal (x = centre.x; u = z, v = y).
enum class NamedPlane { axial, sagittal, coronal };
// Parses "axial", "sagittal", "coronal"; InputError otherwise.
NamedPlane parse_named_plane(const std::string& name);

// The default centre: on the probe axis at mid-depth of the grid.
Eigen::Vector3d default_centre(const grid::CylindricalGrid& g);

// A W x H image of the named plane through `centre`, or of the plane a·x + b·y + c·z = d
// (`abcd`; InputError if (a, b, c) is zero), framed to the grid's bounding box (its projection on
// the plane), square pixels, centred. InputError for a size below 1 x 1.
SlicePlane frame_named(const grid::CylindricalGrid& g, NamedPlane plane,
                       const Eigen::Vector3d& centre, int width, int height);
SlicePlane frame_general(const grid::CylindricalGrid& g, const Eigen::Vector4d& abcd, int width,
                         int height);

// The acquired slice nearest to rotation angle `angle_deg`: the plane through the probe axis at
// the grid's φ sample nearest to it (modulo 180°, since one scan plane covers φ and φ + 180°).
// Columns run along (cos φ_k, 0, sin φ_k), so the right half of the image is the samples at φ_k
// and the left half those at φ_k + 180°, rows along depth; on those samples the volume's model
// has no φ interpolation, so the image shows the sorted samples themselves (bilinear in r, y).
// `snapped_deg` receives φ_k in degrees.
SlicePlane frame_acquired(const grid::CylindricalGrid& g, double angle_deg, int width, int height,
                          double* snapped_deg = nullptr);

struct SliceImage {
  int width = 0, height = 0;
  std::vector<float> value;        // row-major; 0 where there is no data
  std::vector<std::uint8_t> data;  // 1 where value is the volume's, 0 for no data
  long no_data_pixels() const;
};

// Samples field `field` of `volume` on the plane's W x H pixels.
SliceImage sample_slice(const grid::CylindricalVolume& volume, int field, const SlicePlane& plane,
                        int width, int height);

}  // namespace echo4d::slice
