// recon/measure/cavity: the cylindrical cell volumes tile the grid's cylinder exactly, a dark
// sphere measures its closed-form volume, regions connect across the axis, holes are filled and
// the ejection fraction is (EDV - ESV) / EDV.
#include "recon/measure/cavity.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "render/util/error.h"

namespace echo4d::measure {
namespace {

grid::CylindricalGrid test_grid(int nr, int ny, int nphi, double dr, double dy) {
  grid::CylindricalGrid g;
  g.nr = nr, g.ny = ny, g.nphi = nphi, g.dr = dr, g.dy = dy, g.y0 = 10.0, g.phi0 = 0.3;
  return g;
}

// Intensity 0.05 inside the ball |p - c| < R, 0.4 outside, multiplied by a seeded speckle in
// [0.5, 1.5]; every sample data.
grid::CylindricalVolume ball(const grid::CylindricalGrid& g, const Eigen::Vector3d& c, double R,
                             unsigned seed) {
  grid::CylindricalVolume v(g, {"intensity"});
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> speckle(0.5, 1.5);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const double base = (g.cartesian(i, j, k) - c).norm() < R ? 0.05 : 0.4;
        v.at(0, i, j, k) = static_cast<float>(base * speckle(rng));
        v.coverage()[g.index(i, j, k)] = grid::kMeasured;
      }
  v.unify_axis();
  return v;
}

TEST(Cavity, CellVolumesTileTheCylinderExactly) {
  for (const auto& g : {test_grid(5, 4, 6, 1.0, 0.5), test_grid(40, 31, 64, 0.7, 0.9)}) {
    double sum = 0;
    for (int k = 0; k < g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i) sum += cell_volume_mm3(g, i, j);
    const double r = g.r(g.nr - 1), h = g.y(g.ny - 1) - g.y0;
    EXPECT_NEAR(sum, std::numbers::pi * r * r * h, 1e-9 * sum);
  }
}

TEST(Cavity, ADarkBallOnTheAxisMeasuresItsVolume) {
  const grid::CylindricalGrid g = test_grid(30, 60, 48, 0.5, 0.5);
  for (unsigned seed : {1u, 2u, 3u}) {
    const Eigen::Vector3d c(0.0, 25.0, 0.0);
    const double R = 9.0;
    const CavityMeasure m = measure_cavity(ball(g, c, R, seed), 0, 0.1, c);
    const double exact_ml = 4.0 / 3.0 * std::numbers::pi * R * R * R / 1000.0;
    EXPECT_NEAR(m.volume_ml, exact_ml, 0.03 * exact_ml) << "seed " << seed;
    EXPECT_EQ(m.no_data_border, 0);
  }
}

TEST(Cavity, ABallAroundTheAxisOffCentreMeasuresItsVolume) {
  // Centred 3 mm off the axis, radius 6: the region spans the axis samples and both sides of it.
  const grid::CylindricalGrid g = test_grid(30, 40, 48, 0.5, 0.5);
  const Eigen::Vector3d c(3.0, 20.0, 0.0);
  const double R = 6.0;
  // Seeded on the far side of the axis from the centre.
  const CavityMeasure m = measure_cavity(ball(g, c, R, 7), 0, 0.1, Eigen::Vector3d(-2.0, 20.0, 0));
  const double exact_ml = 4.0 / 3.0 * std::numbers::pi * R * R * R / 1000.0;
  EXPECT_NEAR(m.volume_ml, exact_ml, 0.04 * exact_ml);
}

TEST(Cavity, BrightInclusionsInsideAreFilled) {
  const grid::CylindricalGrid g = test_grid(30, 60, 48, 0.5, 0.5);
  const Eigen::Vector3d c(0.0, 25.0, 0.0);
  grid::CylindricalVolume v = ball(g, c, 9.0, 4);
  const CavityMeasure clean = measure_cavity(v, 0, 0.1, c);
  // A bright leaflet-like slab inside the ball, away from the seed.
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        if ((p - c).norm() < 6.0 && std::abs(p.y() - 29.0) < 1.0) v.at(0, i, j, k) = 0.9f;
      }
  EXPECT_NEAR(measure_cavity(v, 0, 0.1, c).volume_ml, clean.volume_ml, 0.01 * clean.volume_ml);
}

TEST(Cavity, BadSeedsAreClearErrors) {
  const grid::CylindricalGrid g = test_grid(30, 60, 48, 0.5, 0.5);
  grid::CylindricalVolume v = ball(g, Eigen::Vector3d(0, 25, 0), 9.0, 5);
  EXPECT_THROW(measure_cavity(v, 0, 0.1, Eigen::Vector3d(0, 500, 0)), InputError);
  EXPECT_THROW(measure_cavity(v, 0, 0.1, Eigen::Vector3d(12, 25, 0)), InputError);  // bright
  v.coverage()[g.index(0, 30, 0)] = grid::kNotData;
  for (int k = 0; k < g.nphi; ++k) v.coverage()[g.index(0, 30, k)] = grid::kNotData;
  EXPECT_THROW(measure_cavity(v, 0, 0.1, Eigen::Vector3d(0, 25, 0)), InputError);
}

TEST(Cavity, EjectionFractionOfTheLargestAndSmallestPhase) {
  const std::vector<double> v{120, 90, 50, 48, 70, 110};
  const EjectionFraction e = ejection_fraction(v);
  EXPECT_EQ(e.ed_phase, 0);
  EXPECT_EQ(e.es_phase, 3);
  EXPECT_DOUBLE_EQ(e.ef, (120.0 - 48.0) / 120.0);
  EXPECT_THROW(ejection_fraction(std::vector<double>{}), InputError);
  EXPECT_THROW(ejection_fraction(std::vector<double>{0, 0}), InputError);
}

}  // namespace
}  // namespace echo4d::measure
