// cp and pc ray casting against closed forms (constant volumes; linear σ with ε = c·σ), against
// the independent long-double reference of tests/recon/ray_reference.h on random volumes and
// rays, the measured convergence order of pc, and thread-count independence of images.
#include "recon/rectilinear/rect_raycast.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <cmath>
#include <cstring>
#include <random>

#include "recon/rectilinear/rect_aeb.h"
#include "tests/recon/ray_reference.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::recon {
namespace {

using grid::RectVolume;
using render::Ray;
using testing::Real;

Ray make_ray(Eigen::Vector3d origin, Eigen::Vector3d direction) {
  return Ray{origin, direction.normalized()};
}

// Length of the ray inside the box, from the independent reference, in long double.
Real inside_length(const RectVolume& v, const Ray& ray) {
  const auto r = testing::reference_cells(v, ray);
  return r.hit ? r.t_exit - r.t_enter : 0;
}

// Direct containment, no slack: the certified interval must hold the integral along the exact
// ray (cp widens its traversal path's bounds by the geometry allowance,
// recon/rectilinear/rect_traversal.h), and the long-double references are exact to ~1e-19 relative,
// far inside any interval's outward rounding.
void expect_contains(const render::Amended& a, Real exact, const std::string& ctx) {
  EXPECT_LE(static_cast<Real>(a.lower), exact) << ctx;
  EXPECT_GE(static_cast<Real>(a.upper), exact) << ctx;
  EXPECT_LE(a.lower, a.estimate) << ctx;
  EXPECT_LE(a.estimate, a.upper) << ctx;
}

std::vector<Ray> probe_rays(const RectVolume& v, unsigned seed, int count) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  const Eigen::Vector3d lo = v.bounds().min(), ext = v.bounds().diagonal();
  std::vector<Ray> rays;
  // Fixed special rays first: axis-aligned, in a face, origin inside.
  const Eigen::Vector3d c = v.bounds().center();
  rays.push_back(make_ray(c - 3 * ext.x() * Eigen::Vector3d::UnitX(), {1, 0, 0}));
  rays.push_back(make_ray(Eigen::Vector3d(c.x(), lo.y() + v.spacing().y(), lo.z() - 1), {0, 0, 1}));
  rays.push_back(make_ray(c, {0.3, -0.5, 0.8}));
  while (static_cast<int>(rays.size()) < count) {
    Eigen::Vector3d o, target;
    for (int a = 0; a < 3; ++a) {
      o[a] = lo[a] - ext[a] + 3 * ext[a] * u(rng);
      target[a] = lo[a] + ext[a] * u(rng);
    }
    if ((target - o).norm() == 0) continue;
    rays.push_back(make_ray(o, target - o));
  }
  return rays;
}

TEST(PcRaycast, ConstantVolumeIsExactForAnyStep) {
  const RectVolume v = constant_volume({5, 4, 6}, {1, -2, 0.5}, {0.7, 1.3, 0.4}, 0.8, 1.7);
  for (const Ray& ray : probe_rays(v, 5, 20)) {
    const Real L = inside_length(v, ray);
    const Real exact_i = 1.7L / 0.8L * -std::expm1(-0.8L * L);
    const Real exact_t = std::exp(-0.8L * L);
    for (double step : {0.05, 0.37, 1.0, 100.0}) {
      const render::PcResult r = cast_pc(v, ray, render::PcOptions{step});
      EXPECT_NEAR(r.intensity, static_cast<double>(exact_i), 1e-13) << "step " << step;
      EXPECT_NEAR(r.transparency, static_cast<double>(exact_t), 1e-13) << "step " << step;
    }
  }
}

TEST(PcRaycast, ZeroAbsorptionUsesTheLimit) {
  const RectVolume v = constant_volume({3, 3, 3}, {0, 0, 0}, {1, 1, 1}, 0.0, 2.0);
  const Ray ray = make_ray({-1, 0.5, 0.5}, {1, 0, 0});
  const render::PcResult r = cast_pc(v, ray, render::PcOptions{0.3});
  EXPECT_NEAR(r.intensity, 4.0, 1e-14);
  EXPECT_EQ(r.transparency, 1.0);
}

