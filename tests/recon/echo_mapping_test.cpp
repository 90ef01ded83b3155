// Echo mapping and cylindrical resampling against closed forms: linear Cartesian fields have
// known gradients, linear (r, y) fields are reproduced exactly by trilinear interpolation, and
// Levoy's opacity of a linear ramp is a tent of known width.
#include "recon/mapping/echo_mapping.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "recon/resample/cyl_resample.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

grid::CylindricalGrid test_grid(int nphi = 48) {
  grid::CylindricalGrid g;
  g.nr = 20;
  g.ny = 16;
  g.nphi = nphi;
  g.dr = 0.8;
  g.y0 = 3.0;
  g.dy = 0.8;
  g.phi0 = 0.1;
  return g;
}

// A volume whose field 0 is f(x, y, z) at every sample, fully covered.
template <class F>
grid::CylindricalVolume volume_of(const grid::CylindricalGrid& g, std::vector<std::string> names,
                                  F f) {
  grid::CylindricalVolume v(g, std::move(names));
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        for (int field = 0; field < v.field_count(); ++field)
          v.at(field, i, j, k) = static_cast<float>(f(p, field));
        v.coverage()[g.index(i, j, k)] = grid::kMeasured;
      }
  return v;
}

TEST(CylindricalGradient, LinearFieldRadialAndAxialPartsExactTangentialWithinDphiSquared) {
  const grid::CylindricalGrid g = test_grid();
  const Eigen::Vector3d a(0.7, -0.4, 1.3);
  auto v = volume_of(g, {"f"}, [&](const Eigen::Vector3d& p, int) { return a.dot(p); });
  // Central differences in φ of r·cos φ shrink the tangential part by sin(Δφ)/Δφ exactly.
  const double dphi = g.dphi();
  const double shrink = std::sin(dphi) / dphi;
  for (int k = 0; k < g.nphi; k += 5)
    for (int j = 1; j < g.ny - 1; j += 3)
      for (int i = 0; i < g.nr - 1; i += 2) {
        const Eigen::Vector3d grad = cylindrical_gradient(v, 0, i, j, k);
        if (i == 0) {
          // The ring fit at the axis is exact for a linear field (float storage aside).
          EXPECT_NEAR((grad - a).norm(), 0.0, 1e-5) << "axis j=" << j << " k=" << k;
          continue;
        }
        const double p = g.phi(k);
        const Eigen::Vector3d radial(std::cos(p), 0, std::sin(p)),
            tangential(-std::sin(p), 0, std::cos(p));
        EXPECT_NEAR(grad.dot(radial), a.dot(radial), 1e-5);
        EXPECT_NEAR(grad.y(), a.y(), 1e-5);
        EXPECT_NEAR(grad.dot(tangential), a.dot(tangential) * shrink, 1e-5);
      }
}

TEST(CylindricalGradient, AxisGradientIdenticalForEveryK) {
  const grid::CylindricalGrid g = test_grid(24);
  auto v = volume_of(g, {"f"}, [](const Eigen::Vector3d& p, int) {
    return std::sin(0.3 * p.x()) + 0.1 * p.y() * p.z();
  });
  v.unify_axis();
  const Eigen::Vector3d g0 = cylindrical_gradient(v, 0, 0, 5, 0);
  for (int k = 1; k < g.nphi; ++k) EXPECT_EQ(cylindrical_gradient(v, 0, 0, 5, k), g0);
}

TEST(EchoMapping, LevoyOpacityOfLinearRampIsTentOfShellWidth) {
  // Intensity (0..1) = level + s·x: |∇f| = s per mm, so the
  // opacity is 1 − |x|/w inside |x| < w and 0 outside, and σ = opacity·(−ln T / d).
  const grid::CylindricalGrid g = test_grid();
  EchoMapping m;
  m.smoothing_passes = 0;
  m.level = 0.5;
  m.shell_width_mm = 3.0;
  m.transparency = 0.2;
  m.thickness_mm = 2.0;
  m.ambient = 1.0;
  m.diffuse = 0.0;
  const double s = 0.02;
  auto echo =
      volume_of(g, {"intensity"}, [&](const Eigen::Vector3d& p, int) { return 0.5 + s * p.x(); });
  const grid::CylindricalVolume out = map_echo(echo, m);
  const double sigma_max = -std::log(0.2) / 2.0;
  int inside = 0;
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 1; j < g.ny - 1; ++j)
      for (int i = 1; i < g.nr - 1; ++i) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        // The tangential difference underestimates |∇f| by at most the factor sin(Δφ)/Δφ,
        // which narrows the tent by the same relative amount: allow that in the expectation.
        const double tent = std::max(0.0, 1.0 - std::fabs(p.x()) / 3.0);
        const double sigma = out.at(0, i, j, k);
        EXPECT_NEAR(sigma, tent * sigma_max, 0.01 * sigma_max + 1e-6) << i << "," << j << "," << k;
        EXPECT_NEAR(out.at(1, i, j, k), sigma, 1e-6);  // ambient 1: ε = σ
        inside += tent > 0;
      }
  EXPECT_GT(inside, 100);  // the tent is really sampled
}

