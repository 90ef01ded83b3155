// Cut-away (issue 16) for the certified cylindrical methods cylcp and cylaeb, through the
// registry's Method::cast: the interval must contain the exact integral over the exact kept
// sub-range. The kept range is found independently in long double (the solid cylinder's
// quadratic and y slab, the crop box's slabs, the plane's crossing, in world coordinates), and
// tests/recon/cyl_reference.h's long-double Gauss–Legendre integration is restricted to it (its
// pieces also cut at the kept range's ends). Random crop boxes and planes, planes through the
// cylinder's axis, a crop box holding the volume (bit for bit unclipped), empty kept regions
// (I = 0, T = 1 exactly), constant fields against the closed form.
//
// Seeded: ECHO4D_CLIP_SEED=<seed> replays a failure (the seed is in every failure message).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "recon/methods/registry.h"
#include "render/clip_region.h"
#include "tests/recon/cyl_reference.h"

namespace echo4d::methods {
namespace {

using recon::cyl_reference::Real;

unsigned seed() {
  const char* text = std::getenv("ECHO4D_CLIP_SEED");
  return text ? static_cast<unsigned>(std::strtoul(text, nullptr, 10)) : 20261226u;
}

std::string replay(unsigned s, int n) {
  return "seed " + std::to_string(s) + " ray " + std::to_string(n) +
         "; replay with ECHO4D_CLIP_SEED=" + std::to_string(s) +
         " build/bin/recon_tests --gtest_filter='CylClipRegion.*'";
}

double uniform(std::mt19937& rng, double lo, double hi) {
  return std::uniform_real_distribution<double>(lo, hi)(rng);
}

struct KeptRange {
  bool hit = false;
  Real t_a = 0, t_b = 0;
};

// Long double, world coordinates, the direction normalized: the solid cylinder r <= R,
// y in [y_0, y_last], the crop box, the half-space, t >= 0.
KeptRange kept_range(const grid::CylindricalGrid& g, const render::Ray& ray,
                     const render::ClipRegion& region) {
  Real u[3], o[3];
  const Real norm = std::sqrt(Real(ray.direction[0]) * ray.direction[0] +
                              Real(ray.direction[1]) * ray.direction[1] +
                              Real(ray.direction[2]) * ray.direction[2]);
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
  slab(1, g.y0, g.y0 + Real(g.ny - 1) * g.dy);
  const Real radius = Real(g.nr - 1) * g.dr;
  const Real a = u[0] * u[0] + u[2] * u[2], b = o[0] * u[0] + o[2] * u[2],
             c = o[0] * o[0] + o[2] * o[2] - radius * radius;
  if (a == 0) {
    if (c > 0) t1 = -1;
  } else {
    const Real disc = b * b - a * c;
    if (disc <= 0) {
      t1 = -1;
    } else {
      const Real root = std::sqrt(disc);
      t0 = std::max(t0, (-b - root) / a);
      t1 = std::min(t1, (-b + root) / a);
    }
  }
  if (region.crop)
    for (int k = 0; k < 3; ++k) slab(k, region.crop->min()[k], region.crop->max()[k]);
  if (region.plane) {
    Real speed = 0, side = -Real(region.plane->offset);
    for (int k = 0; k < 3; ++k) {
      speed += Real(region.plane->normal[k]) * u[k];
      side += Real(region.plane->normal[k]) * o[k];
    }
    if (speed == 0) {
      if (side > 0) t1 = -1;
    } else if (speed > 0) {
      t1 = std::min(t1, -side / speed);
    } else {
      t0 = std::max(t0, -side / speed);
    }
  }
  return {t0 < t1, t0, t1};
}

// cyl_reference::reference_integral restricted to [t_a, t_b]: the same pieces (the traversal's
// crossings and the closest approach to the axis) plus the range's ends, only those inside.
recon::cyl_reference::RefResult reference_in(const grid::CylindricalVolume& v,
                                             const render::Ray& ray, const KeptRange& k, int sub) {
  recon::cyl_reference::RefResult out;
  if (!k.hit) return out;
  const recon::cyl_reference::Reference ref{v};
  std::vector<Real> cuts{k.t_a, k.t_b};
  recon::CylTraversal walk(v.grid(), ray);
  recon::CylSegment s;
  while (walk.next(s))
    for (const Real t : {Real(s.t_enter), Real(s.t_exit)})
      if (t > k.t_a && t < k.t_b) cuts.push_back(t);
  const Real a =
      Real(ray.direction.x()) * ray.direction.x() + Real(ray.direction.z()) * ray.direction.z();
  if (a > 0) {
    const Real ts =
        -(Real(ray.origin.x()) * ray.direction.x() + Real(ray.origin.z()) * ray.direction.z()) / a;
    if (ts > k.t_a && ts < k.t_b) cuts.push_back(ts);
  }
  std::sort(cuts.begin(), cuts.end());
  std::vector<Real> x, w;
  testing::gauss_legendre(10, x, w);
  Real tau = 0;
  const auto depth = [&](Real from, Real to) {
    Real sum = 0;
    for (std::size_t q = 0; q < x.size(); ++q) {
      Real sg, em;
      ref.fields(ray, 0.5L * (from + to) + 0.5L * (to - from) * x[q], sg, em);
      sum += w[q] * sg;
    }
    return 0.5L * (to - from) * sum;
  };
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    if (!(cuts[c + 1] > cuts[c])) continue;
    for (int m = 0; m < sub; ++m) {
      const Real u0 = cuts[c] + (cuts[c + 1] - cuts[c]) * m / sub;
      const Real u1 = cuts[c] + (cuts[c + 1] - cuts[c]) * (m + 1) / sub;
      Real sum = 0;
      for (std::size_t q = 0; q < x.size(); ++q) {
        const Real t = 0.5L * (u0 + u1) + 0.5L * (u1 - u0) * x[q];
        Real sg, em;
        ref.fields(ray, t, sg, em);
        sum += w[q] * em * std::exp(-(tau + depth(u0, t)));
      }
      out.intensity += 0.5L * (u1 - u0) * sum;
      tau += depth(u0, u1);
    }
  }
  out.transparency = std::exp(-tau);
  return out;
}

Eigen::AlignedBox3d cylinder_box(const grid::CylindricalGrid& g) {
  const double r = (g.nr - 1) * g.dr;
  return Eigen::AlignedBox3d(Eigen::Vector3d(-r, g.y0, -r),
                             Eigen::Vector3d(r, g.y0 + (g.ny - 1) * g.dy, r));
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

struct Casters {
  std::vector<const Method*> methods;
  std::vector<std::unique_ptr<Prepared>> prepared;
};

Casters prepare_all(const Scene& scene) {
  Casters c;
  for (const char* name : {"cylcp", "cylaeb"}) {
    const Method& m = *MethodRegistry::builtin().find(name);
    c.methods.push_back(&m);
    c.prepared.push_back(m.prepare(scene, m.parse(name), MethodDefaults{}));
  }
  return c;
}

std::string describe(const render::Ray& ray, const render::ClipRegion& c) {
  std::string s = recon::cyl_reference::describe(ray);
  char text[300];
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

// Returns whether the reference keeps a part of the ray longer than 1e-3.
bool check_ray(const grid::CylindricalVolume& v, const Casters& c, const render::Ray& ray,
               const render::ClipRegion& region, const std::string& where) {
  const KeptRange k = kept_range(v.grid(), ray, region);
  const auto fine = reference_in(v, ray, k, 8), coarse = reference_in(v, ray, k, 4);
  const Real error = std::fabs(fine.intensity - coarse.intensity) + 1e-15L;
  const Real t_error = std::fabs(fine.transparency - coarse.transparency) + 1e-15L;
  for (std::size_t m = 0; m < c.methods.size(); ++m) {
    const render::CertifiedRay r =
        c.methods[m]->cast(*c.prepared[m], ray, 1e-5, render::Rule::automatic, region);
    const std::string what =
        c.methods[m]->info().name + " " + describe(ray, region) + " (" + where + ")";
    EXPECT_LE(Real(r.intensity.lower), fine.intensity + error) << what;
    EXPECT_GE(Real(r.intensity.upper), fine.intensity - error) << what;
    EXPECT_LE(Real(r.transparency.lower), fine.transparency + t_error) << what;
    EXPECT_GE(Real(r.transparency.upper), fine.transparency - t_error) << what;
    EXPECT_TRUE(r.met) << what;
  }
  return k.hit && k.t_b - k.t_a > 1e-3L;
}

TEST(CylClipRegion, RandomCropBoxesAndPlanesContainTheReference) {
  const unsigned s = seed();
  std::mt19937 rng(s);
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), s, 0.6, 1.0);
  const Scene scene(v);
  const Casters c = prepare_all(scene);
  const Eigen::AlignedBox3d box = cylinder_box(v.grid());
  int kept = 0;
  for (int n = 0; n < 36; ++n) {
    render::ClipRegion region;
    const int kind = n % 3;  // crop, plane, both
    Eigen::Vector3d target = point_in(rng, box);
    if (kind != 1) {
      const Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
      region.crop = Eigen::AlignedBox3d(a.cwiseMin(b), a.cwiseMax(b));
      target = point_in(rng, *region.crop);
    }
    if (kind != 0) {
      Eigen::Vector3d normal(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      double offset = normal.dot(point_in(rng, box));
      if (normal.dot(target) > offset && rng() % 4 != 0) {
        normal = -normal;
        offset = -offset;
      }
      region.plane = render::ClipPlane{normal, offset};
    }
    if (check_ray(v, c, through_point(rng, box, target), region, replay(s, n))) ++kept;
  }
  EXPECT_GT(kept, 12) << replay(s, 0);  // not vacuous
}

// Planes through the axis (x cos α + z sin α <= 0: half the volume), rays crossing the axis too.
TEST(CylClipRegion, PlanesThroughTheAxisContainTheReference) {
  const unsigned s = seed();
  std::mt19937 rng(s + 1);
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), s + 1, 0.6, 1.0);
  const Scene scene(v);
  const Casters c = prepare_all(scene);
  const Eigen::AlignedBox3d box = cylinder_box(v.grid());
  for (int n = 0; n < 24; ++n) {
    const double alpha = uniform(rng, 0, 2 * M_PI);
    render::ClipRegion region;
    region.plane = render::ClipPlane{Eigen::Vector3d(std::cos(alpha), 0, std::sin(alpha)), 0};
    // Half the rays through a point of the axis.
    const Eigen::Vector3d target = n % 2 ? Eigen::Vector3d(0, uniform(rng, -1.5, 1.5), 0)
                                         : point_in(rng, box);
    check_ray(v, c, through_point(rng, box, target), region, replay(s, n));
  }
}

