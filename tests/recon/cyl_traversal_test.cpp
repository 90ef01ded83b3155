// The cylindrical traversal against a brute-force crossing search in long double: the ray is
// sampled densely, each sample's cell found directly from its (r, y, φ) (hypotl, atan2l), and
// the traversal must (1) enter and exit where the long-double clip does, (2) give contiguous
// segments, (3) put every sample in a segment of that sample's cell, (4) have a segment boundary
// between any two neighbouring samples of different cells, and (5) never split a cell into two
// consecutive long segments of the same cell. Random rays plus the hard families: through the
// axis, tangent to a cylinder, along y, on the axis, eye inside, crossing the φ wrap.
#include "recon/cylindrical/cyl_traversal.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <sstream>
#include <vector>

#include "tests/recon/cyl_reference.h"

namespace echo4d::recon {
namespace {

using Real = long double;
constexpr Real kPi = 3.141592653589793238462643383279502884L;

grid::CylindricalGrid test_grid() {
  return cyl_reference::small_grid();
}

struct LongRay {
  Real o[3], d[3];
};

LongRay long_ray(const render::Ray& ray) {
  LongRay r;
  for (int a = 0; a < 3; ++a) {
    r.o[a] = ray.origin[a];
    r.d[a] = ray.direction[a];
  }
  return r;
}

struct LongCell {
  int i, j, k;
  bool on_axis;  // r == 0 (within 1e-12): any k is right
};

LongCell classify(const grid::CylindricalGrid& g, const LongRay& ray, Real t) {
  const Real x = ray.o[0] + t * ray.d[0], y = ray.o[1] + t * ray.d[1], z = ray.o[2] + t * ray.d[2];
  const Real r = std::hypot(x, z);
  Real phi = std::atan2(z, x);
  const Real dphi = 2 * kPi / g.nphi;
  Real p = std::fmod((phi - static_cast<Real>(g.phi0)) / dphi, static_cast<Real>(g.nphi));
  if (p < 0) p += g.nphi;
  auto clamp_cell = [](Real v, int cells) {
    if (!(v > 0)) return 0;
    const Real f = std::floor(v);
    return f >= cells - 1 ? cells - 1 : static_cast<int>(f);
  };
  LongCell c;
  c.i = clamp_cell(r / static_cast<Real>(g.dr), g.nr - 1);
  c.j = clamp_cell((y - static_cast<Real>(g.y0)) / static_cast<Real>(g.dy), g.ny - 1);
  c.k = static_cast<int>(std::floor(p)) % g.nphi;
  c.on_axis = r < 1e-12L;
  return c;
}

bool same_cell(const LongCell& a, const std::array<int, 3>& b) {
  return a.i == b[0] && a.j == b[1] && (a.on_axis || a.k == b[2]);
}

// The long-double clip: t range with ρ <= R and y0 <= y <= y_end, t >= 0.
bool long_clip(const grid::CylindricalGrid& g, const LongRay& ray, Real& t0, Real& t1) {
  t0 = 0;
  t1 = 1e30L;
  const Real ylo = g.y0, yhi = static_cast<Real>(g.y0) + (g.ny - 1) * static_cast<Real>(g.dy);
  if (ray.d[1] == 0) {
    if (ray.o[1] < ylo || ray.o[1] > yhi) return false;
  } else {
    Real a = (ylo - ray.o[1]) / ray.d[1], b = (yhi - ray.o[1]) / ray.d[1];
    if (a > b) std::swap(a, b);
    t0 = std::max(t0, a);
    t1 = std::min(t1, b);
  }
  const Real R = (g.nr - 1) * static_cast<Real>(g.dr);
  const Real a = ray.d[0] * ray.d[0] + ray.d[2] * ray.d[2];
  const Real b = ray.o[0] * ray.d[0] + ray.o[2] * ray.d[2];
  const Real c = ray.o[0] * ray.o[0] + ray.o[2] * ray.o[2] - R * R;
  if (a == 0) {
    if (c > 0) return false;
  } else {
    const Real disc = b * b - a * c;
    if (disc <= 0) return false;
    const Real s = std::sqrt(disc);
    t0 = std::max(t0, (-b - s) / a);
    t1 = std::min(t1, (-b + s) / a);
  }
  return t1 > t0;
}

std::string describe(const render::Ray& ray) {
  std::ostringstream os;
  os.precision(17);
  os << "origin (" << ray.origin.transpose() << ") direction (" << ray.direction.transpose() << ")";
  return os.str();
}

// Checks one ray; returns the number of φ-wrap crossings (k: nphi−1 <-> 0) it made.
// `ambiguous` ± `band`: a t range where the cell is not decidable in double precision (a ray
// exactly tangent to a cylinder: whether it dips into the inner cell by ~1e-16 r over a chord of
// ~1e-7 depends on the last bit of its closest approach). Samples and boundaries there are not
// checked; the integral does not care (σ, ε are continuous and the certified bounds come from the
// geometry, not the cell labels).
int check_ray(const grid::CylindricalGrid& g, const render::Ray& ray, const std::string& label,
              double ambiguous = 0, double band = -1) {
  auto in_band = [&](Real t) { return std::fabs(t - static_cast<Real>(ambiguous)) <= band; };
  SCOPED_TRACE(label + ": " + describe(ray));
  std::vector<CylSegment> segments;
  CylTraversal walk(g, ray);
  EXPECT_TRUE(walk.clip().t_error >= 0);
  CylSegment s;
  while (walk.next(s)) segments.push_back(s);
  const LongRay lr = long_ray(ray);
  Real t0, t1;
  const bool hit = long_clip(g, lr, t0, t1);
  const Real scale = 1 + std::fabs(t0) + std::fabs(t1);
  if (!walk.hit() && hit && t1 - t0 <= 2 * static_cast<Real>(walk.clip().t_error)) {
    // The exact chord is within the clip's declared rounding (a ray tangent to the outer
    // cylinder): a miss is a legitimate answer and t_error says how long the sliver may be.
    EXPECT_TRUE(segments.empty());
    return 0;
  }
  if (!hit || t1 - t0 < 1e-9L * scale) {
    // A miss, or a sliver below any sampling: nothing of measurable length.
    Real total = 0;
    for (const auto& seg : segments) total += seg.length();
    EXPECT_LT(total, 1e-8L * scale);
    return 0;
  }
  EXPECT_TRUE(walk.hit());
  if (segments.empty()) {
    ADD_FAILURE() << "no segments";
    return 0;
  }
  const Real tol = 1e-9L * scale;
  EXPECT_NEAR(segments.front().t_enter, static_cast<double>(t0), static_cast<double>(tol));
  EXPECT_NEAR(segments.back().t_exit, static_cast<double>(t1), static_cast<double>(tol));
  int wraps = 0;
  for (std::size_t n = 0; n + 1 < segments.size(); ++n) {
    EXPECT_EQ(segments[n].t_exit, segments[n + 1].t_enter) << "gap after segment " << n;
    EXPECT_GT(segments[n].t_exit, segments[n].t_enter);
    const bool long_pair =
        segments[n].length() > 1e-6 * scale && segments[n + 1].length() > 1e-6 * scale;
    if (long_pair && !in_band(segments[n].t_exit)) {
      EXPECT_NE(segments[n].cell, segments[n + 1].cell) << "segment " << n << " split a cell";
    }
    const int ka = segments[n].cell[2], kb = segments[n + 1].cell[2];
    if ((ka == g.nphi - 1 && kb == 0) || (ka == 0 && kb == g.nphi - 1)) ++wraps;
  }
  // Dense samples.
  const int samples = 3000;
  std::size_t seg = 0;
  LongCell previous{};
  Real t_previous = 0;
  for (int n = 0; n <= samples; ++n) {
    const Real t = t0 + (t1 - t0) * n / samples;
    const LongCell cell = classify(g, lr, t);
    while (seg + 1 < segments.size() && segments[seg].t_exit < t) ++seg;
    const CylSegment& here = segments[seg];
    const bool interior = t > here.t_enter + tol && t < here.t_exit - tol;
    if (interior && !in_band(t)) {
      EXPECT_TRUE(same_cell(cell, here.cell))
          << "sample t=" << static_cast<double>(t) << " is in cell (" << cell.i << "," << cell.j
          << "," << cell.k << ") but segment " << seg << " [" << here.t_enter << ", " << here.t_exit
          << "] says (" << here.cell[0] << "," << here.cell[1] << "," << here.cell[2] << ")";
    }
    if (n > 0 && !in_band(t) && !in_band(t_previous) &&
        !(cell.i == previous.i && cell.j == previous.j &&
          (cell.k == previous.k || cell.on_axis || previous.on_axis))) {
      // A crossing between t_previous and t: some segment boundary must lie there.
      bool found = false;
      for (const auto& sg : segments) {
        if (sg.t_exit >= t_previous - tol && sg.t_exit <= t + tol) found = true;
      }
      EXPECT_TRUE(found) << "no segment boundary between samples "
                         << static_cast<double>(t_previous) << " and " << static_cast<double>(t);
    }
    previous = cell;
    t_previous = t;
  }
  return wraps;
}

render::Ray make_ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& towards) {
  return render::Ray{origin, (towards - origin).normalized()};
}

constexpr unsigned kSeed = 20261213;

TEST(CylTraversal, RandomRaysMatchBruteForce) {
  const grid::CylindricalGrid g = test_grid();
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> u(-1, 1);
  const double R = g.r(g.nr - 1);
  int wraps = 0;
  for (int n = 0; n < 300; ++n) {
    const Eigen::Vector3d origin(12 * u(rng), 8 * u(rng), 12 * u(rng));
    Eigen::Vector3d target;
    if (n % 3 == 0) {
      target = Eigen::Vector3d(12 * u(rng), 8 * u(rng), 12 * u(rng));  // often a miss
    } else {
      target = Eigen::Vector3d(R * u(rng), g.y0 + 3.6 * (0.5 + 0.5 * u(rng)), R * u(rng));
    }
    wraps += check_ray(g, make_ray(origin, target),
                       "random ray " + std::to_string(n) + " (seed " + std::to_string(kSeed) +
                           "; replay: --gtest_filter=CylTraversal.RandomRaysMatchBruteForce)");
  }
  EXPECT_GT(wraps, 10) << "the random rays should cross the φ wrap-around many times";
}

TEST(CylTraversal, RaysThroughTheAxis) {
  const grid::CylindricalGrid g = test_grid();
  std::mt19937_64 rng(kSeed + 1);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 100; ++n) {
    const double angle = 3.2 * u(rng);
    const Eigen::Vector3d origin(11 * std::cos(angle), 3 * u(rng), 11 * std::sin(angle));
    // Exactly through the axis point (0, y, 0): the xz direction is exactly radial when the
    // origin's xz is scaled, so L = o × d is 0 up to the rounding of the normalisation.
    const Eigen::Vector3d target(0, g.y0 + 1.8 + 1.5 * u(rng), 0);
    check_ray(g, make_ray(origin, target), "axis ray " + std::to_string(n));
  }
  // Exactly L = 0: origin and direction in the plane z = 0.
  check_ray(g, render::Ray{{-9, 0.1, 0}, {1, 0, 0}}, "axis ray along x");
  check_ray(g, render::Ray{{0, 0.1, -9}, {0, 0, 1}}, "axis ray along z");
  check_ray(g, render::Ray{{-9, -3, 0}, Eigen::Vector3d(1, 0.4, 0).normalized()}, "axis ray xy");
}