TEST(EchoMapping, NotDataStaysEmptyAndCoverageIsKept) {
  const grid::CylindricalGrid g = test_grid();
  auto echo = volume_of(g, {"intensity"}, [](const Eigen::Vector3d&, int) { return 0.375; });
  echo.coverage()[g.index(5, 5, 5)] = grid::kNotData;
  EchoMapping m;
  m.smoothing_passes = 0;
  m.level = 0.375;  // every sample on the level set: opacity 1 where data
  const auto out = map_echo(echo, m);
  EXPECT_EQ(out.coverage()[g.index(5, 5, 5)], grid::kNotData);
  EXPECT_EQ(out.at(0, 5, 5, 5), 0.0f);
  EXPECT_GT(out.at(0, 6, 5, 5), 0.0f);
}

// A ramp along the probe axis has the surface normal ±y everywhere (central differences along y
// are exact for it). Shading then has closed forms: the diffuse term is |n·l|, the specular term
// |n·h|^shininess with h between the light and the camera's view direction.
TEST(EchoMapping, ViewerFixedLightsTurnWithTheCameraObjectLightsDoNot) {
  const grid::CylindricalGrid g = test_grid();
  const double s = 0.02, y_mid = g.y(g.ny / 2);
  auto echo = volume_of(g, {"intensity"},
                        [&](const Eigen::Vector3d& p, int) { return 0.5 + s * (p.y() - y_mid); });
  EchoMapping m;
  m.smoothing_passes = 0;
  m.level = 0.5;
  m.shell_width_mm = 4.0;
  m.ambient = 0.25;
  m.diffuse = 0.5;
  // Looking down the probe axis (along −y), and from the side (along −z).
  const render::Camera down = render::Camera::perspective({0, 40, 0}, {0, 0, 0}, {1, 0, 0}, 30);
  const render::Camera side = render::Camera::perspective({0, 0, 40}, {0, 0, 0}, {0, 1, 0}, 30);
  auto ratio = [&](const EchoMapping& mapping) {  // ε/σ at an interior sample on the level
    const grid::CylindricalVolume out = map_echo(echo, mapping);
    const int i = 5, j = g.ny / 2, k = 7;
    EXPECT_GT(out.at(0, i, j, k), 0.0f);
    return double(out.at(1, i, j, k)) / out.at(0, i, j, k);
  };
  // A headlight: full diffuse light looking along the normal, none from the side.
  m.light_frame = LightFrame::viewer;
  m.light = Eigen::Vector3d(0, 0, 1);
  EXPECT_NEAR(ratio(m.for_view(down)), 0.75, 1e-6);
  EXPECT_NEAR(ratio(m.for_view(side)), 0.25, 1e-6);
  // A light from the camera's right: down's right is forward × up = (0,−1,0) × (1,0,0) = (0,0,1),
  // perpendicular to the normal.
  m.light = Eigen::Vector3d(1, 0, 0);
  EXPECT_NEAR(ratio(m.for_view(down)), 0.25, 1e-6);
  // Fixed to the object along +y: the same shading from both views.
  m.light_frame = LightFrame::object;
  m.light = Eigen::Vector3d(0, 1, 0);
  EXPECT_NEAR(ratio(m.for_view(down)), 0.75, 1e-6);
  EXPECT_NEAR(ratio(m.for_view(side)), 0.75, 1e-6);
  // ...but the specular highlight follows the view: h = l (looking down), h = (l + z)/√2 (side).
  m.diffuse = 0;
  m.specular = 0.5;
  m.shininess = 3;
  EXPECT_NEAR(ratio(m.for_view(down)), 0.25 + 0.5, 1e-6);
  EXPECT_NEAR(ratio(m.for_view(side)), 0.25 + 0.5 * std::pow(std::sqrt(0.5), 3), 1e-6);
}