TEST(CylClipRegion, ConstantFieldClosedForm) {
  const unsigned s = seed();
  std::mt19937 rng(s + 2);
  grid::CylindricalVolume v(recon::cyl_reference::small_grid(), {"absorption", "emission"});
  const double sigma = 0.5, emission = 0.75;
  for (int k = 0; k < v.grid().nphi; ++k)
    for (int j = 0; j < v.grid().ny; ++j)
      for (int i = 0; i < v.grid().nr; ++i) {
        v.at(0, i, j, k) = static_cast<float>(sigma);
        v.at(1, i, j, k) = static_cast<float>(emission);
      }
  for (auto& x : v.coverage()) x = grid::kMeasured;
  v.unify_axis();
  const Scene scene(v);
  const Casters c = prepare_all(scene);
  const Eigen::AlignedBox3d box = cylinder_box(v.grid());
  for (int n = 0; n < 20; ++n) {
    render::ClipRegion region;
    const Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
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
    const KeptRange k = kept_range(v.grid(), ray, region);
    const Real length = k.hit ? k.t_b - k.t_a : 0;
    const Real t = std::exp(-Real(sigma) * length);
    const Real intensity = Real(emission) / Real(sigma) * (1 - t);
    for (std::size_t m = 0; m < c.methods.size(); ++m) {
      const render::CertifiedRay r =
          c.methods[m]->cast(*c.prepared[m], ray, 1e-6, render::Rule::automatic, region);
      const std::string what = c.methods[m]->info().name + " " + describe(ray, region) + " " +
                               replay(s, n);
      EXPECT_LE(Real(r.intensity.lower), intensity + 1e-16L) << what;
      EXPECT_GE(Real(r.intensity.upper), intensity - 1e-16L) << what;
      EXPECT_LE(Real(r.transparency.lower), t + 1e-16L) << what;
      EXPECT_GE(Real(r.transparency.upper), t - 1e-16L) << what;
    }
  }
}