TEST(CylTraversal, RaysTangentToCylinders) {
  const grid::CylindricalGrid g = test_grid();
  std::mt19937_64 rng(kSeed + 2);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 100; ++n) {
    const int m = 1 + n % (g.nr - 1);  // r_1 .. the outer cylinder
    const double alpha = 3.2 * u(rng);
    const double grazing = (n % 4 == 0) ? 1e-9 * u(rng) : 0.0;  // just inside / outside
    const Eigen::Vector3d closest((g.r(m) + grazing) * std::cos(alpha), g.y0 + 1.8 + u(rng),
                                  (g.r(m) + grazing) * std::sin(alpha));
    const Eigen::Vector3d direction =
        Eigen::Vector3d(-std::sin(alpha), 0.3 * u(rng), std::cos(alpha)).normalized();
    const render::Ray ray{closest - 15 * direction, direction};
    // Exactly tangent rays touch r_m at t = 15; grazing ones (1e-9 in or out) are decidable.
    check_ray(g, ray, "tangent ray " + std::to_string(n) + " to r_" + std::to_string(m), 15.0,
              grazing == 0 ? 1e-6 : -1);
  }
}

TEST(CylTraversal, RaysAlongTheAxisDirection) {
  const grid::CylindricalGrid g = test_grid();
  std::mt19937_64 rng(kSeed + 3);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 50; ++n) {
    const Eigen::Vector3d origin(5 * u(rng), (n % 2 ? 6.0 : -6.0), 5 * u(rng));
    const Eigen::Vector3d direction(0, n % 2 ? -1.0 : 1.0, 0);
    check_ray(g, render::Ray{origin, direction}, "ray along y " + std::to_string(n));
  }
  check_ray(g, render::Ray{{0, -5, 0}, {0, 1, 0}}, "ray on the axis");
}