// Speckle reduction keeps its width in millimetres: n passes of [1 2 1]/4 spread a single
// bright sample into a binomial of variance n/2 samples², so on a grid twice as fine along y the
// scaled passes give the same variance in mm² (exactly, away from the ends), and along φ (index
// space) the pass count is as given.
TEST(EchoMapping, SpeckleReductionHasTheSameWidthInMillimetresOnEveryGrid) {
  for (const double dy : {0.9, 0.45, 0.225}) {
    grid::CylindricalGrid g = test_grid(8);
    g.ny = 81;
    g.dy = dy;
    g.dr = 2 * dy;  // r passes scale too: (0.9 / dr)² · passes
    const auto n = speckle_passes(g, 2);
    EXPECT_EQ(n[1], static_cast<int>(std::lround(2 * (0.9 / dy) * (0.9 / dy)))) << dy;
    EXPECT_EQ(n[0], static_cast<int>(std::lround(2 * (0.9 / (2 * dy)) * (0.9 / (2 * dy)))));
    EXPECT_EQ(n[2], 2);
    grid::CylindricalVolume echo(g, {"intensity"});
    const int jc = g.ny / 2;
    for (int k = 0; k < g.nphi; ++k)
      for (int i = 0; i < g.nr; ++i) echo.at(0, i, jc, k) = 1.0f;  // a bright y plane
    const std::vector<float> out = speckle_reduced(echo, 2);
    double mass = 0, second = 0;
    for (int j = 0; j < g.ny; ++j) {
      const double w = out[g.index(3, j, 0)], y = (j - jc) * dy;
      mass += w;
      second += w * y * y;
    }
    EXPECT_NEAR(mass, 1.0, 1e-5) << dy;
    EXPECT_NEAR(second / mass, 2 / 2.0 * 0.81, 1e-5) << "variance in mm², dy " << dy;
  }
}

// Along φ each ring is smoothed by a Gaussian of the same width in millimetres of arc: a single
// bright sample on a ring whose arc spacing is 0.3 mm spreads with variance ≈ 0.81 mm² (0.9 mm
// sd; ~3% less from the truncation at 3 sd), and near the axis, where 0.9 mm is most of the
// circumference, the ring becomes almost uniform.
TEST(EchoMapping, SpeckleReductionAlongPhiIsInMillimetresOfArc) {
  grid::CylindricalGrid g = test_grid(64);
  g.dr = 0.3 / g.dphi() / 10;  // ring i = 10 has arc spacing 0.3 mm
  g.nr = 12;
  g.ny = 3;
  grid::CylindricalVolume echo(g, {"intensity"});
  for (int i = 1; i < g.nr; ++i) echo.at(0, i, 1, 5) = 1.0f;
  const std::vector<float> out = speckle_reduced(echo, 2);
  auto ring = [&](int i) {
    std::vector<double> w;
    for (int k = 0; k < g.nphi; ++k) w.push_back(out[g.index(i, 1, k)]);
    return w;
  };
  // The y filter spreads the plane j = 1 over j = 0..2; normalise by the ring's own total.
  const std::vector<double> w = ring(10);
  double mass = 0, second = 0;
  for (int k = 0; k < g.nphi; ++k) {
    const int m = ((k - 5 + g.nphi / 2) % g.nphi) - g.nphi / 2;  // offset from k = 5
    mass += w[k];
    second += w[k] * (m * 0.3) * (m * 0.3);
  }
  EXPECT_NEAR(second / mass, 0.81, 0.04);
  const std::vector<double> inner = ring(1);  // arc spacing 0.03 mm: sd = 30 samples
  const auto [lo, hi] = std::minmax_element(inner.begin(), inner.end());
  EXPECT_GT(*lo, 0.5 * *hi);
}

TEST(EchoMapping, PresetsAndOverrides) {
  for (const std::string& name : EchoMapping::preset_names())
    EXPECT_NO_THROW(EchoMapping::preset(name).validate()) << name;
  EXPECT_EQ(EchoMapping::preset("myocardium").level, EchoMapping{}.level);
  EXPECT_LT(EchoMapping::preset("bright").shell_width_mm, EchoMapping{}.shell_width_mm);
  try {
    (void)EchoMapping::preset("bone");
    ADD_FAILURE() << "no error for an unknown preset";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("translucent"), std::string::npos) << e.what();
  }
  EchoMapping m = EchoMapping::preset("translucent");
  m.apply("level=0.42;shell=1.5;smoothing=3;light=0,0,2;lights=viewer;specular=0.2");
  EXPECT_EQ(m.level, 0.42);
  EXPECT_EQ(m.shell_width_mm, 1.5);
  EXPECT_EQ(m.smoothing_passes, 3);
  EXPECT_EQ(m.light, Eigen::Vector3d(0, 0, 2));
  EXPECT_EQ(m.light_frame, LightFrame::viewer);
  EXPECT_EQ(m.specular, 0.2);
  EXPECT_EQ(m.transparency, 0.5);  // from the preset, not overridden
  for (const char* bad : {"level", "level=abc", "colour=red", "light=1,2", "light=1,2,3,4",
                          "lights=camera", "transparency=1.5", "smoothing=2.5", "shell=-1"}) {
    EchoMapping copy;
    EXPECT_THROW(copy.apply(bad), InputError) << bad;
  }
}