TEST(CylClipRegion, CropBoxHoldingTheVolumeIsBitIdenticalAndEmptyRegionsAreExact) {
  const unsigned s = seed();
  std::mt19937 rng(s + 3);
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), s + 3, 0.6, 1.0);
  const Scene scene(v);
  const Casters c = prepare_all(scene);
  const Eigen::AlignedBox3d box = cylinder_box(v.grid());
  render::ClipRegion around, empty_crop, empty_plane;
  around.crop = Eigen::AlignedBox3d(box.min() - Eigen::Vector3d::Constant(1),
                                    box.max() + Eigen::Vector3d::Constant(1));
  empty_crop.crop = Eigen::AlignedBox3d(Eigen::Vector3d(20, 0, 0), Eigen::Vector3d(21, 1, 1));
  empty_plane.plane = render::ClipPlane{Eigen::Vector3d(0, 1, 0), -10};  // y <= -10
  for (int n = 0; n < 12; ++n) {
    const render::Ray ray = through_point(rng, box, point_in(rng, box));
    for (std::size_t m = 0; m < c.methods.size(); ++m) {
      const std::string what =
          c.methods[m]->info().name + " " + describe(ray, around) + " " + replay(s, n);
      const render::CertifiedRay plain =
          c.methods[m]->cast(*c.prepared[m], ray, 1e-6, render::Rule::automatic);
      const render::CertifiedRay r =
          c.methods[m]->cast(*c.prepared[m], ray, 1e-6, render::Rule::automatic, around);
      EXPECT_EQ(r.intensity.lower, plain.intensity.lower) << what;
      EXPECT_EQ(r.intensity.upper, plain.intensity.upper) << what;
      EXPECT_EQ(r.transparency.lower, plain.transparency.lower) << what;
      EXPECT_EQ(r.transparency.upper, plain.transparency.upper) << what;
      for (const render::ClipRegion* e : {&empty_crop, &empty_plane}) {
        const render::CertifiedRay z =
            c.methods[m]->cast(*c.prepared[m], ray, 1e-6, render::Rule::automatic, *e);
        EXPECT_EQ(z.intensity.lower, 0) << what;
        EXPECT_EQ(z.intensity.upper, 0) << what;
        EXPECT_EQ(z.transparency.lower, 1) << what;
        EXPECT_EQ(z.transparency.upper, 1) << what;
      }
    }
  }
}