TEST(PcRaycast, MissingRayIsEmpty) {
  const RectVolume v = constant_volume({3, 3, 3}, {0, 0, 0}, {1, 1, 1}, 1.0, 1.0);
  const render::PcResult r = cast_pc(v, make_ray({-1, 5, 0.5}, {1, 0, 0}), render::PcOptions{0.1});
  EXPECT_EQ(r.intensity, 0.0);
  EXPECT_EQ(r.transparency, 1.0);
}

RectVolume random_volume(unsigned seed, std::array<int, 3> dims, double sigma_scale,
                         double emission_scale) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  RectVolume v(dims, Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5),
               Eigen::Vector3d(0.5 + u(rng), 0.5 + u(rng), 0.5 + u(rng)));
  for (auto& s : v.sigma_values()) s = sigma_scale * u(rng);
  for (auto& e : v.emission_values()) e = emission_scale * u(rng);
  return v;
}

// The error of pc against the exact integral as the step halves. Midpoint sampling of each step
// is a midpoint rule for both the optical depth and the emission, so the error falls as S²
// (second order) on piecewise-smooth trilinear data: the kinks at cell faces cost O(S²) each and
// their number is fixed. (A left-endpoint Riemann sum, as in most production ray casters, would
// be first order; the brief's "order ≈ 1" expectation does not hold for midpoint sampling.)
// A single ray's error oscillates in sign with where the faces fall between samples, so the
// order is measured on the mean absolute error over many rays, over the last three halvings.
TEST(PcRaycast, ConvergesAtSecondOrderAsTheStepHalves) {
  const RectVolume v = random_volume(42, {6, 5, 7}, 0.8, 1.0);
  constexpr int kHalvings = 7;
  std::vector<double> mean_error(kHalvings, 0.0);
  int rays = 0;
  for (const Ray& ray : probe_rays(v, 9, 60)) {
    const auto ref = testing::reference_integral(v, ray);
    if (ref.intensity < 0.05L) continue;  // grazing rays add only noise
    ++rays;
    for (int m = 0; m < kHalvings; ++m) {
      const double step = 0.25 * std::ldexp(1.0, -m);
      const render::PcResult r = cast_pc(v, ray, render::PcOptions{step});
      mean_error[m] += std::fabs(static_cast<double>(r.intensity - ref.intensity));
    }
  }
  ASSERT_GE(rays, 30);
  std::string trace;
  for (double e : mean_error) trace += std::to_string(e / rays) + " ";
  const double order = std::log2(mean_error[3] / mean_error[6]) / 3;
  EXPECT_NEAR(order, 2.0, 0.25) << "mean errors " << trace;
  std::printf("pc measured order %.3f (mean |error| per halving: %s)\n", order, trace.c_str());
}

TEST(CpRaycast, ConstantVolumeContainsTheClosedFormAndMeetsTheTolerance) {
  for (double sigma : {0.0, 1e-3, 0.8, 5.0}) {
    const RectVolume v = constant_volume({5, 4, 6}, {1, -2, 0.5}, {0.7, 1.3, 0.4}, sigma, 1.7);
    for (const Ray& ray : probe_rays(v, 17, 16)) {
      const Real L = inside_length(v, ray);
      const Real exact = sigma == 0 ? 1.7L * L : 1.7L / sigma * -std::expm1(-sigma * L);
      for (double tol : {1e-2, 1e-6, 1e-10, 1e-12}) {
        const render::CertifiedRay r = cast_cp(v, ray, CpOptions{tol});
        const std::string ctx = "sigma " + std::to_string(sigma) + " tol " + std::to_string(tol);
        expect_contains(r.intensity, exact, ctx);
        expect_contains(r.transparency, std::exp(-sigma * L), ctx);
        EXPECT_TRUE(r.met) << ctx << " width " << r.intensity.width();
        EXPECT_LE(r.intensity.width(), tol) << ctx;
      }
    }
  }
}

