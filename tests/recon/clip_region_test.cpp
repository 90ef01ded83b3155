// Cut-away (issue 16) for the certified rectilinear methods cp, aeb and ftb (and pc, and the
// resampling methods, at the end), through the
// registry's Method::cast: the interval must contain the exact integral over the exact kept
// sub-range of every ray. The reference is independent: the kept range [t_a, t_b] is found in
// long double (the crop box's slabs and the plane's crossing solved directly in world
// coordinates, intersected with the volume's box), and the long-double Gauss–Legendre
// integration of tests/recon/ray_reference.h is restricted to it; it shares no code with
// recon/rectilinear/rect_traversal.cpp. Closed forms on constant volumes, crop boxes equal to the
// bounds (bit for bit the unclipped result), empty kept regions (I = 0, T = 1 exactly), grazing
// planes (at a cell face, nearly parallel, exactly parallel).
//
// Seeded: ECHO4D_CLIP_SEED=<seed> replays a failure (the seed is in every failure message).
#include "render/clip_region.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "recon/methods/registry.h"
#include "tests/random_uniform.h"
#include "tests/recon/ray_reference.h"

namespace echo4d::methods {
namespace {

using testing::Real;
using testing::uniform;

unsigned seed() {
  const char* text = std::getenv("ECHO4D_CLIP_SEED");
  return text ? static_cast<unsigned>(std::strtoul(text, nullptr, 10)) : 20261225u;
}

std::string replay(unsigned s, int n) {
  return "seed " + std::to_string(s) + " ray " + std::to_string(n) +
         "; replay with ECHO4D_CLIP_SEED=" + std::to_string(s) +
         " build/bin/recon_tests --gtest_filter='ClipRegion.*'";
}

// The kept range of the exact ray in long double: volume box ∩ crop box ∩ half-space, t >= 0.
struct KeptRange {
  bool hit = false;
  Real t_a = 0, t_b = 0;
};

KeptRange kept_range(const grid::RectVolume& v, const render::Ray& ray,
                     const render::ClipRegion& region) {
  const Real norm = std::sqrt(static_cast<Real>(ray.direction[0]) * ray.direction[0] +
                              static_cast<Real>(ray.direction[1]) * ray.direction[1] +
                              static_cast<Real>(ray.direction[2]) * ray.direction[2]);
  Real u[3], o[3];
  for (int a = 0; a < 3; ++a) {
    u[a] = ray.direction[a] / norm;
    o[a] = ray.origin[a];
  }
  Real t0 = 0, t1 = INFINITY;
  const auto slab = [&](int a, Real lo, Real hi) {
    if (u[a] == 0) {
      if (o[a] < lo || o[a] > hi) t1 = -1;
      return;
    }
    Real s0 = (lo - o[a]) / u[a], s1 = (hi - o[a]) / u[a];
    if (s0 > s1) std::swap(s0, s1);
    t0 = std::max(t0, s0);
    t1 = std::min(t1, s1);
  };
  for (int a = 0; a < 3; ++a) {
    const Real lo = v.origin()[a];
    slab(a, lo, lo + static_cast<Real>(v.dims()[a] - 1) * v.spacing()[a]);
    if (region.crop) slab(a, region.crop->min()[a], region.crop->max()[a]);
  }
  if (region.plane) {
    Real speed = 0, side = -static_cast<Real>(region.plane->offset);
    for (int a = 0; a < 3; ++a) {
      speed += static_cast<Real>(region.plane->normal[a]) * u[a];
      side += static_cast<Real>(region.plane->normal[a]) * o[a];
    }
    if (speed == 0) {
      if (side > 0) t1 = -1;
    } else if (speed > 0) {
      t1 = std::min(t1, -side / speed);
    } else {
      t0 = std::max(t0, -side / speed);
    }
  }
  KeptRange k;
  k.hit = t0 < t1;
  k.t_a = t0;
  k.t_b = t1;
  return k;
}

// ∫ over [t_a, t_b] only: reference_integral's composite Gauss–Legendre on the brute-force
// cell segments, each cut to the range (σ = ε = 0 elsewhere).
testing::RefIntegral reference_in(const grid::RectVolume& v, const render::Ray& ray,
                                  const KeptRange& k, int pieces, int order = 10) {
  testing::RefIntegral out;
  if (!k.hit) return out;
  std::vector<Real> xn, wn, x3, w3;
  testing::gauss_legendre(order, xn, wn);
  testing::gauss_legendre(3, x3, w3);
  std::array<Real, 3> g0, dg;
  testing::grid_line(v, ray, g0, dg);
  const testing::RefRay cells = testing::reference_cells(v, ray);
  const auto at = [&](const testing::RefSegment& s, Real t) {
    std::array<Real, 3> g;
    for (int a = 0; a < 3; ++a) g[a] = g0[a] + t * dg[a];
    Real sg, em;
    testing::trilinear_ld(v, s.cell, g, sg, em);
    return std::array<Real, 2>{sg, em};
  };
  const auto depth = [&](const testing::RefSegment& s, Real a, Real b) {
    Real sum = 0;
    for (int i = 0; i < 3; ++i) sum += w3[i] * at(s, 0.5L * (a + b) + 0.5L * (b - a) * x3[i])[0];
    return 0.5L * (b - a) * sum;
  };
  Real tau = 0;
  for (const testing::RefSegment& s : cells.segments) {
    const Real lo = std::max(s.t0, k.t_a), hi = std::min(s.t1, k.t_b);
    if (!(lo < hi)) continue;
    const Real h = (hi - lo) / pieces;
    for (int p = 0; p < pieces; ++p) {
      const Real a = lo + p * h, b = a + h;
      Real sum = 0;
      for (int i = 0; i < order; ++i) {
        const Real t = 0.5L * (a + b) + 0.5L * h * xn[i];
        sum += wn[i] * at(s, t)[1] * std::exp(-(tau + depth(s, a, t)));
      }
      out.intensity += 0.5L * h * sum;
      tau += depth(s, a, b);
    }
  }
  out.transparency = std::exp(-tau);
  return out;
}

grid::RectVolume random_volume(std::mt19937& rng) {
  const std::array<int, 3> dims{3 + static_cast<int>(rng() % 6), 3 + static_cast<int>(rng() % 6),
                                3 + static_cast<int>(rng() % 6)};
  grid::RectVolume v(
      dims, Eigen::Vector3d(uniform(rng, -2, 2), uniform(rng, -2, 2), 0.5),
      Eigen::Vector3d(uniform(rng, 0.5, 1.5), uniform(rng, 0.5, 1.5), uniform(rng, 0.5, 1.5)));
  const double density = std::pow(10.0, uniform(rng, -1.5, 0.3));
  for (auto& x : v.sigma_values()) x = density * uniform(rng, 0, 1);
  for (auto& x : v.emission_values()) x = uniform(rng, 0, 1);
  return v;
}

Eigen::Vector3d point_in(std::mt19937& rng, const Eigen::AlignedBox3d& box) {
  Eigen::Vector3d p;
  for (int a = 0; a < 3; ++a) p[a] = uniform(rng, box.min()[a], box.max()[a]);
  return p;
}

render::Ray through_point(std::mt19937& rng, const Eigen::AlignedBox3d& box,
                          const Eigen::Vector3d& target) {
  Eigen::Vector3d d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
  d.normalize();
  return user_ray(target - 2 * box.diagonal().norm() * d, d);
}

render::Ray through(std::mt19937& rng, const Eigen::AlignedBox3d& box) {
  return through_point(rng, box, point_in(rng, box));
}

const char* const kMethods[] = {"cp", "aeb", "ftb"};

struct Prepared3 {
  std::vector<const Method*> methods;
  std::vector<std::unique_ptr<Prepared>> prepared;
};

Prepared3 prepare_all(const Scene& scene) {
  Prepared3 p;
  for (const char* name : kMethods) {
    const Method& m = *MethodRegistry::builtin().find(name);
    p.methods.push_back(&m);
    p.prepared.push_back(m.prepare(scene, m.parse(name), MethodDefaults{}));
  }
  return p;
}

void expect_contains(const render::CertifiedRay& r, Real value, Real error, Real transparency,
                     const std::string& what) {
  EXPECT_LE(static_cast<Real>(r.intensity.lower), value + error) << what;
  EXPECT_GE(static_cast<Real>(r.intensity.upper), value - error) << what;
  EXPECT_LE(static_cast<Real>(r.transparency.lower), transparency + 1e-15L) << what;
  EXPECT_GE(static_cast<Real>(r.transparency.upper), transparency - 1e-15L) << what;
}

std::string describe(const render::Ray& ray, const render::ClipRegion& c) {
  char text[400];
  std::snprintf(text, sizeof text, "ray o=(%.17g,%.17g,%.17g) d=(%.17g,%.17g,%.17g)", ray.origin[0],
                ray.origin[1], ray.origin[2], ray.direction[0], ray.direction[1], ray.direction[2]);
  std::string s = text;
  if (c.crop) {
    std::snprintf(text, sizeof text, " crop (%.17g,%.17g,%.17g)-(%.17g,%.17g,%.17g)",
                  c.crop->min()[0], c.crop->min()[1], c.crop->min()[2], c.crop->max()[0],
                  c.crop->max()[1], c.crop->max()[2]);
    s += text;
  }
  if (c.plane) {
    std::snprintf(text, sizeof text, " plane n=(%.17g,%.17g,%.17g) d=%.17g", c.plane->normal[0],
                  c.plane->normal[1], c.plane->normal[2], c.plane->offset);
    s += text;
  }
  return s;
}

// Each method's interval holds the reference over the kept range, and meets the tolerance where
// the clip is well conditioned.
// Returns whether the reference keeps a non-empty part of the ray.
bool check_ray(const grid::RectVolume& v, const Prepared3& p, const render::Ray& ray,
               const render::ClipRegion& region, const std::string& where, double tolerance = 1e-6,
               bool expect_met = true) {
  const KeptRange k = kept_range(v, ray, region);
  const testing::RefIntegral fine = reference_in(v, ray, k, 16),
                             coarse = reference_in(v, ray, k, 8);
  const Real error = std::fabs(fine.intensity - coarse.intensity) + 1e-17L;
  for (std::size_t m = 0; m < p.methods.size(); ++m) {
    const render::CertifiedRay r =
        p.methods[m]->cast(*p.prepared[m], ray, tolerance, render::Rule::automatic, region);
    const std::string what =
        p.methods[m]->info().name + " " + describe(ray, region) + " (" + where + ")";
    expect_contains(r, fine.intensity, error, fine.transparency, what);
    if (expect_met) {
      EXPECT_TRUE(r.met) << what;
    }
  }
  return k.hit && k.t_b - k.t_a > 1e-3L;
}

TEST(ClipRegion, RandomCropBoxesAndPlanesContainTheReference) {
  const unsigned s = seed();
  std::mt19937 rng(s);
  int kept = 0, shorter = 0;
  for (int volume = 0; volume < 4; ++volume) {
    const grid::RectVolume v = random_volume(rng);
    const Scene scene(v);
    const Prepared3 p = prepare_all(scene);
    const Eigen::AlignedBox3d box = v.bounds();
    for (int n = 0; n < 30; ++n) {
      render::ClipRegion region;
      const int kind = n % 3;  // crop, plane, both
      Eigen::Vector3d target = point_in(rng, box);
      if (kind != 1) {
        Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
        region.crop = Eigen::AlignedBox3d(a.cwiseMin(b), a.cwiseMax(b));
        target = point_in(rng, *region.crop);
      }
      if (kind != 0) {
        // Mostly through the kept side (the target), sometimes the plane removes it.
        Eigen::Vector3d normal(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
        double offset = normal.dot(point_in(rng, box));
        if (normal.dot(target) > offset && rng() % 4 != 0) {
          normal = -normal;
          offset = -offset;
        }
        region.plane = render::ClipPlane{normal, offset};
      }
      const render::Ray ray = through_point(rng, box, target);
      if (check_ray(v, p, ray, region, replay(s, volume * 100 + n))) {
        ++kept;
        // The cut-away matters: most kept parts are shorter than the whole path.
        const KeptRange whole = kept_range(v, ray, render::ClipRegion{});
        const KeptRange part = kept_range(v, ray, region);
        if (part.t_b - part.t_a < 0.9L * (whole.t_b - whole.t_a)) ++shorter;
      }
    }
  }
  // Not a vacuous test: most rays keep something, and the clip shortens most of those.
  EXPECT_GT(kept, 40) << replay(s, 0);
  EXPECT_GT(shorter, 30) << replay(s, 0);
}

// σ, ε constant: I = ε/σ·(1 − e^{−σL}), T = e^{−σL}, L the kept length.
TEST(ClipRegion, ConstantVolumeClosedForm) {
  const unsigned s = seed();
  std::mt19937 rng(s + 1);
  grid::RectVolume v({6, 5, 7}, Eigen::Vector3d(-1, 0.5, 2), Eigen::Vector3d(0.75, 1.1, 0.6));
  const double sigma = 0.8, emission = 0.6;
  for (auto& x : v.sigma_values()) x = sigma;
  for (auto& x : v.emission_values()) x = emission;
  const Scene scene(v);
  const Prepared3 p = prepare_all(scene);
  const Eigen::AlignedBox3d box = v.bounds();
  int kept = 0;
  for (int n = 0; n < 30; ++n) {
    render::ClipRegion region;
    Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
    region.crop = Eigen::AlignedBox3d(a.cwiseMin(b), a.cwiseMax(b));
    const Eigen::Vector3d target = point_in(rng, *region.crop);
    Eigen::Vector3d normal(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
    double offset = normal.dot(point_in(rng, box));
    if (normal.dot(target) > offset) {
      normal = -normal;
      offset = -offset;
    }
    region.plane = render::ClipPlane{normal, offset};
    const render::Ray ray = through_point(rng, box, target);
    const KeptRange k = kept_range(v, ray, region);
    if (k.hit) ++kept;
    const Real length = k.hit ? k.t_b - k.t_a : 0;
    const Real t = std::exp(-sigma * length);
    const Real intensity = emission / static_cast<Real>(sigma) * (1 - t);
    for (std::size_t m = 0; m < p.methods.size(); ++m) {
      const render::CertifiedRay r =
          p.methods[m]->cast(*p.prepared[m], ray, 1e-7, render::Rule::automatic, region);
      expect_contains(r, intensity, 1e-18L, t,
                      p.methods[m]->info().name + " " + describe(ray, region) + " " + replay(s, n));
    }
  }
  EXPECT_EQ(kept, 30) << replay(s, 0);
}

// Exact bounds (origin and spacing dyadic): a crop box equal to them, or holding them, changes
// nothing, bit for bit.
TEST(ClipRegion, CropBoxAtTheBoundsIsBitIdentical) {
  const unsigned s = seed();
  std::mt19937 rng(s + 2);
  grid::RectVolume v({5, 6, 4}, Eigen::Vector3d(-1.5, 0.25, -2), Eigen::Vector3d(0.5, 0.75, 1));
  for (auto& x : v.sigma_values()) x = uniform(rng, 0, 1);
  for (auto& x : v.emission_values()) x = uniform(rng, 0, 1);
  const Scene scene(v);
  const Prepared3 p = prepare_all(scene);
  const Eigen::AlignedBox3d box = v.bounds();
  render::ClipRegion equal, larger, far_plane;
  equal.crop = box;
  larger.crop = Eigen::AlignedBox3d(box.min() - Eigen::Vector3d::Constant(3),
                                    box.max() + Eigen::Vector3d::Constant(0.5));
  far_plane.plane = render::ClipPlane{Eigen::Vector3d(0.3, -0.2, 1), 1e3};  // keeps everything
  for (int n = 0; n < 20; ++n) {
    const render::Ray ray = through(rng, box);
    for (std::size_t m = 0; m < p.methods.size(); ++m) {
      const render::CertifiedRay plain =
          p.methods[m]->cast(*p.prepared[m], ray, 1e-6, render::Rule::automatic);
      for (const render::ClipRegion* region : {&equal, &larger, &far_plane}) {
        const render::CertifiedRay r =
            p.methods[m]->cast(*p.prepared[m], ray, 1e-6, render::Rule::automatic, *region);
        const std::string what =
            p.methods[m]->info().name + " " + describe(ray, *region) + " " + replay(s, n);
        EXPECT_EQ(r.intensity.lower, plain.intensity.lower) << what;
        EXPECT_EQ(r.intensity.upper, plain.intensity.upper) << what;
        EXPECT_EQ(r.intensity.estimate, plain.intensity.estimate) << what;
        EXPECT_EQ(r.transparency.lower, plain.transparency.lower) << what;
        EXPECT_EQ(r.transparency.upper, plain.transparency.upper) << what;
      }
    }
  }
}

TEST(ClipRegion, EmptyKeptRegionIsExactlyNothing) {
  const unsigned s = seed();
  std::mt19937 rng(s + 3);
  grid::RectVolume v({5, 5, 5}, Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  for (auto& x : v.sigma_values()) x = uniform(rng, 0.1, 1);
  for (auto& x : v.emission_values()) x = uniform(rng, 0.1, 1);
  const Scene scene(v);
  const Prepared3 p = prepare_all(scene);
  std::vector<render::ClipRegion> regions(4);
  regions[0].crop = Eigen::AlignedBox3d(Eigen::Vector3d(10, 10, 10), Eigen::Vector3d(11, 11, 11));
  regions[1].plane = render::ClipPlane{Eigen::Vector3d(0.2, 0.3, 1), -50};  // removes everything
  regions[2].crop = Eigen::AlignedBox3d(Eigen::Vector3d(2, 2, 2), Eigen::Vector3d(4, 4, 4));
  regions[2].plane = render::ClipPlane{Eigen::Vector3d(1, 1, 1), 5};  // disjoint from the crop
  regions[3].crop = Eigen::AlignedBox3d(Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(0, 0, 0));
  for (int n = 0; n < 10; ++n) {
    const render::Ray ray = through(rng, v.bounds());
    for (const render::ClipRegion& region : regions) {
      // The third region: only rays whose kept range is empty in the reference too.
      if (kept_range(v, ray, region).hit) continue;
      for (std::size_t m = 0; m < p.methods.size(); ++m) {
        const render::CertifiedRay r =
            p.methods[m]->cast(*p.prepared[m], ray, 1e-6, render::Rule::automatic, region);
        const std::string what =
            p.methods[m]->info().name + " " + describe(ray, region) + " " + replay(s, n);
        EXPECT_EQ(r.intensity.lower, 0) << what;
        EXPECT_EQ(r.intensity.upper, 0) << what;
        EXPECT_EQ(r.transparency.lower, 1) << what;
        EXPECT_EQ(r.transparency.upper, 1) << what;
        EXPECT_TRUE(r.met) << what;
      }
    }
  }
}

// Planes through cell faces (t_plane on a grid plane), nearly parallel to the ray (n·u tiny),
// exactly parallel (kept or removed whole by the side of the origin), crop faces on grid planes.
TEST(ClipRegion, GrazingPlanesAndFacesContainTheReference) {
  const unsigned s = seed();
  std::mt19937 rng(s + 4);
  grid::RectVolume v({6, 5, 5}, Eigen::Vector3d(-1, 0, 0.5), Eigen::Vector3d(0.5, 1, 0.75));
  for (auto& x : v.sigma_values()) x = uniform(rng, 0, 1);
  for (auto& x : v.emission_values()) x = uniform(rng, 0, 1);
  const Scene scene(v);
  const Prepared3 p = prepare_all(scene);
  const Eigen::AlignedBox3d box = v.bounds();
  for (int n = 0; n < 40; ++n) {
    const std::string where = replay(s, n);
    const render::Ray ray = through(rng, box);
    const int axis = static_cast<int>(rng() % 3);
    const double face = v.origin()[axis] + static_cast<double>(1 + rng() % 3) * v.spacing()[axis];
    // A plane on a cell face: x_axis <= face (or >= face).
    render::ClipRegion at_face;
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    normal[axis] = rng() % 2 ? 1 : -1;
    at_face.plane = render::ClipPlane{normal, normal[axis] * face};
    check_ray(v, p, ray, at_face, where + " plane at a face");
    // A crop face on that grid plane.
    render::ClipRegion crop_face;
    Eigen::Vector3d lo = box.min(), hi = box.max();
    (rng() % 2 ? lo : hi)[axis] = face;
    crop_face.crop = Eigen::AlignedBox3d(lo, hi);
    check_ray(v, p, ray, crop_face, where + " crop face on a grid plane");
    // Nearly parallel: n ⟂ u up to a tilt of 1e-12..1e-6, through a point inside.
    Eigen::Vector3d w =
        Eigen::Vector3d(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1))
            .cross(ray.direction);
    w.normalize();
    const double tilt = std::pow(10.0, uniform(rng, -12, -6));
    const Eigen::Vector3d tilted = w + tilt * ray.direction;
    // Through a point of the ray inside the box, so the crossing is inside too.
    const KeptRange whole = kept_range(v, ray, render::ClipRegion{});
    const double t_q = static_cast<double>(whole.t_a + (whole.t_b - whole.t_a) * 0.5L);
    render::ClipRegion grazing;
    grazing.plane = render::ClipPlane{tilted, tilted.dot(ray.origin + t_q * ray.direction)};
    // (A sliver this thin has no certain side: its interval need not meet 1e-6.)
    check_ray(v, p, ray, grazing, where + " grazing plane", 1e-6, false);
    // Exactly parallel: a ray along an axis, the plane's normal orthogonal to it.
    render::Ray along;
    along.origin = point_in(rng, box);
    along.origin[axis] = box.min()[axis] - 1;
    along.direction = Eigen::Vector3d::Zero();
    along.direction[axis] = 1;
    Eigen::Vector3d across = Eigen::Vector3d::Zero();
    across[(axis + 1) % 3] = uniform(rng, -1, 1);
    across[(axis + 2) % 3] = uniform(rng, -1, 1);
    render::ClipRegion parallel;
    parallel.plane = render::ClipPlane{across, across.dot(point_in(rng, box))};
    check_ray(v, p, along, parallel, where + " parallel plane");
  }
}

// pc (uncertified) marches only the kept range: with a step of 1/400 of the volume's spacing it
// agrees with the long-double reference over the independently found kept range to the march's
// discretisation error, and the cut-away changes most of these rays by far more than that.
TEST(ClipRegion, PcMarchesOnlyTheKeptRange) {
  const unsigned s = seed();
  std::mt19937 rng(s + 7);
  int changed = 0;
  for (int volume = 0; volume < 3; ++volume) {
    const grid::RectVolume v = random_volume(rng);
    const Scene scene(v);
    const Method& pc = *MethodRegistry::builtin().find("pc");
    ASSERT_TRUE(pc.info().clips);
    const std::string spec = "pc:step=" + std::to_string(v.spacing().minCoeff() / 400);
    const auto prepared = pc.prepare(scene, pc.parse(spec), MethodDefaults{});
    const Eigen::AlignedBox3d box = v.bounds();
    for (int n = 0; n < 12; ++n) {
      render::ClipRegion region;
      const Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
      if (n % 2 == 0) region.crop = Eigen::AlignedBox3d(a.cwiseMin(b), a.cwiseMax(b));
      const Eigen::Vector3d target = region.crop ? point_in(rng, *region.crop) : point_in(rng, box);
      if (n % 3 != 0) {
        Eigen::Vector3d normal(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
        region.plane = render::ClipPlane{normal, normal.dot(target) + uniform(rng, -0.5, 2)};
      }
      const render::Ray ray = through_point(rng, box, target);
      const testing::RefIntegral reference = reference_in(v, ray, kept_range(v, ray, region), 16);
      const render::CertifiedRay clipped =
          pc.cast(*prepared, ray, 0, render::Rule::automatic, region);
      const render::CertifiedRay whole = pc.cast(*prepared, ray, 0, render::Rule::automatic);
      const std::string what = describe(ray, region) + " " + replay(s, volume * 100 + n);
      EXPECT_NEAR(clipped.intensity.estimate, static_cast<double>(reference.intensity),
                  1e-3 * (1 + static_cast<double>(reference.intensity)))
          << what;
      EXPECT_NEAR(clipped.transparency.estimate, static_cast<double>(reference.transparency), 1e-3)
          << what;
      if (std::fabs(whole.intensity.estimate - clipped.intensity.estimate) > 0.05) ++changed;
    }
  }
  EXPECT_GT(changed, 10) << replay(s, 0);  // the cut-away mattered
}

// The resampling methods clip the resampled volume in the same world frame: resample-cp's
// certified pixels hold resample-pc's fine march of the same cut (up to the march's error), and
// the cut changes the image.
TEST(ClipRegion, ResamplingMethodsClipTheResampledVolume) {
  grid::CylindricalGrid g;
  g.nr = 6;
  g.ny = 5;
  g.nphi = 12;
  g.dr = 1.3;
  g.y0 = -2.0;
  g.dy = 0.9;
  grid::CylindricalVolume cyl(g, {"absorption", "emission"});
  std::mt19937 rng(seed() + 8);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        cyl.at(0, i, j, k) = static_cast<float>(uniform(rng, 0, 0.6));
        cyl.at(1, i, j, k) = static_cast<float>(uniform(rng, 0, 1));
      }
  for (auto& x : cyl.coverage()) x = grid::kMeasured;
  cyl.unify_axis();
  const Scene scene(cyl);
  const Method& cp = *MethodRegistry::builtin().find("resample-cp");
  const Method& pc = *MethodRegistry::builtin().find("resample-pc");
  ASSERT_TRUE(cp.info().clips && pc.info().clips);
  const auto cp_prepared = cp.prepare(scene, cp.parse("resample-cp:spacing=0.5"), MethodDefaults{});
  const auto pc_prepared =
      pc.prepare(scene, pc.parse("resample-pc:spacing=0.5:step=0.005"), MethodDefaults{});
  RenderRequest request(render::Camera::orthographic({3, 8, 30}, {0, 0, 0}, {0, 1, 0}, 16), 24, 24);
  request.tolerance = 1e-4;
  const render::Image whole = cp.render(*cp_prepared, request).image;
  request.clip.plane = render::ClipPlane{Eigen::Vector3d(1, 0.2, 0.3), 0.4};
  request.clip.crop = Eigen::AlignedBox3d(Eigen::Vector3d(-9, -1, -9), Eigen::Vector3d(9, 9, 9));
  const render::Image certified = cp.render(*cp_prepared, request).image;
  const render::Image marched = pc.render(*pc_prepared, request).image;
  int changed = 0;
  for (int y = 0; y < 24; ++y)
    for (int x = 0; x < 24; ++x) {
      const std::string what = "pixel " + std::to_string(x) + "," + std::to_string(y);
      EXPECT_LE(certified.at("lower", x, y), marched.at("estimate", x, y) + 1e-3) << what;
      EXPECT_GE(certified.at("upper", x, y), marched.at("estimate", x, y) - 1e-3) << what;
      if (std::fabs(whole.at("estimate", x, y) - certified.at("estimate", x, y)) > 0.05) ++changed;
    }
  EXPECT_GT(changed, 24 * 24 / 10);
}

}  // namespace
}  // namespace echo4d::methods
