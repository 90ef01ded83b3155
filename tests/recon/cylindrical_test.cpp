// The cylindrical grid type: index <-> world <-> Cartesian maps, periodic φ, trilinear sampling
// against an independently written trilinear formula, coverage of interpolated points, and the
// single-point axis.
#include "recon/grid/cylindrical.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <random>

#include "render/util/error.h"

namespace echo4d::grid {
namespace {

constexpr double kPi = std::numbers::pi;

CylindricalGrid small_grid() {
  CylindricalGrid g;
  g.nr = 7;
  g.ny = 5;
  g.nphi = 12;
  g.dr = 0.9;
  g.y0 = 2.5;
  g.dy = 1.1;
  g.phi0 = 10.0 * kPi / 180.0;
  return g;
}

// A pseudo-random field with values that differ at every sample.
CylindricalVolume random_volume(const CylindricalGrid& g, unsigned seed) {
  CylindricalVolume v(g, {"intensity"});
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (float& x : v.field(0)) x = u(rng);
  return v;
}

TEST(CylindricalGrid, SamplePositionsFollowTheDefinition) {
  const CylindricalGrid g = small_grid();
  for (int k = -3; k < 2 * g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const double r = i * 0.9, y = 2.5 + j * 1.1, phi = g.phi0 + k * 2 * kPi / 12;
        EXPECT_DOUBLE_EQ(g.r(i), r);
        EXPECT_DOUBLE_EQ(g.y(j), y);
        EXPECT_NEAR(g.phi(k), phi, 1e-13);  // k·(2π/n) vs k·2π/n: a few ulps of 4π
        const Eigen::Vector3d xyz = g.cartesian(i, j, k);
        EXPECT_NEAR(xyz.x(), r * std::cos(phi), 1e-12);
        EXPECT_NEAR(xyz.y(), y, 1e-12);
        EXPECT_NEAR(xyz.z(), r * std::sin(phi), 1e-12);
        // World -> index recovers (i, j, k mod nphi) whatever turn φ is given in.
        const Eigen::Vector3d idx = g.to_index(r, y, phi);
        EXPECT_NEAR(idx.x(), i, 1e-12);
        EXPECT_NEAR(idx.y(), j, 1e-12);
        const int kw = ((k % 12) + 12) % 12;
        ASSERT_GE(idx.z(), 0.0);
        ASSERT_LT(idx.z(), 12.0);
        // k = 0 may come back as 12 − 1e-15: the same φ, so compare around the circle.
        double d = idx.z() - kw;
        d -= 12.0 * std::round(d / 12.0);
        EXPECT_NEAR(d, 0.0, 1e-9) << "k=" << k;
        EXPECT_EQ(g.index(i, j, k), g.index(i, j, kw));
        EXPECT_EQ(g.index(i, j, kw), static_cast<std::size_t>(i + 7 * (j + 5 * kw)));
      }
}

TEST(CylindricalGrid, CartesianToCylindricalInvertsTheMap) {
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> u(-50, 50);
  for (int n = 0; n < 1000; ++n) {
    const Eigen::Vector3d p(u(rng), u(rng), u(rng));
    const Eigen::Vector3d c = cylindrical_from_cartesian(p);
    ASSERT_GE(c.z(), 0.0);
    ASSERT_LT(c.z(), 2 * kPi);
    EXPECT_NEAR(c.x() * std::cos(c.z()), p.x(), 1e-12) << "seed 17 case " << n;
    EXPECT_NEAR(c.y(), p.y(), 0);
    EXPECT_NEAR(c.x() * std::sin(c.z()), p.z(), 1e-12) << "seed 17 case " << n;
  }
}

TEST(CylindricalGrid, ToWorldInvertsToIndex) {
  const CylindricalGrid g = small_grid();
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> ur(0, 6), uy(0, 4), up(0, 12);
  for (int n = 0; n < 1000; ++n) {
    const Eigen::Vector3d idx(ur(rng), uy(rng), up(rng));
    const Eigen::Vector3d w = g.to_world(idx);
    const Eigen::Vector3d back = g.to_index(w.x(), w.y(), w.z());
    EXPECT_NEAR(back.x(), idx.x(), 1e-12);
    EXPECT_NEAR(back.y(), idx.y(), 1e-12);
    EXPECT_NEAR(back.z(), idx.z(), 1e-9);
  }
}

TEST(CylindricalGrid, ValidateRejectsBadGrids) {
  CylindricalGrid g = small_grid();
  EXPECT_NO_THROW(g.validate("test"));
  g.nphi = 0;
  EXPECT_THROW(g.validate("test"), InputError);
  g = small_grid();
  g.dr = -1;
  try {
    g.validate("my.nrrd");
    FAIL() << "negative dr accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("my.nrrd"), std::string::npos) << e.what();
  }
  g = small_grid();
  g.dy = std::nan("");
  EXPECT_THROW(g.validate("test"), InputError);
}

// The trilinear interpolant written out independently: the weighted sum of the eight corners.
double trilinear_reference(const CylindricalVolume& v, double ri, double yj, double pk) {
  const CylindricalGrid& g = v.grid();
  const int i0 = std::min(static_cast<int>(std::floor(ri)), g.nr - 2);
  const int j0 = std::min(static_cast<int>(std::floor(yj)), g.ny - 2);
  const int k0 = static_cast<int>(std::floor(pk));
  const double a = ri - i0, b = yj - j0, c = pk - k0;
  double sum = 0;
  for (int dk = 0; dk < 2; ++dk)
    for (int dj = 0; dj < 2; ++dj)
      for (int di = 0; di < 2; ++di) {
        const double w = (di ? a : 1 - a) * (dj ? b : 1 - b) * (dk ? c : 1 - c);
        sum += w * v.at(0, i0 + di, j0 + dj, ((k0 + dk) % g.nphi + g.nphi) % g.nphi);
      }
  return sum;
}

TEST(CylindricalVolume, TrilinearSamplingMatchesTheCornerFormulaWithPhiWrapping) {
  const CylindricalGrid g = small_grid();
  const unsigned seed = 20240501;
  const CylindricalVolume v = random_volume(g, seed);
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ur(0, g.nr - 1), uy(0, g.ny - 1), up(-12, 24);
  for (int n = 0; n < 20000; ++n) {
    const double ri = ur(rng), yj = uy(rng), pk = up(rng);
    ASSERT_NEAR(v.sample(0, ri, yj, pk), trilinear_reference(v, ri, yj, pk), 1e-6)
        << "seed " << seed << " case " << n << " at (" << ri << ", " << yj << ", " << pk << ")";
  }
  // At samples the interpolant is the stored value; on the last r and y samples too.
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) ASSERT_EQ(v.sample(0, i, j, k), v.at(0, i, j, k));
  // Between the last φ sample and the first, the interpolant wraps: index nphi − 0.25 is three
  // quarters of the way from sample nphi − 1 to sample 0.
  const double wrapped = v.sample(0, 2, 1, g.nphi - 0.25);
  EXPECT_NEAR(wrapped, 0.25 * v.at(0, 2, 1, g.nphi - 1) + 0.75 * v.at(0, 2, 1, 0), 1e-6);
}

TEST(CylindricalVolume, SamplingOutsideTheGridIsAnInternalError) {
  const CylindricalVolume v = random_volume(small_grid(), 1);
  EXPECT_THROW(v.sample(0, -0.1, 1, 1), InternalError);
  EXPECT_THROW(v.sample(0, 6.01, 1, 1), InternalError);
  EXPECT_THROW(v.sample(0, 1, 4.5, 1), InternalError);
  EXPECT_FALSE(v.grid().contains_index(1, -1e-9));
}

TEST(CylindricalVolume, CoveredNeedsEveryCornerWithWeight) {
  const CylindricalGrid g = small_grid();
  CylindricalVolume v(g, {"intensity"});
  std::fill(v.coverage().begin(), v.coverage().end(), kMeasured);
  v.coverage()[g.index(3, 2, 5)] = kNotData;
  EXPECT_FALSE(v.covered(3, 2, 5));
  EXPECT_FALSE(v.covered(2.5, 1.5, 4.5));   // a cell with the hole as a corner
  EXPECT_FALSE(v.covered(3.0, 2.0, 5.25));  // on the hole's r and y, between φ samples
  EXPECT_TRUE(v.covered(2.0, 2.0, 5.0));    // the neighbour sample itself
  EXPECT_TRUE(v.covered(2.5, 2.0, 6.0));    // weight 0 on the hole's φ
  EXPECT_FALSE(v.covered(3.5, 2.5, 5.5));
  EXPECT_TRUE(v.covered(4.0, 3.0, 6.0));
  v.coverage()[g.index(0, 0, 0)] = kGapFilled;  // gap fills are data
  EXPECT_TRUE(v.covered(0.25, 0.25, 11.5));
  EXPECT_FALSE(v.covered(-0.5, 1, 1));
}

TEST(CylindricalVolume, UnifyAxisAveragesTheMeasuredSlices) {
  const CylindricalGrid g = small_grid();
  CylindricalVolume v = random_volume(g, 5);
  // Row j = 1: half of the φ samples measured, some gap-filled, some not data.
  double sum = 0;
  int count = 0;
  for (int k = 0; k < g.nphi; ++k) {
    const std::uint8_t c = k % 3 == 0 ? kMeasured : (k % 3 == 1 ? kGapFilled : kNotData);
    v.coverage()[g.index(0, 1, k)] = c;
    if (c == kMeasured) {
      sum += v.at(0, 0, 1, k);
      ++count;
    }
  }
  // Row j = 2: only gap fills.
  double gap_sum = 0;
  for (int k = 0; k < g.nphi; ++k) {
    v.coverage()[g.index(0, 2, k)] = kGapFilled;
    gap_sum += v.at(0, 0, 2, k);
  }
  const float beyond_axis = v.at(0, 1, 1, 3);
  v.unify_axis();
  for (int k = 0; k < g.nphi; ++k) {
    EXPECT_NEAR(v.at(0, 0, 1, k), sum / count, 1e-6);
    EXPECT_EQ(v.coverage_at(0, 1, k), kMeasured);
    EXPECT_NEAR(v.at(0, 0, 2, k), gap_sum / g.nphi, 1e-6);
    EXPECT_EQ(v.coverage_at(0, 2, k), kGapFilled);
    EXPECT_EQ(v.coverage_at(0, 0, k), kNotData);
  }
  EXPECT_EQ(v.at(0, 1, 1, 3), beyond_axis);  // only r = 0 changes
}

TEST(CylindricalVolume, FieldsByName) {
  CylindricalVolume v(small_grid(), {"absorption", "emission"});
  EXPECT_EQ(v.field_count(), 2);
  EXPECT_EQ(v.field_index("emission"), 1);
  try {
    v.field_index("intensity");
    FAIL();
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("absorption,emission"), std::string::npos) << e.what();
  }
  v.at(1, 2, 3, 4) = 7.0f;
  EXPECT_EQ(v.field(1)[v.grid().index(2, 3, 4)], 7.0f);
  EXPECT_EQ(v.field(0)[v.grid().index(2, 3, 4)], 0.0f);
}

}  // namespace
}  // namespace echo4d::grid
