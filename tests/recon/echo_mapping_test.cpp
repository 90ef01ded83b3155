// Echo mapping and cylindrical resampling against closed forms: linear Cartesian fields have
// known gradients, linear (r, y) fields are reproduced exactly by trilinear interpolation, and
// Levoy's opacity of a linear ramp is a tent of known width. The fast map_echo (issue 15) against
// the plain per-sample code it replaced, bit for bit (EchoMappingBits), and its cancellation and
// progress (EchoMappingControl).
#include "recon/mapping/echo_mapping.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstdint>
#include <numbers>
#include <random>
#include <vector>

#include "recon/cylindrical/cyl_mip.h"
#include "recon/resample/cyl_resample.h"
#include "render/image_driver.h"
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

// The mapping as first written, before issue 15 made it fast: the speckle filter pass by pass
// over the whole volume, the φ Gaussian ring by ring with modular indices, and per sample
// cylindrical_gradient, Levoy's opacity and Phong. Slow and plainly right: the library must
// equal it bit for bit (every float of both fields, and the coverage).
namespace reference {

void smooth_axis(std::vector<float>& v, std::vector<float>& out, const grid::CylindricalGrid& g,
                 int axis) {
  out.resize(v.size());
  const std::size_t nr = static_cast<std::size_t>(g.nr);
  const std::size_t plane = nr * static_cast<std::size_t>(g.ny);
  std::vector<float> ring_mean;  // per j: mean over k of the samples at i = 1
  if (axis == 0 && g.nr >= 2) {
    ring_mean.assign(static_cast<std::size_t>(g.ny), 0.0f);
    for (int j = 0; j < g.ny; ++j) {
      double sum = 0;
      for (int k = 0; k < g.nphi; ++k) sum += v[static_cast<std::size_t>(k) * plane + j * nr + 1];
      ring_mean[static_cast<std::size_t>(j)] = static_cast<float>(sum / g.nphi);
    }
  }
  for (int k = 0; k < g.nphi; ++k) {
    const std::size_t base = static_cast<std::size_t>(k) * plane;
    for (int j = 0; j < g.ny; ++j) {
      const std::size_t row = static_cast<std::size_t>(j) * nr;
      const std::size_t row_lo = static_cast<std::size_t>(std::max(j - 1, 0)) * nr;
      const std::size_t row_hi = static_cast<std::size_t>(std::min(j + 1, g.ny - 1)) * nr;
      for (std::size_t i = 0; i < nr; ++i) {
        const std::size_t n = base + row + i;
        std::size_t lo = n, hi = n;
        if (axis == 0 && i == 0 && nr >= 2) {
          out[n] = 0.5f * v[n] + 0.5f * ring_mean[static_cast<std::size_t>(j)];
          continue;
        }
        if (axis == 0 && i > 0) {
          lo = n - 1;
          hi = i + 1 < nr ? n + 1 : n;
        } else if (axis == 1) {
          lo = base + row_lo + i;
          hi = base + row_hi + i;
        }
        out[n] = 0.25f * v[lo] + 0.5f * v[n] + 0.25f * v[hi];
      }
    }
  }
  v.swap(out);
}

void smooth_rings(std::vector<float>& v, const grid::CylindricalGrid& g, double sd_mm) {
  if (!(sd_mm > 0) || g.nphi < 3) return;
  const std::size_t nr = static_cast<std::size_t>(g.nr);
  const std::size_t plane = nr * static_cast<std::size_t>(g.ny);
  for (int i = 1; i < g.nr; ++i) {
    const double sd = sd_mm / (g.r(i) * g.dphi());  // in samples along φ
    if (sd < 0.25) continue;
    const int half = std::min(static_cast<int>(std::ceil(3 * sd)), g.nphi / 2);
    std::vector<double> weight(static_cast<std::size_t>(2 * half + 1));
    double total = 0;
    for (int m = -half; m <= half; ++m)
      total += weight[static_cast<std::size_t>(m + half)] = std::exp(-0.5 * (m / sd) * (m / sd));
    if (2 * half == g.nphi) {
      total -= weight[0];
      weight[0] = 0;
    }
    std::vector<float> ring(static_cast<std::size_t>(g.nphi));
    for (int j = 0; j < g.ny; ++j) {
      const std::size_t at = static_cast<std::size_t>(j) * nr + static_cast<std::size_t>(i);
      for (int k = 0; k < g.nphi; ++k)
        ring[static_cast<std::size_t>(k)] = v[static_cast<std::size_t>(k) * plane + at];
      for (int k = 0; k < g.nphi; ++k) {
        double sum = 0;
        for (int m = -half; m <= half; ++m)
          sum += weight[static_cast<std::size_t>(m + half)] *
                 ring[static_cast<std::size_t>(((k + m) % g.nphi + g.nphi) % g.nphi)];
        v[static_cast<std::size_t>(k) * plane + at] = static_cast<float>(sum / total);
      }
    }
  }
}

std::vector<float> speckle_reduced(const grid::CylindricalVolume& echo, int passes) {
  auto src = echo.field(echo.field_index("intensity"));
  std::vector<float> v(src.begin(), src.end());
  const std::array<int, 3> n = speckle_passes(echo.grid(), passes);
  std::vector<float> scratch;
  for (int pass = 0; pass < std::max(n[0], n[1]); ++pass)
    for (int axis = 0; axis < 2; ++axis)
      if (pass < n[axis]) smooth_axis(v, scratch, echo.grid(), axis);
  smooth_rings(v, echo.grid(), kSpeckleReferenceMm * std::sqrt(0.5 * passes));
  return v;
}

double levoy_opacity(double f, double gradient_norm, double level, double shell_width) {
  constexpr double kOnLevel = 1e-6;
  const double df = std::fabs(f - level);
  if (gradient_norm <= 0) return df <= kOnLevel ? 1.0 : 0.0;
  const double a = 1.0 - df / (shell_width * gradient_norm);
  return a > 0 ? a : 0.0;
}

grid::CylindricalVolume map_echo(const grid::CylindricalVolume& echo, const EchoMapping& mapping) {
  mapping.validate();
  const grid::CylindricalGrid& g = echo.grid();
  grid::CylindricalVolume work(g, {"intensity"});
  const std::vector<float> v = speckle_reduced(echo, mapping.smoothing_passes);
  std::copy(v.begin(), v.end(), work.field(0).begin());
  grid::CylindricalVolume out(g, {"absorption", "emission"});
  std::copy(echo.coverage().begin(), echo.coverage().end(), out.coverage().begin());
  const double sigma_max = -std::log(mapping.transparency) / mapping.thickness_mm;
  const Eigen::Vector3d light = mapping.light.normalized();
  const Eigen::Vector3d view = mapping.view.normalized();
  const Eigen::Vector3d half = (light + view).normalized();
  auto sigma = out.field(0);
  auto emission = out.field(1);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const std::size_t n = g.index(i, j, k);
        if (echo.coverage()[n] == grid::kNotData) continue;
        const Eigen::Vector3d grad = cylindrical_gradient(work, 0, i, j, k);
        const double norm = grad.norm();
        const double alpha =
            levoy_opacity(work.field(0)[n], norm, mapping.level, mapping.shell_width_mm);
        if (alpha <= 0) continue;
        double shade = mapping.ambient;
        if (norm > 0) {
          const Eigen::Vector3d normal = grad / norm;
          shade += mapping.diffuse * std::fabs(normal.dot(light));
          if (mapping.specular > 0)
            shade += mapping.specular * std::pow(std::fabs(normal.dot(half)), mapping.shininess);
        }
        sigma[n] = static_cast<float>(alpha * sigma_max);
        emission[n] = static_cast<float>(alpha * sigma_max * shade);
      }
  return out;
}

}  // namespace reference