// Linear σ with ε = c·σ: I = c·(1 − T) and T = exp(−L·σ(midpoint)) exactly (σ is linear along
// the ray, so its integral is the midpoint value times the length). Dyadic σ0, gradient, c and
// spacing make every sample exactly the linear function, so the closed form is exact for the
// data; the midpoint is on the exact ray (direction normalised in long double, as the
// reference's contract).
TEST(CpRaycast, LinearAbsorptionWithProportionalEmission) {
  const Eigen::Vector3d g(0.0625, 0.125, 0.03125);
  const double c = 2.5;
  const RectVolume v =
      linear_volume({7, 6, 5}, {0, 0, 0}, {1, 0.75, 1.5}, 0.125, g, c * 0.125, c * g);
  for (const Ray& ray : probe_rays(v, 23, 24)) {
    const auto cells = testing::reference_cells(v, ray);
    if (!cells.hit) continue;
    const Real norm = std::sqrt(static_cast<Real>(ray.direction[0]) * ray.direction[0] +
                                static_cast<Real>(ray.direction[1]) * ray.direction[1] +
                                static_cast<Real>(ray.direction[2]) * ray.direction[2]);
    Eigen::Matrix<Real, 3, 1> mid;
    for (int a = 0; a < 3; ++a)
      mid[a] = ray.origin[a] + 0.5L * (cells.t_enter + cells.t_exit) * ray.direction[a] / norm;
    const Real sigma_mid = 0.125L + g.x() * mid[0] + g.y() * mid[1] + g.z() * mid[2];
    const Real T = std::exp(-(cells.t_exit - cells.t_enter) * sigma_mid);
    for (double tol : {1e-3, 1e-9}) {
      const render::CertifiedRay r = cast_cp(v, ray, CpOptions{tol});
      expect_contains(r.intensity, c * (1 - T), "tol " + std::to_string(tol));
      expect_contains(r.transparency, T, "tol " + std::to_string(tol));
      EXPECT_TRUE(r.met);
    }
  }
}

// Random volumes and rays against the long-double Gauss–Legendre reference, every rule.
TEST(CpRaycast, ContainsTheReferenceOnRandomVolumes) {
  const unsigned seed = 777;
  int cases = 0;
  for (int trial = 0; trial < 12; ++trial) {
    const RectVolume v = random_volume(seed + trial, {4 + trial % 3, 5, 3 + trial % 4},
                                       trial % 2 ? 2.0 : 0.3, trial % 3 ? 1.0 : 50.0);
    for (const Ray& ray : probe_rays(v, seed * 31 + trial, 10)) {
      const auto ref = testing::reference_integral(v, ray);
      for (render::Rule rule : {render::Rule::automatic, render::Rule::power, render::Rule::simpson,
                                render::Rule::trapezoid}) {
        for (double tol : {1e-2, 1e-6, 1e-10}) {
          if (rule == render::Rule::trapezoid && tol < 1e-8) continue;  // work cap of R's rule
          const render::CertifiedRay r = cast_cp(v, ray, CpOptions{tol, rule});
          const std::string ctx =
              "seed " + std::to_string(seed) + " trial " + std::to_string(trial) + " rule " +
              std::string(render::rule_name(rule)) + " tol " + std::to_string(tol);
          expect_contains(r.intensity, ref.intensity, ctx);
          expect_contains(r.transparency, ref.transparency, ctx);
          EXPECT_TRUE(r.met) << ctx << " width " << r.intensity.width();
          ++cases;
          if (HasFailure()) return;
        }
      }
    }
  }
  EXPECT_GT(cases, 1000);
}

// Rays where the rounding of the geometry matters, on volumes whose world-to-grid conversion is
// inexact (random non-dyadic origin and spacing): in a face and along an edge (origins computed
// as origin + m·spacing, a few ulps off the plane on either side, and nudged one ulp further
// each way), axis-aligned along sample lines, diagonally through sample points, from inside and
// from a sample point, grazing an edge of the box, and nearly parallel to a face. `tag` names
// the kind for the failure message.
struct TaggedRay {
  std::string tag;
  Ray ray;
};