TEST(CylTraversal, EyeInsideTheVolume) {
  const grid::CylindricalGrid g = test_grid();
  std::mt19937_64 rng(kSeed + 4);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < 100; ++n) {
    const Eigen::Vector3d origin(4.5 * u(rng), g.y0 + 1.8 + 1.7 * u(rng), 4.5 * u(rng));
    const Eigen::Vector3d direction = Eigen::Vector3d(u(rng), u(rng), u(rng)).normalized();
    const render::Ray ray{origin, direction};
    check_ray(g, ray, "eye inside " + std::to_string(n));
    if (origin.x() * origin.x() + origin.z() * origin.z() < g.r(g.nr - 1) * g.r(g.nr - 1)) {
      CylTraversal walk(g, ray);
      EXPECT_TRUE(walk.hit());
      EXPECT_EQ(walk.clip().t_enter, 0.0);
    }
  }
}

TEST(CylTraversal, MissesAndDegenerateGrids) {
  const grid::CylindricalGrid g = test_grid();
  // Passes beside the cylinder, above it, and points away from it.
  EXPECT_FALSE(CylTraversal(g, render::Ray{{10, 0, -20}, {0, 0, 1}}).hit());
  EXPECT_FALSE(CylTraversal(g, render::Ray{{0, 5, -20}, {0, 0, 1}}).hit());
  EXPECT_FALSE(CylTraversal(g, render::Ray{{0, 0, 20}, {0, 0, 1}}).hit());
  grid::CylindricalGrid flat = g;
  flat.ny = 1;
  EXPECT_FALSE(CylTraversal(flat, render::Ray{{0, -2, -20}, {0, 0, 1}}).hit());
}

}  // namespace
}  // namespace echo4d::recon
