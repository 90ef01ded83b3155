// recon/slice: pixels land where the plane says (a field bilinear in (r, y) is reproduced exactly
// by the volume's trilinear model, so any misplaced pixel shows), named and general planes are
// framed on the grid, and no-data sectors show as no data.
#include "recon/slice/slice.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "render/util/error.h"

namespace echo4d::slice {
namespace {

constexpr double kA = 0.1, kB = 0.02, kC = 0.005;  // f = A + B r + C y

grid::CylindricalVolume bilinear_volume(int no_data_from_k = -1, int no_data_to_k = -1) {
  grid::CylindricalGrid g;
  g.nr = 21, g.ny = 31, g.nphi = 36, g.dr = 1.5, g.y0 = 2.0, g.dy = 2.0, g.phi0 = 0.0;
  grid::CylindricalVolume v(g, {"intensity"});
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        v.at(0, i, j, k) = static_cast<float>(kA + kB * g.r(i) + kC * g.y(j));
        const bool hole = k >= no_data_from_k && k <= no_data_to_k && i > 0;
        v.coverage()[g.index(i, j, k)] = hole ? grid::kNotData : grid::kMeasured;
      }
  return v;
}

Eigen::Vector3d pixel_centre(const SlicePlane& p, int x, int y) {
  return p.corner + (x + 0.5) * p.pixel_mm * p.u + (y + 0.5) * p.pixel_mm * p.v;
}

void expect_exact_field(const grid::CylindricalVolume& v, const SlicePlane& plane, int w, int h) {
  const SliceImage s = sample_slice(v, 0, plane, w, h);
  const grid::CylindricalGrid& g = v.grid();
  long inside = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector3d p = pixel_centre(plane, x, y);
      const double r = std::hypot(p.x(), p.z());
      const bool in_grid = r <= g.r(g.nr - 1) && p.y() >= g.y0 && p.y() <= g.y(g.ny - 1);
      const std::size_t at = static_cast<std::size_t>(y * w + x);
      ASSERT_EQ(s.data[at], in_grid ? 1 : 0) << x << "," << y;
      if (!in_grid) continue;
      ++inside;
      EXPECT_NEAR(s.value[at], kA + kB * r + kC * p.y(), 2e-6) << x << "," << y;
    }
  EXPECT_GT(inside, w * h / 4);
}

TEST(Slice, NamedPlanesReproduceAFieldBilinearInRAndY) {
  const grid::CylindricalVolume v = bilinear_volume();
  const Eigen::Vector3d centre(4.0, 30.0, -6.0);
  for (NamedPlane plane : {NamedPlane::axial, NamedPlane::sagittal, NamedPlane::coronal})
    expect_exact_field(v, frame_named(v.grid(), plane, centre, 97, 64), 97, 64);
  // The named planes lie where they say.
  const SlicePlane axial = frame_named(v.grid(), NamedPlane::axial, centre, 50, 50);
  EXPECT_NEAR(pixel_centre(axial, 7, 9).y(), 30.0, 1e-12);
  const SlicePlane sagittal = frame_named(v.grid(), NamedPlane::sagittal, centre, 50, 50);
  EXPECT_NEAR(pixel_centre(sagittal, 7, 9).z(), -6.0, 1e-12);
  const SlicePlane coronal = frame_named(v.grid(), NamedPlane::coronal, centre, 50, 50);
  EXPECT_NEAR(pixel_centre(coronal, 7, 9).x(), 4.0, 1e-12);
}

TEST(Slice, AnObliquePlaneLiesOnItsEquationAndReproducesTheField) {
  const grid::CylindricalVolume v = bilinear_volume();
  const Eigen::Vector4d abcd(1.0, 2.0, -0.5, 40.0);
  const SlicePlane plane = frame_general(v.grid(), abcd, 80, 120);
  for (int y : {0, 60, 119})
    for (int x : {0, 40, 79})
      EXPECT_NEAR(abcd.head<3>().dot(pixel_centre(plane, x, y)), abcd[3], 1e-9);
  EXPECT_NEAR(plane.u.dot(plane.v), 0.0, 1e-15);
  expect_exact_field(v, plane, 80, 120);
  EXPECT_THROW(frame_general(v.grid(), Eigen::Vector4d(0, 0, 0, 1), 10, 10), InputError);
}