// cylpc (uncertified) marches only the kept range: with steps of 1/64 of min(dr, dy) it agrees
// with the long-double reference over the independently found kept range to the march's own
// discretisation error, and the cut-away changes most of these rays by far more than that.
TEST(CylClipRegion, CylpcMarchesOnlyTheKeptRange) {
  const unsigned s = seed();
  std::mt19937 rng(s + 4);
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), s + 4, 0.6, 1.0);
  const Scene scene(v);
  const Method& cylpc = *MethodRegistry::builtin().find("cylpc");
  ASSERT_TRUE(cylpc.info().clips);
  const auto prepared = cylpc.prepare(scene, cylpc.parse("cylpc:step=0.015625"), MethodDefaults{});
  const Eigen::AlignedBox3d box = cylinder_box(v.grid());
  int changed = 0;
  for (int n = 0; n < 30; ++n) {
    render::ClipRegion region;
    const Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
    if (n % 2 == 0) region.crop = Eigen::AlignedBox3d(a.cwiseMin(b), a.cwiseMax(b));
    const Eigen::Vector3d target = region.crop ? point_in(rng, *region.crop) : point_in(rng, box);
    if (n % 3 != 0) {
      Eigen::Vector3d normal(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      const double offset = normal.dot(target) + uniform(rng, -0.5, 2);
      region.plane = render::ClipPlane{normal, offset};
    }
    const render::Ray ray = through_point(rng, box, target);
    const auto reference = reference_in(v, ray, kept_range(v.grid(), ray, region), 8);
    const render::CertifiedRay clipped =
        cylpc.cast(*prepared, ray, 0, render::Rule::automatic, region);
    const render::CertifiedRay whole = cylpc.cast(*prepared, ray, 0, render::Rule::automatic);
    const std::string what = describe(ray, region) + " " + replay(s, n);
    EXPECT_NEAR(clipped.intensity.estimate, double(reference.intensity),
                2e-3 * (1 + double(reference.intensity)))
        << what;
    EXPECT_NEAR(clipped.transparency.estimate, double(reference.transparency), 2e-3) << what;
    if (std::fabs(whole.intensity.estimate - clipped.intensity.estimate) > 0.05) ++changed;
  }
  EXPECT_GT(changed, 10) << replay(s, 0);  // the cut-away mattered
}