std::vector<TaggedRay> hard_rays(const RectVolume& v) {
  const Eigen::Vector3d vo = v.origin(), sp = v.spacing();
  const auto plane = [&](int a, int m) { return vo[a] + m * sp[a]; };
  const Eigen::Vector3d lo = v.bounds().min(), hi = v.bounds().max(), mid = v.bounds().center();
  std::vector<TaggedRay> out;
  for (int a = 0; a < 3; ++a) {
    const int b = (a + 1) % 3, c = (a + 2) % 3;
    for (int m : {0, 1, v.dims()[a] - 1}) {
      for (int nudge : {-1, 0, 1}) {
        double face = plane(a, m);
        if (nudge != 0) face = std::nextafter(face, static_cast<float>(nudge) * INFINITY);
        // In the face (plane a), along b, from outside, both ways.
        Eigen::Vector3d o = mid;
        o[a] = face;
        o[b] = lo[b] - 1;
        Eigen::Vector3d d = Eigen::Vector3d::Zero();
        d[b] = 1;
        out.push_back({"face a" + std::to_string(a) + " m" + std::to_string(m) + " nudge " +
                           std::to_string(nudge),
                       make_ray(o, d)});
        o[b] = hi[b] + 1;
        out.push_back({"face back a" + std::to_string(a) + " m" + std::to_string(m) + " nudge " +
                           std::to_string(nudge),
                       make_ray(o, -d)});
        // Along an edge: also on a plane of c.
        for (int k : {0, v.dims()[c] - 1}) {
          Eigen::Vector3d e = o;
          e[c] = plane(c, k);
          e[b] = lo[b] - 0.5;
          out.push_back({"edge a" + std::to_string(a) + " m" + std::to_string(m) + " c" +
                             std::to_string(k) + " nudge " + std::to_string(nudge),
                         make_ray(e, d)});
        }
        // Nearly parallel to the face: drifting in or out by ~1e-17 per unit length.
        // ("ill-conditioned": the drift is below the position rounding over the box.)
        for (const auto& [drift, name] : {std::pair{1e-17, "ill-conditioned parallel +1e-17"},
                                          std::pair{-1e-17, "ill-conditioned parallel -1e-17"},
                                          std::pair{1e-12, "parallel 1e-12"}}) {
          Eigen::Vector3d p = o, q = d;
          p[b] = lo[b] - 1;
          q[a] = drift;
          out.push_back({std::string(name) + " a" + std::to_string(a) + " m" + std::to_string(m) +
                             " nudge " + std::to_string(nudge),
                         make_ray(p, q)});
        }
      }
    }
    // Grazing the edge where planes a = 0 and b = 0 meet: tangent to the box there, from outside,
    // offset by ±(a few ulps) across the edge.
    for (double offset : {-1e-15, 0.0, 1e-15}) {
      Eigen::Vector3d d = Eigen::Vector3d::Zero();
      d[a] = 1;
      d[b] = -1;
      Eigen::Vector3d edge = mid;
      edge[a] = lo[a] + offset;
      edge[b] = lo[b] + offset;
      out.push_back({"graze a" + std::to_string(a) + " offset " + std::to_string(offset),
                     make_ray(edge - 2 * d.normalized(), d)});
    }
  }
  // Diagonally through sample points (i, i, i) and through the box's corner.
  const Eigen::Vector3d diagonal = sp.normalized();
  out.push_back({"samples diagonal", make_ray(vo - 2 * diagonal, diagonal)});
  out.push_back({"corner diagonal", make_ray(lo - Eigen::Vector3d::Ones(), {1, 1, 1})});
  out.push_back({"corner back", make_ray(hi + Eigen::Vector3d::Ones(), {-1, -1, -1})});
  // From inside: the centre, a sample point, a point of a face.
  out.push_back({"inside centre", make_ray(mid, {0.3, -0.5, 0.8})});
  out.push_back({"inside sample", make_ray(vo + sp, {-0.2, 0.7, 0.1})});
  Eigen::Vector3d on_face = mid;
  on_face[0] = lo[0];
  out.push_back({"on face inward", make_ray(on_face, {1, 0.3, -0.2})});
  out.push_back({"on face outward", make_ray(on_face, {-1, 0.3, -0.2})});
  // Axis-aligned along interior sample lines.
  for (int a = 0; a < 3; ++a) {
    Eigen::Vector3d o = vo + sp;
    o[a] = lo[a] - 1;
    Eigen::Vector3d d = Eigen::Vector3d::Zero();
    d[a] = 1;
    out.push_back({"sample line a" + std::to_string(a), make_ray(o, d)});
  }
  return out;
}