// A speckled echo: a thick shell around the probe axis (so a surface at every preset's level)
// times random speckle, with an unmeasured wedge and scattered unmeasured and gap-filled samples.
// The axis is left as drawn (one value per k), which the filter must handle like any other.
grid::CylindricalVolume speckled_echo(const grid::CylindricalGrid& g, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> speckle(0.6, 1.4);
  std::uniform_int_distribution<int> mask(0, 19);
  grid::CylindricalVolume echo(g, {"intensity"});
  const double radius = 0.5 * (g.nr - 1) * g.dr, middle = g.y(g.ny / 2);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        const double d =
            std::hypot(std::hypot(p.x() - 0.3, p.z() + 0.2) - radius, 0.5 * (p.y() - middle));
        const double shell = 0.08 + 0.55 * std::exp(-0.5 * (d / 1.5) * (d / 1.5));
        echo.at(0, i, j, k) = static_cast<float>(std::clamp(shell * speckle(rng), 0.0, 1.0));
        const int m = mask(rng);
        std::uint8_t c = m == 0 ? grid::kNotData : m == 1 ? grid::kGapFilled : grid::kMeasured;
        if (k == g.nphi / 3 && i > g.nr / 2) c = grid::kNotData;
        echo.coverage()[g.index(i, j, k)] = c;
      }
  return echo;
}