TEST(EchoMapping, RejectsBadParameters) {
  EchoMapping m;
  m.transparency = 1.5;
  EXPECT_THROW(m.validate(), InputError);
  m = EchoMapping{};
  m.shell_width_mm = 0;
  EXPECT_THROW(m.validate(), InputError);
}

TEST(Resample, LinearRadialDepthFieldIsReproducedExactlyEverywhere) {
  // σ = 1 + 0.5 r + 0.25 y and ε = 2 − 0.1 r are linear in the index coordinates and do not
  // depend on φ, so the trilinear (r, y, φ) interpolant equals them at every point.
  const grid::CylindricalGrid g = test_grid();
  auto cyl = volume_of(g, {"absorption", "emission"}, [](const Eigen::Vector3d& p, int f) {
    const double r = std::hypot(p.x(), p.z());
    return f == 0 ? 1 + 0.5 * r + 0.25 * p.y() : 2 - 0.1 * r;
  });
  const grid::RectVolume rect = resample_to_rectilinear(cyl, {.spacing_mm = 0.55});
  const double radius = (g.nr - 1) * g.dr;
  int checked = 0;
  for (int k = 0; k < rect.dims()[2]; ++k)
    for (int j = 0; j < rect.dims()[1]; ++j)
      for (int i = 0; i < rect.dims()[0]; ++i) {
        const Eigen::Vector3d p =
            rect.origin() + rect.spacing().cwiseProduct(Eigen::Vector3d(i, j, k));
        const double r = std::hypot(p.x(), p.z());
        if (r > radius || p.y() > g.y(g.ny - 1)) {
          EXPECT_EQ(rect.sigma(i, j, k), 0.0);
          continue;
        }
        EXPECT_NEAR(rect.sigma(i, j, k), 1 + 0.5 * r + 0.25 * p.y(), 2e-5);
        EXPECT_NEAR(rect.emission(i, j, k), 2 - 0.1 * r, 2e-5);
        ++checked;
      }
  EXPECT_GT(checked, 1000);
}

TEST(Resample, ExactAtCylindricalSamplesOnTheGridLines) {
  // With φ0 = 0 and h = dr = dy the rectilinear samples on the +x half-axis coincide with the
  // cylindrical samples of half-plane k = 0.
  grid::CylindricalGrid g = test_grid();
  g.phi0 = 0;
  g.y0 = 0;
  auto cyl = volume_of(g, {"absorption", "emission"}, [](const Eigen::Vector3d& p, int f) {
    return f == 0 ? std::cos(p.x()) + p.y() * p.z() + 2 : std::sin(p.z()) + 1;
  });
  const grid::RectVolume rect = resample_to_rectilinear(cyl);
  const Eigen::Vector3d c = rect.to_grid(Eigen::Vector3d::Zero());
  const int i0 = static_cast<int>(std::lround(c.x())), k0 = static_cast<int>(std::lround(c.z()));
  for (int i = 0; i < g.nr; ++i)
    for (int j = 0; j < g.ny; ++j) {
      EXPECT_FLOAT_EQ(static_cast<float>(rect.sigma(i0 + i, j, k0)), cyl.at(0, i, j, 0))
          << i << "," << j;
      EXPECT_FLOAT_EQ(static_cast<float>(rect.emission(i0 + i, j, k0)), cyl.at(1, i, j, 0));
    }
}

TEST(Resample, Fig65CoreCellsHoldManySamplesPeripheryFew) {
  const grid::CylindricalGrid g = test_grid(96);
  grid::CylindricalVolume cyl(g, {"absorption", "emission"});
  const grid::RectVolume rect = resample_to_rectilinear(cyl);
  const auto histogram = samples_per_cell_histogram(g, rect);
  std::size_t total = 0, empty = histogram[0], crowded = 0;
  for (std::size_t n = 0; n < histogram.size(); ++n) {
    total += n * histogram[n];
    if (n >= 8) crowded += histogram[n];
  }
  EXPECT_GT(empty, 0u);    // periphery: arc spacing r·Δφ exceeds the cell size... or outside
  EXPECT_GT(crowded, 0u);  // core: many half-planes meet in one cell
  // Every cylindrical sample strictly inside the box lands in exactly one cell (the axis once
  // per j); samples on the far faces of the box have no cell.
  EXPECT_LE(total, static_cast<std::size_t>(g.ny) * ((g.nr - 1) * g.nphi + 1));
  EXPECT_GT(total, static_cast<std::size_t>(g.ny - 1) * ((g.nr - 2) * g.nphi));
}

}  // namespace
}  // namespace echo4d::recon