// Splatting keeps or drops each sample whole by its centre: with everything at x > 0 cropped
// away, the pixels farther right of x = 0 than a kernel's support are empty, and the pixels
// farther left are exactly the uncut image's (no kept kernel changed, none removed reaches them).
TEST(CylClipRegion, SplatDropsTheSamplesOutsideTheCutAway) {
  const unsigned s = seed();
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), s + 5, 0.6, 1.0);
  const Scene scene(v);
  const Method& splat = *MethodRegistry::builtin().find("splat");
  ASSERT_TRUE(splat.info().clips);
  const auto prepared = splat.prepare(scene, splat.parse("splat"), MethodDefaults{});
  const double yc = v.grid().y0 + 0.5 * (v.grid().ny - 1) * v.grid().dy;
  const double height_mm = 16;
  const int w = 96, h = 96;
  RenderRequest request(
      render::Camera::orthographic({0, yc, 100}, {0, yc, 0}, {0, 1, 0}, height_mm), w, h);
  const render::Image whole = splat.render(*prepared, request).image;
  for (const bool by_plane : {false, true}) {
    request.clip = {};
    if (by_plane) {
      request.clip.plane = render::ClipPlane{Eigen::Vector3d(2, 0, 0), 0};  // 2x <= 0
    } else {
      request.clip.crop =
          Eigen::AlignedBox3d(Eigen::Vector3d(-50, -50, -50), Eigen::Vector3d(0, 50, 50));
    }
    const render::Image cut = splat.render(*prepared, request).image;
    // A kernel's support radius is 1.25 sample spacings (overlap 0.6), the largest spacing the
    // outer ring's arc r·dφ; the pixel filter adds under a pixel.
    const grid::CylindricalGrid& g = v.grid();
    const double support = 1.25 * std::max({g.dr, g.dy, (g.nr - 1) * g.dr * g.dphi()});
    const double mm_per_px = height_mm / h;
    int empty = 0, same = 0;
    for (int y = 0; y < h; ++y)
      for (int x = 0; x < w; ++x) {
        // The camera looks along −z with y up: image x runs along world −x... or +x; take the
        // pixel ray's own origin to know.
        const double wx = request.camera.pixel_ray(x + 0.5, y + 0.5, w, h).origin.x();
        const std::string what = std::string(by_plane ? "plane" : "crop") + " pixel " +
                                 std::to_string(x) + "," + std::to_string(y);
        if (wx > support + 2 * mm_per_px) {
          EXPECT_EQ(cut.at("estimate", x, y), 0.0f) << what;
          EXPECT_EQ(cut.at("transparency", x, y), 1.0f) << what;
          ++empty;
        } else if (wx < -support - 2 * mm_per_px) {
          EXPECT_EQ(cut.at("estimate", x, y), whole.at("estimate", x, y)) << what;
          if (whole.at("estimate", x, y) > 0) ++same;
        }
      }
    EXPECT_GT(empty, w * h / 8);
    EXPECT_GT(same, w * h / 20);  // the kept side is not vacuously empty
  }
}