grid::CylindricalGrid mapping_grid(int nr, int ny, int nphi, double dr, double dy) {
  grid::CylindricalGrid g;
  g.nr = nr;
  g.ny = ny;
  g.nphi = nphi;
  g.dr = dr;
  g.y0 = -1.5;
  g.dy = dy;
  g.phi0 = 0.2;
  return g;
}

// Bitwise equality of two float sequences, reporting the first sample that differs.
::testing::AssertionResult same_bits(std::span<const float> a, std::span<const float> b) {
  if (a.size() != b.size())
    return ::testing::AssertionFailure() << "sizes " << a.size() << " and " << b.size();
  for (std::size_t n = 0; n < a.size(); ++n)
    if (std::bit_cast<std::uint32_t>(a[n]) != std::bit_cast<std::uint32_t>(b[n]))
      return ::testing::AssertionFailure() << "sample " << n << ": " << a[n] << " vs " << b[n];
  return ::testing::AssertionSuccess();
}

::testing::AssertionResult same_mapping(const grid::CylindricalVolume& a,
                                        const grid::CylindricalVolume& b) {
  if (a.field_names() != b.field_names()) return ::testing::AssertionFailure() << "field names";
  for (int f = 0; f < a.field_count(); ++f) {
    auto r = same_bits(a.field(f), b.field(f));
    if (!r) return r << " (field " << a.field_names()[static_cast<std::size_t>(f)] << ")";
  }
  if (!std::equal(a.coverage().begin(), a.coverage().end(), b.coverage().begin(),
                  b.coverage().end()))
    return ::testing::AssertionFailure() << "coverage differs";
  return ::testing::AssertionSuccess();
}

// The grids of the bit-for-bit tests, each reaching a different part of the filter: many r and y
// passes with the axis means taken from fewer columns than the grid has (0.3 mm); more r passes
// than radii, and an even nphi whose innermost rings are filtered over exactly half a turn
// (offset ±nphi/2 counted once); r passes ending before y passes and the reverse; a single
// radius; two and one half-planes (no φ filter); a single depth.
std::vector<grid::CylindricalGrid> bit_grids() {
  return {mapping_grid(24, 20, 36, 0.3, 0.3), mapping_grid(6, 9, 16, 0.25, 0.45),
          mapping_grid(11, 14, 7, 0.9, 0.3),  mapping_grid(13, 7, 9, 0.3, 0.9),
          mapping_grid(1, 12, 5, 0.5, 0.4),   mapping_grid(9, 8, 2, 0.4, 0.4),
          mapping_grid(9, 8, 1, 0.4, 0.4),    mapping_grid(10, 1, 12, 0.4, 0.4)};
}

TEST(EchoMappingBits, SpeckleReductionEqualsThePassByPassFilter) {
  unsigned seed = 1;
  for (const grid::CylindricalGrid& g : bit_grids())
    for (const int passes : {0, 1, 2, 5}) {
      const grid::CylindricalVolume echo = speckled_echo(g, seed++);
      EXPECT_TRUE(
          same_bits(speckle_reduced(echo, passes), reference::speckle_reduced(echo, passes)))
          << g.to_string() << " passes " << passes;
    }
}

TEST(EchoMappingBits, MapEqualsThePerSampleReferenceForEveryPresetAndLightFrame) {
  const render::Camera camera =
      render::Camera::perspective({25, -30, 40}, {0, 0, 0}, {0, 1, 0}, 30);
  std::vector<std::pair<std::string, EchoMapping>> mappings;
  for (const std::string& name : EchoMapping::preset_names()) {
    EchoMapping m = EchoMapping::preset(name);
    mappings.emplace_back(name, m);
    m.apply("lights=viewer;light=0.2,0.3,1;specular=0.35;shininess=9");
    mappings.emplace_back(name + " viewer light, specular", m.for_view(camera));
  }
  EchoMapping smooth = EchoMapping::preset("myocardium");
  smooth.apply("smoothing=4;level=0.3;shell=3.5");
  mappings.emplace_back("smoothing 4", smooth);
  EchoMapping raw = EchoMapping::preset("translucent");
  raw.apply("smoothing=0");
  mappings.emplace_back("no smoothing", raw);

  unsigned seed = 100;
  for (const grid::CylindricalGrid& g : bit_grids()) {
    const grid::CylindricalVolume echo = speckled_echo(g, seed++);
    for (const auto& [what, mapping] : mappings) {
      const grid::CylindricalVolume expected = reference::map_echo(echo, mapping);
      EXPECT_TRUE(same_mapping(map_echo(echo, mapping), expected))
          << what << " on " << g.to_string();
    }
  }
  // The comparison is not vacuous: on the main grid most presets light a good part of the shell.
  const grid::CylindricalGrid g = bit_grids().front();
  const grid::CylindricalVolume out = map_echo(speckled_echo(g, 7), EchoMapping{});
  const auto sigma = out.field(0);
  const auto lit = std::count_if(sigma.begin(), sigma.end(), [](float s) { return s > 0; });
  EXPECT_GT(lit, static_cast<std::ptrdiff_t>(g.sample_count() / 20));
  // A viewer light must be resolved (for_view) first, as always.
  EchoMapping viewer;
  viewer.light_frame = LightFrame::viewer;
  EXPECT_THROW((void)map_echo(speckled_echo(g, 7), viewer), InternalError);
}