TEST(Slice, ANoDataSectorShowsAsNoData) {
  // Samples k = 9..17 (φ = 90° to 170°, 10° apart) are not data: a pixel whose trilinear stencil
  // touches one of them, φ strictly between 80° and 180°, shows no data; the others show data.
  const grid::CylindricalVolume v = bilinear_volume(9, 17);
  const int w = 120, h = 120;
  const SlicePlane plane =
      frame_named(v.grid(), NamedPlane::axial, Eigen::Vector3d(0, 30, 0), w, h);
  const SliceImage s = sample_slice(v, 0, plane, w, h);
  long checked_hole = 0, checked_data = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const Eigen::Vector3d p = pixel_centre(plane, x, y);
      const double r = std::hypot(p.x(), p.z());
      if (r < 3.0 || r > 28.0) continue;
      double deg = std::atan2(p.z(), p.x()) * 180 / std::numbers::pi;
      if (deg < 0) deg += 360;
      const std::size_t at = static_cast<std::size_t>(y * w + x);
      if (deg > 81 && deg < 179) {
        EXPECT_EQ(s.data[at], 0) << deg;
        EXPECT_EQ(s.value[at], 0.0f);
        ++checked_hole;
      } else if (deg > 181 || deg < 79) {
        EXPECT_EQ(s.data[at], 1) << deg;
        ++checked_data;
      }
    }
  EXPECT_GT(checked_hole, 500);
  EXPECT_GT(checked_data, 3000);
}

// The acquired slice nearest to an angle is the plane through the axis at that grid φ, both
// halves: with a field that is the sample's k, its right half shows k and its left k + nphi/2,
// exactly (no φ interpolation on a sample's own plane), and the angle snaps modulo 180°.
TEST(Slice, TheAcquiredSliceShowsTheSamplesOfItsAngle) {
  grid::CylindricalGrid g;
  g.nr = 11, g.ny = 9, g.nphi = 24, g.dr = 2.0, g.y0 = 5.0, g.dy = 3.0, g.phi0 = 0.1;
  grid::CylindricalVolume v(g, {"intensity"});
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        v.at(0, i, j, k) = static_cast<float>(i == 0 ? 100 : k);  // the axis: one value
        v.coverage()[g.index(i, j, k)] = grid::kMeasured;
      }
  const double dphi_deg = 15.0, phi0_deg = 0.1 * 180 / std::numbers::pi;
  for (const double asked : {phi0_deg + 3 * dphi_deg + 4.0, phi0_deg + 15 * dphi_deg - 2.0,
                             phi0_deg + 3 * dphi_deg + 184.0}) {
    double snapped = 0;
    const int w = 44, h = 24;
    const SlicePlane plane = frame_acquired(g, asked, w, h, &snapped);
    const int k = static_cast<int>(std::lround((snapped - phi0_deg) / dphi_deg));
    EXPECT_LE(std::fabs(std::remainder(snapped - asked, 180.0)), 7.5 + 1e-9) << asked;
    const SliceImage s = sample_slice(v, 0, plane, w, h);
    long right = 0, left = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        const Eigen::Vector3d p = pixel_centre(plane, x, y);
        const double r = std::hypot(p.x(), p.z());
        const std::size_t at = static_cast<std::size_t>(y * w + x);
        if (r < g.dr || !s.data[at]) continue;  // the axis cells mix in the axis value
        const bool on_right = (p - Eigen::Vector3d(0, p.y(), 0)).dot(plane.u) > 0;
        EXPECT_EQ(s.value[at], static_cast<float>(on_right ? k : (k + g.nphi / 2) % g.nphi))
            << asked << " " << x << "," << y;
        ++(on_right ? right : left);
      }
    EXPECT_GT(right, 200);
    EXPECT_GT(left, 200);
  }
}

}  // namespace
}  // namespace echo4d::slice