// The certified interval contains the exact ray's integral for every hard ray, with no slack,
// and the geometry allowance stays tiny: the tolerance is met, and the width at a loose
// tolerance on a constant volume (whose path bounds are exact to rounding) is within 1e-12 of
// the intensity.
TEST(CpRaycast, HardRaysContainTheReference) {
  const unsigned seed = 4242;
  int hits = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const RectVolume v = random_volume(seed + trial, {5 + trial % 2, 4, 6 - trial % 3},
                                       trial % 2 ? 2.0 : 0.3, trial % 3 ? 1.0 : 50.0);
    for (const TaggedRay& t : hard_rays(v)) {
      const auto ref = testing::reference_integral(v, t.ray);
      hits += ref.intensity > 0 ? 1 : 0;
      for (double tol : {1e-3, 1e-9}) {
        const render::CertifiedRay r = cast_cp(v, t.ray, CpOptions{tol});
        const std::string ctx = "seed " + std::to_string(seed) + " trial " + std::to_string(trial) +
                                " " + t.tag + " tol " + std::to_string(tol) +
                                " (replay: --gtest_filter=CpRaycast.HardRaysContainTheReference)";
        expect_contains(r.intensity, ref.intensity, ctx);
        expect_contains(r.transparency, ref.transparency, ctx);
        // A ray nearly parallel to a face crosses it at an ill-conditioned parameter: where the
        // exact ray leaves the box is known only to ~(position rounding)/(drift), and the
        // interval rightly says so. Every other ray meets the tolerance.
        if (t.tag.rfind("ill-conditioned", 0) != 0) {
          EXPECT_TRUE(r.met) << ctx << " width " << r.intensity.width();
        }
        if (HasFailure()) return;
      }
    }
  }
  EXPECT_GT(hits, 200);
}

// The allowance is tiny: on a constant volume (whose path bounds are exact to rounding) and on
// a noisy one, every hard ray but the ill-conditioned nearly parallel ones meets a tolerance of
// 1e-11 of its intensity.
TEST(CpRaycast, GeometryAllowanceIsTiny) {
  int checked = 0;
  for (const RectVolume& v :
       {constant_volume({6, 5, 7}, {0.1, -0.3, 0.7}, {0.7, 1.3, 0.4}, 0.8, 1.7),
        random_volume(77, {6, 5, 7}, 1.0, 1.0)}) {
    for (const TaggedRay& t : hard_rays(v)) {
      if (t.tag.rfind("ill-conditioned", 0) == 0) continue;
      const auto ref = testing::reference_integral(v, t.ray);
      const double tolerance = 1e-11 * (1 + static_cast<double>(ref.intensity));
      const render::CertifiedRay r = cast_cp(v, t.ray, CpOptions{tolerance});
      EXPECT_TRUE(r.met) << t.tag << " width " << r.intensity.width() << " tolerance " << tolerance;
      ++checked;
    }
  }
  EXPECT_GT(checked, 100);
}

// Behind opaque matter a piece's rounding error reaches the pixel only through the transparency
// in front of it, and the allowance weighs it so (GeometryAllowance::add_piece). Without that
// weight the width of these rays (σ from 100 to 300, I about 0.009, T down to 1e-500) stopped
// near 2.3e-10 whatever the tolerance; now 1e-11 is met, and every interval holds the long-double
// reference.
TEST(CpRaycast, OpaqueVolumesMeetTightTolerances) {
  const unsigned seed = 4242;
  RectVolume v = random_volume(seed, {9, 8, 10}, 1.0, 1.0);
  for (auto& s : v.sigma_values()) s = 100 + 200 * s;
  const RectHierarchy hierarchy(v);
  int rays = 0;
  std::array<double, 3> widest{0, 0, 0};  // cp, aeb, ftb
  for (const Ray& ray : probe_rays(v, seed, 60)) {
    // σ·h must stay small for the reference's Gauss–Legendre pieces to resolve e^{−∫σ}: 16
    // pieces per cell (the default) left errors near 1e-8 here; 256 and 512 agree to 1e-16.
    const auto ref = testing::reference_integral(v, ray, 256);
    if (ref.transparency > 1e-3L) continue;  // rays that miss or graze: not what this tests
    const auto finer = testing::reference_integral(v, ray, 512);
    ASSERT_LT(std::fabs(finer.intensity - ref.intensity), 1e-16L);
    const double tolerance = 1e-11;
    const std::string ctx = "seed " + std::to_string(seed) + " ray " + std::to_string(rays) +
                            " (replay: recon_tests --gtest_filter=CpRaycast.OpaqueVolumes*)";
    const std::array<std::pair<const char*, render::CertifiedRay>, 3> results{
        {{"cp", cast_cp(v, ray, CpOptions{tolerance})},
         {"aeb", cast_aeb(hierarchy, ray, AebOptions{tolerance})},
         {"ftb", cast_ftb(hierarchy, ray, FtbOptions{tolerance})}}};
    for (const auto& [method, r] : results) {
      expect_contains(r.intensity, ref.intensity, ctx + " " + method);
      EXPECT_TRUE(r.met) << ctx << " " << method << " width " << r.intensity.width();
      double& w = widest[method[0] == 'c' ? 0 : method[0] == 'a' ? 1 : 2];
      w = std::max(w, r.intensity.width());
    }
    ++rays;
  }
  EXPECT_GT(rays, 30);
  std::printf(
      "opaque volume: %d rays, widest interval at tolerance 1e-11: cp %.3g, aeb %.3g, "
      "ftb %.3g\n",
      rays, widest[0], widest[1], widest[2]);
}