TEST(EchoMappingBits, ResultIndependentOfThreadCount) {
  const grid::CylindricalGrid g = mapping_grid(40, 33, 30, 0.3, 0.3);
  const grid::CylindricalVolume echo = speckled_echo(g, 42);
  EchoMapping m = EchoMapping::preset("translucent");
  m.apply("specular=0.2");
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const grid::CylindricalVolume one = map_echo(echo, m);
  const std::vector<float> one_speckle = speckle_reduced(echo, 3);
  omp_set_num_threads(2);
  const grid::CylindricalVolume two = map_echo(echo, m);
  const std::vector<float> two_speckle = speckle_reduced(echo, 3);
  omp_set_num_threads(3);
  const grid::CylindricalVolume three = map_echo(echo, m);
  omp_set_num_threads(saved);
  EXPECT_TRUE(same_mapping(one, two));
  EXPECT_TRUE(same_mapping(one, three));
  EXPECT_TRUE(same_bits(one_speckle, two_speckle));
  EXPECT_TRUE(same_mapping(one, reference::map_echo(echo, m)));
}

TEST(EchoMappingControl, CancelledBeforeTheCallThrowsCancelled) {
  const grid::CylindricalGrid g = mapping_grid(24, 20, 36, 0.3, 0.3);
  const grid::CylindricalVolume echo = speckled_echo(g, 3);
  render::CancelToken token;
  token.cancel();
  render::RenderControl control;
  control.cancel = &token;
  EXPECT_THROW((void)map_echo(echo, EchoMapping{}, control), render::Cancelled);
  EXPECT_THROW((void)speckle_reduced(echo, 2, control), render::Cancelled);
  EchoMapping raw;
  raw.smoothing_passes = 0;  // no filter at all: the shading still checks
  EXPECT_THROW((void)map_echo(echo, raw, control), render::Cancelled);
  EXPECT_THROW((void)mip_volume(echo, EchoMapping{}, control), render::Cancelled);
}

TEST(EchoMappingControl, ProgressCountsEveryStageAndCancellingFromItStopsTheMap) {
  const grid::CylindricalGrid g = mapping_grid(24, 20, 36, 0.3, 0.3);
  const grid::CylindricalVolume echo = speckled_echo(g, 4);
  const std::size_t total = 2 * static_cast<std::size_t>(g.nphi) + static_cast<std::size_t>(g.ny);
  for (const int passes : {2, 0}) {
    EchoMapping m;
    m.smoothing_passes = passes;
    std::vector<std::size_t> seen;
    render::RenderControl control;
    control.progress = [&](std::size_t done, std::size_t all) {
      EXPECT_EQ(all, total);
      seen.push_back(done);
    };
    const grid::CylindricalVolume out = map_echo(echo, m, control);
    ASSERT_FALSE(seen.empty());
    EXPECT_TRUE(std::is_sorted(seen.begin(), seen.end())) << "passes " << passes;
    EXPECT_EQ(seen.back(), total) << "passes " << passes;
    EXPECT_TRUE(same_mapping(out, reference::map_echo(echo, m)));  // progress changes nothing
  }
  // A callback that cancels a third of the way through: the map throws Cancelled, promptly.
  render::CancelToken token;
  std::atomic<std::size_t> calls{0};
  render::RenderControl control;
  control.cancel = &token;
  control.progress = [&](std::size_t done, std::size_t) {
    ++calls;
    if (done >= total / 3) token.cancel();
  };
  EXPECT_THROW((void)map_echo(echo, EchoMapping{}, control), render::Cancelled);
  // At most the rows already running finish after the cancel.
  EXPECT_LE(calls.load(), total / 3 + static_cast<std::size_t>(omp_get_max_threads()));
  // A throwing callback fails the map with its own exception (never std::terminate).
  render::RenderControl failing;
  failing.progress = [](std::size_t done, std::size_t) {
    if (done == 5) throw InputError("stop here");
  };
  EXPECT_THROW((void)map_echo(echo, EchoMapping{}, failing), InputError);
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
