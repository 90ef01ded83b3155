// Rays from far origins (issue 18): every certified method's interval contains the exact value
// for origins anywhere in the accepted range (methods::user_ray: within ±1e6 of the world
// origin), with directions of any finite length. Each far ray is compared with the independent
// long-double references (tests/recon/ray_reference.h, cyl_reference.h) of the same line started
// near the volume, whose origin is the far one moved along the line in long double: the two rays
// differ by the rounding of that origin (~1e-15 mm), which moves the integral by far less than
// the slack allowed below.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <functional>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include "recon/grid/limits.h"
#include "recon/methods/registry.h"
#include "render/util/error.h"
#include "tests/recon/cyl_reference.h"
#include "tests/recon/ray_reference.h"

namespace echo4d::methods {
namespace {

using Real = long double;

// The seed (ECHO4D_FAR_RAY_SEED replays another) and the replay command printed on failure.
unsigned seed() {
  const char* s = std::getenv("ECHO4D_FAR_RAY_SEED");
  return s ? static_cast<unsigned>(std::strtoul(s, nullptr, 10)) : 18u;
}
std::string replay(unsigned s, int n) {
  return "seed " + std::to_string(s) + ", ray " + std::to_string(n) +
         "; replay: ECHO4D_FAR_RAY_SEED=" + std::to_string(s) +
         " build/bin/recon_tests --gtest_filter='FarRays.*'";
}

// A far ray: a random target in `box`, a random direction, the origin up to 9e5 back along it
// (log-uniform from 10), the direction handed over at a random scale 2^-1000..2^1000 (user_ray
// scales it back exactly).
struct FarRay {
  Eigen::Vector3d origin, direction;
};
FarRay far_ray(std::mt19937_64& rng, const Eigen::AlignedBox3d& box) {
  std::uniform_real_distribution<double> u(0, 1);
  std::normal_distribution<double> g(0, 1);
  Eigen::Vector3d d(g(rng), g(rng), g(rng));
  d.normalize();
  const Eigen::Vector3d target =
      box.min() + (box.max() - box.min()).cwiseProduct(Eigen::Vector3d(u(rng), u(rng), u(rng)));
  const double distance = std::pow(10.0, 1 + (std::log10(9e5) - 1) * u(rng));
  const int scale = static_cast<int>(std::lround(2000 * u(rng))) - 1000;
  return {target - distance * d, std::ldexp(1.0, scale) * d};
}

// The same line as `ray`, started (in long double) a little before the closest point to the
// box's centre, rounded to double.
render::Ray near_ray(const render::Ray& ray, const Eigen::AlignedBox3d& box) {
  Real n = 0;
  for (int a = 0; a < 3; ++a) n += static_cast<Real>(ray.direction[a]) * ray.direction[a];
  n = std::sqrt(n);
  const Eigen::Vector3d c = box.center();
  Real s = 0;
  for (int a = 0; a < 3; ++a)
    s += (static_cast<Real>(c[a]) - ray.origin[a]) * (static_cast<Real>(ray.direction[a]) / n);
  s -= static_cast<Real>(box.diagonal().norm());  // still in front of the box
  if (s < 0) return ray;                          // the origin is near already
  render::Ray near = ray;
  for (int a = 0; a < 3; ++a)
    near.origin[a] =
        static_cast<double>(ray.origin[a] + s * (static_cast<Real>(ray.direction[a]) / n));
  return near;
}

// lower ≤ exact ≤ upper (within the reference's own error and the near ray's offset), no NaN.
void expect_contains(const render::CertifiedRay& r, Real exact, Real error,
                     const std::string& what) {
  const Real slack = error + 1e-12L * (1 + std::fabs(exact));
  EXPECT_FALSE(std::isnan(r.intensity.lower) || std::isnan(r.intensity.upper) ||
               std::isnan(r.intensity.estimate))
      << what;
  EXPECT_LE(r.intensity.lower, r.intensity.estimate) << what;
  EXPECT_LE(r.intensity.estimate, r.intensity.upper) << what;
  EXPECT_LE(r.intensity.lower, exact + slack)
      << what << ": lower " << r.intensity.lower << " above " << static_cast<double>(exact);
  EXPECT_GE(r.intensity.upper, exact - slack)
      << what << ": upper " << r.intensity.upper << " below " << static_cast<double>(exact);
}

// A reference for a near ray: its intensity and the reference's own error estimate.
struct Reference {
  Real intensity = 0, error = 0;
};

// Casts 24 seeded far rays with each method through the registry, each checked against
// `reference` of the same line started near the volume.
void check_far_rays(const Scene& scene, const std::vector<const char*>& names,
                    const std::function<Reference(const render::Ray&)>& reference) {
  const unsigned s = seed();
  const MethodRegistry& registry = MethodRegistry::builtin();
  const Eigen::AlignedBox3d box = scene.bounds();
  for (const char* name : names) {
    const Method& m = *registry.find(name);
    const auto prepared = m.prepare(scene, m.parse(name), MethodDefaults{});
    std::mt19937_64 rng(s);
    for (int n = 0; n < 24; ++n) {
      const FarRay f = far_ray(rng, box);
      const render::Ray ray = user_ray(f.origin, f.direction);
      const Reference ref = reference(near_ray(ray, box));
      const render::CertifiedRay r = m.cast(*prepared, ray, 1e-6, render::Rule::automatic);
      expect_contains(r, ref.intensity, ref.error,
                      std::string(name) + " " + recon::cyl_reference::describe(ray) + " (" +
                          replay(s, n) + ")");
    }
  }
}

TEST(FarRays, CylindricalCertifiedMethodsContainTheReference) {
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), seed(), 1.0, 1.0);
  check_far_rays(Scene(v), {"cylcp", "cylaeb"}, [&](const render::Ray& near) {
    const recon::cyl_reference::Checked ref = recon::cyl_reference::checked_reference(v, near);
    return Reference{ref.value.intensity, ref.intensity_error};
  });
}