// A dense volume: the ray becomes opaque early; the back is bounded, not integrated, and the
// result still contains the closed form.
TEST(CpRaycast, OpaqueRaysTerminateEarlyWithValidBounds) {
  const RectVolume v = constant_volume({40, 3, 3}, {0, 0, 0}, {1, 1, 1}, 3.0, 1.0);
  const Ray ray = make_ray({-1, 1.5, 1.5}, {1, 0, 0});
  const render::CertifiedRay r = cast_cp(v, ray, CpOptions{1e-6});
  const Real exact = 1.0L / 3 * -std::expm1(-3.0L * 39);
  expect_contains(r.intensity, exact, "opaque");
  EXPECT_TRUE(r.met);
  EXPECT_TRUE(r.terminated_early);
  EXPECT_LT(r.quadratures, 10);
  EXPECT_EQ(r.segments, 39);
}

// A stopped traversal (CpOptions::emission_bound): behind an opaque front slab the rest of the
// ray is bounded by T̄·ε̄·(path left) instead of visited. Bright random cells behind the slab
// and random cells in front; both settings must contain the independent reference and meet δ.
TEST(CpRaycast, EmissionBoundStopsTheTraversalWithValidBounds) {
  const unsigned seed = 2024;
  int stopped = 0;
  for (int trial = 0; trial < 6; ++trial) {
    RectVolume v = random_volume(seed + trial, {24, 4, 4}, 1.0, 1.0);
    // Samples x = 3..6 opaque (σ = 40: cells 3-5 have depth ≥ 40 each), emission ≤ 1.
    for (int k = 0; k < 4; ++k)
      for (int j = 0; j < 4; ++j)
        for (int i = 3; i < 7; ++i) v.sigma_values()[v.index(i, j, k)] = 40.0;
    const auto& e = v.emission_values();
    const double bound = *std::max_element(e.begin(), e.end());
    for (const Ray& ray :
         {make_ray({-1, 1.5, 1.2}, {1, 0.01, 0.02}), make_ray({-2, 0.3, 2.9}, {1, 0.1, -0.05})}) {
      const auto ref = testing::reference_integral(v, ray);
      for (double tol : {1e-3, 1e-8}) {
        CpOptions options{tol};
        const render::CertifiedRay full = cast_cp(v, ray, options);
        options.emission_bound = bound;
        const render::CertifiedRay r = cast_cp(v, ray, options);
        const std::string ctx = "seed " + std::to_string(seed) + " trial " + std::to_string(trial) +
                                " tol " + std::to_string(tol);
        expect_contains(full.intensity, ref.intensity, ctx);
        expect_contains(r.intensity, ref.intensity, ctx + " (bound)");
        expect_contains(r.transparency, ref.transparency, ctx + " (bound)");
        EXPECT_TRUE(r.met) << ctx << " width " << r.intensity.width();
        EXPECT_LE(r.segments, full.segments) << ctx;
        stopped += r.segments < full.segments;
      }
    }
  }
  EXPECT_GT(stopped, 12);  // the opaque slab stops most traversals
}