// The certified MIP over the kept range: its interval holds the maximum of σ over the range the
// reference keeps, found by sampling the long-double field at 20001 points there. The samples'
// maximum is below the exact one, so the upper bound must reach it; the exact maximum exceeds it
// by at most L·h/2 (h the sample spacing, under 8e-4 mm; L the field's slope along the ray, under
// 2 per mm for values below 0.6 on cells of 1.3 mm × 0.9 mm × 30°), so the lower bound may pass it
// by no more than 2e-3. cylmip-steps (uncertified) is at most the certified upper bound.
TEST(CylClipRegion, TheMipMaximumIsTheKeptRangesMaximum) {
  const unsigned s = seed();
  std::mt19937 rng(s + 6);
  const grid::CylindricalVolume v =
      recon::cyl_reference::random_volume(recon::cyl_reference::small_grid(), s + 6, 0.6, 1.0);
  const Scene scene(v);
  const recon::cyl_reference::Reference ref{v};
  const Method& mip = *MethodRegistry::builtin().find("cylmip");
  const Method& steps = *MethodRegistry::builtin().find("cylmip-steps");
  ASSERT_TRUE(mip.info().clips && steps.info().clips);
  const auto mip_prepared = mip.prepare(scene, mip.parse("cylmip"), MethodDefaults{});
  const auto steps_prepared = steps.prepare(scene, steps.parse("cylmip-steps"), MethodDefaults{});
  const Eigen::AlignedBox3d box = cylinder_box(v.grid());
  const auto sampled_max = [&](const render::Ray& ray, const KeptRange& k) {
    Real best = 0;
    for (int q = 0; q <= 20000; ++q) {
      Real sg, em;
      ref.fields(ray, k.t_a + (k.t_b - k.t_a) * q / 20000, sg, em);
      best = std::max(best, sg);
    }
    return best;
  };
  int lowered = 0, kept = 0;
  for (int n = 0; n < 24; ++n) {
    render::ClipRegion region;
    const Eigen::Vector3d a = point_in(rng, box), b = point_in(rng, box);
    if (n % 2 == 0) region.crop = Eigen::AlignedBox3d(a.cwiseMin(b), a.cwiseMax(b));
    const Eigen::Vector3d target = region.crop ? point_in(rng, *region.crop) : point_in(rng, box);
    if (n % 3 != 0) {
      Eigen::Vector3d normal(uniform(rng, -1, 1), uniform(rng, -1, 1), uniform(rng, -1, 1));
      region.plane = render::ClipPlane{normal, normal.dot(target) + uniform(rng, -0.5, 2)};
    }
    const render::Ray ray = through_point(rng, box, target);
    const KeptRange k = kept_range(v.grid(), ray, region);
    const std::string what = describe(ray, region) + " " + replay(s, n);
    const render::CertifiedRay r =
        mip.cast(*mip_prepared, ray, 1e-4, render::Rule::automatic, region);
    const double plain =
        steps.cast(*steps_prepared, ray, 0, render::Rule::automatic, region).intensity.estimate;
    EXPECT_LE(plain, r.intensity.upper) << what;
    if (!k.hit || !(k.t_b - k.t_a > 1e-6L)) {
      EXPECT_LE(r.intensity.lower, 1e-12) << what;  // nothing (or a sliver) kept
      continue;
    }
    ++kept;
    const Real m = sampled_max(ray, k);
    EXPECT_GE(Real(r.intensity.upper), m - 1e-12L) << what;
    EXPECT_LE(Real(r.intensity.lower), m + 2e-3L) << what;
    EXPECT_TRUE(r.met) << what;
    const KeptRange whole = kept_range(v.grid(), ray, render::ClipRegion{});
    if (sampled_max(ray, whole) > m + 0.05L) ++lowered;
  }
  EXPECT_GT(kept, 12) << replay(s, 0);
  EXPECT_GT(lowered, 4) << replay(s, 0);  // the cut-away mattered
}

}  // namespace
}  // namespace echo4d::methods