TEST(FarRays, RectilinearCertifiedMethodsContainTheReference) {
  std::mt19937_64 fill(seed());
  std::uniform_real_distribution<double> u(0, 1);
  grid::RectVolume v({5, 4, 6}, Eigen::Vector3d(-1.5, 0.25, -2), Eigen::Vector3d(0.7, 1.3, 0.6));
  for (auto& x : v.sigma_values()) x = u(fill);
  for (auto& x : v.emission_values()) x = u(fill);
  check_far_rays(Scene(v), {"cp", "aeb", "ftb"}, [&](const render::Ray& near) {
    const testing::RefIntegral fine = testing::reference_integral(v, near, 16),
                               coarse = testing::reference_integral(v, near, 8);
    return Reference{fine.intensity, std::fabs(fine.intensity - coarse.intensity) + 1e-15L};
  });
}

// What user_ray refuses and accepts.
TEST(FarRays, UserRayLimits) {
  const Eigen::Vector3d x(1, 0, 0);
  EXPECT_NO_THROW(user_ray({-grid::kMaxCoordinate, 0, grid::kMaxCoordinate}, x));
  constexpr double kInf = std::numeric_limits<double>::infinity();
  constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
  for (double bad : {1.0000001e6, -1e155, 1e308, kInf, kNaN})
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3d o(0, 0, 0);
      o[a] = bad;
      EXPECT_THROW(user_ray(o, x), InputError) << bad << " on axis " << a;
    }
  EXPECT_THROW(user_ray({0, 0, 0}, {0, 0, 0}), InputError);
  EXPECT_THROW(user_ray({0, 0, 0}, {kNaN, 1, 0}), InputError);
  EXPECT_THROW(user_ray({0, 0, 0}, {kInf, 1, 0}), InputError);
  // Lengths whose square overflows or underflows: the same unit direction.
  for (double scale : {1e300, 1.7e308, 1e-300, 4.9e-324}) {
    const render::Ray r = user_ray({0, 0, 0}, Eigen::Vector3d(scale, 0, 0));
    EXPECT_EQ(r.direction, x) << scale;
  }
  const render::Ray r = user_ray({0, 0, 0}, Eigen::Vector3d(1e300, 1e300, 0));
  EXPECT_NEAR(r.direction[0], std::sqrt(0.5), 4e-16);
  EXPECT_NEAR(r.direction[1], std::sqrt(0.5), 4e-16);
}

}  // namespace
}  // namespace echo4d::methods