// Nearly constant cells are bounded by PCB from their corner extremes (no quadrature) when
// that meets the segment's tolerance: exactly constant σ (its own fast path) and σ with a
// relative ripple of 1e-9; the bounds must contain the reference.
TEST(CpRaycast, CornerBoundedSegmentsContainTheReference) {
  const unsigned seed = 31;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  long corner_bounded = 0;
  for (int trial = 0; trial < 8; ++trial) {
    RectVolume v = constant_volume({6, 5, 4}, {0, 0, 0}, {1, 1, 1}, 0.3 + trial, 0.7);
    for (double& x : v.emission_values()) x *= 1 + 1e-9 * u(rng);
    if (trial % 2)
      for (double& x : v.sigma_values()) x *= 1 + 1e-9 * u(rng);
    for (const Ray& ray : probe_rays(v, seed + trial, 8)) {
      const auto ref = testing::reference_integral(v, ray);
      for (double tol : {1e-3, 1e-7}) {
        const render::CertifiedRay r = cast_cp(v, ray, CpOptions{tol});
        const std::string ctx = "seed " + std::to_string(seed) + " trial " + std::to_string(trial) +
                                " tol " + std::to_string(tol);
        expect_contains(r.intensity, ref.intensity, ctx);
        expect_contains(r.transparency, ref.transparency, ctx);
        EXPECT_TRUE(r.met) << ctx;
        corner_bounded += r.corner_bounded;
      }
    }
  }
  EXPECT_GT(corner_bounded, 100);
}

TEST(CpRaycast, MissingRayIsExactlyEmpty) {
  const RectVolume v = constant_volume({3, 3, 3}, {0, 0, 0}, {1, 1, 1}, 1.0, 1.0);
  const render::CertifiedRay r = cast_cp(v, make_ray({-1, 5, 0.5}, {1, 0, 0}), CpOptions{1e-9});
  EXPECT_EQ(r.intensity.lower, 0.0);
  EXPECT_EQ(r.intensity.upper, 0.0);
  EXPECT_EQ(r.transparency.lower, 1.0);
  EXPECT_EQ(r.segments, 0);
  EXPECT_TRUE(r.met);
}

// pc converges to the certified value: the cp interval at 1e-12 serves as the exact value.
TEST(CpRaycast, PcConvergesToTheCertifiedValue) {
  const RectVolume v = random_volume(99, {5, 5, 5}, 1.0, 1.0);
  const Ray ray = make_ray({-3, 0.4, 0.7}, {1, 0.2, 0.3});
  const render::CertifiedRay cp = cast_cp(v, ray, CpOptions{1e-12});
  ASSERT_TRUE(cp.met);
  double previous = INFINITY;
  for (int m = 0; m < 6; ++m) {
    const double step = 0.5 * std::ldexp(1.0, -m);
    const double err =
        std::fabs(cast_pc(v, ray, render::PcOptions{step}).intensity - cp.intensity.estimate);
    EXPECT_LT(err, previous) << "step " << step;
    previous = err;
  }
  EXPECT_LT(previous, 1e-4);
}

TEST(CpRender, ImagesDoNotDependOnTheThreadCount) {
  const RectVolume v = random_volume(5, {6, 6, 6}, 1.0, 1.0);
  const auto camera = render::Camera::framing(v.bounds(), 40.0 / 30.0);
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  const render::Image one = render_cp(v, camera, 40, 30, CpOptions{1e-6});
  const render::Image pc_one = render_pc(v, camera, 40, 30, render::PcOptions{0.1});
  omp_set_num_threads(2);
  const render::Image two = render_cp(v, camera, 40, 30, CpOptions{1e-6});
  const render::Image pc_two = render_pc(v, camera, 40, 30, render::PcOptions{0.1});
  omp_set_num_threads(saved);
  for (const char* layer : {"estimate", "lower", "upper", "error"})
    EXPECT_EQ(0, std::memcmp(one.layer(layer).data(), two.layer(layer).data(),
                             one.layer(layer).size() * sizeof(float)))
        << layer;
  EXPECT_EQ(pc_one.layer("estimate"), pc_two.layer("estimate"));
  // The image is not trivially empty.
  EXPECT_GT(*std::max_element(one.layer("lower").begin(), one.layer("lower").end()), 0.1f);
}

}  // namespace
}  // namespace echo4d::recon
