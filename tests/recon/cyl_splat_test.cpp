// Elliptical splatting of cylindrical volumes (recon/splat/cyl_splat.h), against independent
// answers: the thin-medium image integral against an exact Gauss quadrature of the
// trilinear-cylindrical emission, single footprints against the Gaussian's closed-form line
// integral along the camera's own pixel rays, visibility order with opaque samples, thread-count
// independence, and the hierarchical option's effect on the thin-medium total.
#include "recon/splat/cyl_splat.h"

#include <gtest/gtest.h>
#include <omp.h>

#include <Eigen/Dense>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <random>

#include "recon/grid/cylindrical.h"
#include "render/camera.h"
#include "render/util/error.h"

namespace echo4d::recon {
namespace {

constexpr double kPi = std::numbers::pi;

grid::CylindricalGrid make_grid(int nr, int ny, int nphi, double dr, double dy, double y0) {
  grid::CylindricalGrid g;
  g.nr = nr;
  g.ny = ny;
  g.nphi = nphi;
  g.dr = dr;
  g.dy = dy;
  g.y0 = y0;
  g.phi0 = 0.1;
  return g;
}

// A smooth, optically thin emission ε = 1 + 0.3·x/R + 0.05·y (σ = 0): single-valued at the axis.
grid::CylindricalVolume thin_volume(const grid::CylindricalGrid& g) {
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  const double radius = (g.nr - 1) * g.dr;
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const Eigen::Vector3d p = g.cartesian(i, j, k);
        v.at(1, i, j, k) = static_cast<float>(1.0 + 0.3 * p.x() / radius + 0.05 * p.y());
        v.coverage()[g.index(i, j, k)] = grid::kMeasured;
      }
  v.unify_axis();
  return v;
}

// ∫ ε dV of the trilinear (r, y, φ) interpolant by 2-point Gauss–Legendre per cell in each
// index direction: the integrand r·(trilinear) is of degree ≤ 2 in r and 1 in y and φ inside a
// cell, so the rule is exact up to rounding. Uses only CylindricalVolume::sample.
double exact_emission_integral(const grid::CylindricalVolume& v) {
  const grid::CylindricalGrid& g = v.grid();
  const double gauss[2] = {0.5 - 0.5 / std::sqrt(3.0), 0.5 + 0.5 / std::sqrt(3.0)};
  double total = 0;
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j + 1 < g.ny; ++j)
      for (int i = 0; i + 1 < g.nr; ++i)
        for (double a : gauss)
          for (double b : gauss)
            for (double c : gauss) {
              const double ri = i + a, yj = j + b, pk = k + c;
              // Weight 1/8 per point; Jacobian r·dr·dy·dφ.
              total += 0.125 * v.sample(1, ri, yj, pk) * ri * g.dr * g.dr * g.dy * g.dphi();
            }
  return total;
}

double image_sum(const render::Image& image) {
  double s = 0;
  for (float x : image.layer("estimate")) s += x;
  return s;
}

// An orthographic view along −z of the whole cylinder, pixel size `pixel` mm.
render::Camera top_ortho(const grid::CylindricalGrid& g, double height_mm) {
  const double yc = g.y0 + 0.5 * (g.ny - 1) * g.dy;
  return render::Camera::orthographic({0, yc, 100}, {0, yc, 0}, {0, 1, 0}, height_mm);
}

TEST(CylSplat, SampleVolumesSumToTheCylinder) {
  const grid::CylindricalGrid g = make_grid(9, 6, 20, 0.8, 1.3, 2.0);
  double sum = 0;
  for (int j = 0; j < g.ny; ++j)
    for (int k = 0; k < g.nphi; ++k)
      for (int i = 0; i < g.nr; ++i) sum += sample_kernel(g, i, j, k, 0.6).volume;
  // The tent functions sum to 1 over the sampled cylinder (radius (nr − 1)·dr, height
  // (ny − 1)·dy), so their integrals sum to its volume π R² H.
  const double radius = 8 * 0.8, height = 5 * 1.3;
  EXPECT_NEAR(sum, kPi * radius * radius * height, 1e-12 * sum);
}

TEST(CylSplat, ThinMediumImageIntegralIsTheEmissionIntegral) {
  const grid::CylindricalGrid g = make_grid(10, 8, 24, 1.0, 1.2, 3.0);
  const grid::CylindricalVolume v = thin_volume(g);
  const double exact = exact_emission_integral(v);
  const int size = 128;
  const double height_mm = 32;  // the cylinder (diameter 18) and its kernels' tails fit
  const double pixel = height_mm / size;
  SplatStats stats;
  const render::Image image = render_splat(v, top_ortho(g, height_mm), size, size, {}, &stats);
  const double total = image_sum(image) * pixel * pixel;
  // The image samples each footprint at pixel centres; with the 0.3 px² filter every footprint
  // has a standard deviation >= 0.55 px, for which a Gaussian's point-sampled sum differs from its
  // integral by < 0.2%, and errors of differently placed footprints partly cancel: 0.1% bounds it
  // (measured 0.019%).
  EXPECT_NEAR(total, exact, 1e-3 * exact) << "image integral " << total << " exact " << exact;
  std::printf("thin medium: image integral %.8g, exact %.8g, relative error %.2e\n", total, exact,
              total / exact - 1);
  EXPECT_EQ(stats.samples, (g.nr - 1) * g.ny * g.nphi + g.ny);
  EXPECT_EQ(stats.splats, stats.samples);
  EXPECT_EQ(stats.culled, 0);
  for (float t : image.layer("transparency")) ASSERT_EQ(t, 1.0f);  // σ = 0: nothing absorbs
}

TEST(CylSplat, NotDataAndEmptySamplesAreSkipped) {
  const grid::CylindricalGrid g = make_grid(6, 4, 12, 1.0, 1.0, 0.0);
  grid::CylindricalVolume v = thin_volume(g);
  grid::CylindricalVolume garbage = v;
  // A not-data sample carrying a value must not show; a zeroed one gives the same image.
  garbage.at(1, 3, 2, 5) = 1000.0f;
  garbage.at(0, 3, 2, 5) = 7.0f;
  garbage.coverage()[g.index(3, 2, 5)] = grid::kNotData;
  v.at(1, 3, 2, 5) = 0.0f;
  const render::Camera cam = top_ortho(g, 16);
  SplatStats sa, sb;
  const render::Image a = render_splat(v, cam, 48, 48, {}, &sa);
  const render::Image b = render_splat(garbage, cam, 48, 48, {}, &sb);
  ASSERT_EQ(a.layer("estimate"), b.layer("estimate"));
  EXPECT_EQ(sa.samples, (g.nr - 1) * g.ny * g.nphi + g.ny - 1);
  EXPECT_EQ(sb.samples, sa.samples);
}

// The closed-form line integral of V·N(x; p, Σ) along o + tω, t ∈ ℝ (|ω| = 1).
double gaussian_line_integral(const SplatKernel& k, const render::Ray& ray) {
  const Eigen::Matrix3d a_mat = k.covariance.inverse();
  const Eigen::Vector3d q = ray.origin - k.centre;
  const double a = ray.direction.dot(a_mat * ray.direction);
  const double b = ray.direction.dot(a_mat * q);
  const double c = q.dot(a_mat * q);
  const double norm = k.volume / (std::pow(2 * kPi, 1.5) * std::sqrt(k.covariance.determinant()));
  return norm * std::sqrt(2 * kPi / a) * std::exp(-0.5 * (c - b * b / a));
}

struct Moments {
  Eigen::Vector2d centre;
  Eigen::Matrix2d covariance;
};

// Centre and covariance (px) of the image the kernel makes through the camera's pixel rays,
// from a dense grid of sub-pixel rays around `guess`.
Moments image_moments(const SplatKernel& k, const render::Camera& cam, int w, int h,
                      const Eigen::Vector2d& guess, double half_px, double step_px) {
  double m0 = 0;
  Eigen::Vector2d m1 = Eigen::Vector2d::Zero();
  Eigen::Matrix2d m2 = Eigen::Matrix2d::Zero();
  for (double y = guess.y() - half_px; y <= guess.y() + half_px; y += step_px)
    for (double x = guess.x() - half_px; x <= guess.x() + half_px; x += step_px) {
      const double f = gaussian_line_integral(k, cam.pixel_ray(x, y, w, h));
      const Eigen::Vector2d u(x, y);
      m0 += f;
      m1 += f * u;
      m2 += f * u * u.transpose();
    }
  Moments m;
  m.centre = m1 / m0;
  m.covariance = m2 / m0 - m.centre * m.centre.transpose();
  return m;
}

struct FootprintErrors {
  double centre = 0;  // |image centroid − footprint centre| / footprint's standard deviation
  double covariance = 0;  // ‖image covariance − footprint covariance‖ / ‖footprint covariance‖
};

// Checks what holds exactly for both projections and returns how far the footprint's ellipse is
// from the moments of the kernel's true image (orientation and axes included).
FootprintErrors footprint_errors(const SplatKernel& k, const render::Camera& cam, int w, int h,
                                 const char* what) {
  const Footprint f = project_kernel(k, cam, w, h);
  EXPECT_TRUE(f.visible) << what;
  // The ray through the footprint's centre passes through the kernel's centre.
  const render::Ray centre_ray = cam.pixel_ray(f.centre.x(), f.centre.y(), w, h);
  const Eigen::Vector3d off = k.centre - centre_ray.origin;
  EXPECT_LT((off - off.dot(centre_ray.direction) * centre_ray.direction).norm(), 1e-9) << what;
  // ℓ is the line integral along that ray.
  EXPECT_NEAR(f.extent, gaussian_line_integral(k, centre_ray), 1e-9 * f.extent) << what;
  // The test is meaningful only for a clearly elongated, tilted ellipse.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(f.covariance);
  EXPECT_GT(eig.eigenvalues()(1), 2 * eig.eigenvalues()(0)) << what;
  EXPECT_GT(std::fabs(f.covariance(0, 1)), 0.1 * f.covariance.norm()) << what;
  const double sd = std::sqrt(f.covariance.trace());
  const Moments m = image_moments(k, cam, w, h, f.centre, 7 * sd, sd / 25);
  return {(m.centre - f.centre).norm() / sd,
          (m.covariance - f.covariance).norm() / f.covariance.norm()};
}

void expect_footprint_matches_projection(const SplatKernel& k, const render::Camera& cam, int w,
                                         int h, double rel_tol, const char* what) {
  const FootprintErrors e = footprint_errors(k, cam, w, h, what);
  EXPECT_LT(e.centre, rel_tol) << what;
  EXPECT_LT(e.covariance, rel_tol) << what;
}

TEST(CylSplat, OrthographicFootprintIsTheProjectedEllipse) {
  const grid::CylindricalGrid g = make_grid(10, 6, 12, 1.0, 1.0, 0.0);
  const SplatKernel k = sample_kernel(g, 6, 3, 2, 0.6);
  // Looking down the axis (radial and tangential axes in the image plane), and obliquely.
  const render::Camera down = render::Camera::orthographic({0, -50, 0}, {0, 0, 0}, {0, 0, 1}, 30);
  expect_footprint_matches_projection(k, down, 96, 96, 1e-4, "orthographic along y");
  // Down the axis, the axes of the ellipse are the radial (s·Δr) and tangential (s·r·Δφ) ones.
  const Footprint f = project_kernel(k, down, 96, 96);
  const double px_per_mm = 96 / 30.0, s = 0.5;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> eig(f.covariance);
  EXPECT_NEAR(std::sqrt(eig.eigenvalues()(0)), s * 1.0 * px_per_mm, 1e-9);
  EXPECT_NEAR(std::sqrt(eig.eigenvalues()(1)), s * 6 * (2 * kPi / 12) * px_per_mm, 1e-9);
  const double phi = g.phi(2);
  const Eigen::Vector3d tangent(-std::sin(phi), 0, std::cos(phi));
  const Eigen::Vector2d tangent_px(tangent.dot(down.right()), -tangent.dot(down.up()));
  EXPECT_NEAR(std::fabs(eig.eigenvectors().col(1).dot(tangent_px.normalized())), 1.0, 1e-9);
  const render::Camera oblique =
      render::Camera::orthographic({40, 30, 25}, {0, 2, 0}, {0, 1, 0}, 30);
  expect_footprint_matches_projection(k, oblique, 96, 80, 1e-4, "orthographic oblique");
}

TEST(CylSplat, PerspectiveFootprintIsTheProjectedEllipse) {
  const grid::CylindricalGrid g = make_grid(30, 6, 12, 1.0, 1.0, 0.0);
  // A sample ~20 mm off the view axis, seen ~100 mm away: the Jacobian's off-axis terms matter.
  SplatKernel k = sample_kernel(g, 20, 3, 1, 0.6);
  const render::Camera cam = render::Camera::perspective({5, 20, 100}, {0, 0, 0}, {0, 1, 0}, 40);
  // The image of a Gaussian under perspective is Gaussian only to first order in (kernel size /
  // distance): the linearised ellipse's error must shrink in proportion as the kernel shrinks
  // (a wrong Jacobian would leave an error that does not), and be small for a small kernel.
  const FootprintErrors large = footprint_errors(k, cam, 128, 96, "perspective, 5 mm kernel");
  k.covariance /= 64;  // 8 times smaller (standard deviations 0.06..0.65 mm)
  const FootprintErrors small = footprint_errors(k, cam, 128, 96, "perspective, 0.6 mm kernel");
  std::printf(
      "perspective footprint errors: large centre %.4g cov %.4g, small centre %.4g cov %.4g\n",
      large.centre, large.covariance, small.centre, small.covariance);
  EXPECT_LT(small.covariance, 0.25 * large.covariance);
  EXPECT_LT(small.centre, 0.25 * large.centre);
  EXPECT_LT(small.covariance, 0.01);
  // The centroid of a perspective image moves towards the near side of the kernel by a fraction
  // of its size that is first order in (size / distance) — 0.65 / 100 here, times the kernel's
  // tilt —, so a smaller kernel gets 2% (measured 1.6%; the 5 mm kernel 12.6%, 8x it).
  EXPECT_LT(small.centre, 0.02);
}

TEST(CylSplat, OpaqueSampleInFrontHidesTheOneBehind) {
  // Two samples on the x axis of row 1: φ = 0 (k = 0, x = +3) and φ = π (k = 4, x = −3).
  grid::CylindricalGrid g = make_grid(6, 3, 8, 1.0, 1.0, 0.0);
  g.phi0 = 0;
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  for (auto& c : v.coverage()) c = grid::kMeasured;
  const double sigma = 50;
  v.at(0, 3, 1, 0) = sigma;
  v.at(1, 3, 1, 0) = static_cast<float>(1 * sigma);  // colour ε/σ = 1 at x = +3
  v.at(0, 3, 1, 4) = sigma;
  v.at(1, 3, 1, 4) = static_cast<float>(4 * sigma);  // colour 4 at x = −3
  const int size = 41;                               // odd: the axis projects to pixel 20's centre
  const auto from = [&](double x) {
    return render::Camera::orthographic({x, 1, 0}, {0, 1, 0}, {0, 1, 0}, 12);
  };
  const render::Image plus = render_splat(v, from(50), size, size);
  const render::Image minus = render_splat(v, from(-50), size, size);
  // τ of either kernel at its centre is ≈ 30, so the front one is opaque: the pixel shows its
  // colour alone (the back one adds 4·e^{−30}).
  EXPECT_NEAR(plus.at("estimate", 20, 20), 1.0, 1e-6);
  EXPECT_NEAR(minus.at("estimate", 20, 20), 4.0, 4e-6);
  EXPECT_LT(plus.at("transparency", 20, 20), 1e-9);
}

grid::CylindricalVolume random_volume(const grid::CylindricalGrid& g, unsigned seed) {
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  for (std::size_t n = 0; n < g.sample_count(); ++n) {
    const bool empty = u(rng) < 0.3f;
    v.field(0)[n] = empty ? 0.0f : 0.5f * u(rng);
    v.field(1)[n] = empty ? 0.0f : u(rng);
    v.coverage()[n] = u(rng) < 0.05f ? grid::kNotData : grid::kMeasured;
  }
  v.unify_axis();
  return v;
}

TEST(CylSplat, ImageDoesNotDependOnTheThreadCount) {
  const unsigned seed = 20261213;
  const grid::CylindricalGrid g = make_grid(16, 12, 32, 1.0, 1.0, 0.0);
  const grid::CylindricalVolume v = random_volume(g, seed);
  const render::Camera cam = render::Camera::perspective({10, 25, 60}, {0, 5, 0}, {0, -1, 0}, 35);
  for (bool hierarchical : {false, true}) {
    SplatOptions o;
    o.hierarchical = hierarchical;
    const int saved = omp_get_max_threads();
    omp_set_num_threads(1);
    const render::Image one = render_splat(v, cam, 64, 56, o);
    omp_set_num_threads(3);
    const render::Image three = render_splat(v, cam, 64, 56, o);
    omp_set_num_threads(saved);
    ASSERT_EQ(one.layer("estimate"), three.layer("estimate"))
        << "hierarchical=" << hierarchical << " seed " << seed;
    ASSERT_EQ(one.layer("transparency"), three.layer("transparency"));
    ASSERT_GT(image_sum(one), 0.0);
  }
}

TEST(CylSplat, HierarchyMergesCoreSplatsAndKeepsTheThinTotal) {
  // Many half-planes (a fine core) on a grid of 0.5 mm seen at 1.33 px/mm: core footprints
  // (standard deviations 0.33 px radially, less tangentially) are below a pixel.
  const grid::CylindricalGrid g = make_grid(40, 10, 64, 0.5, 0.5, 0.0);
  const grid::CylindricalVolume v = thin_volume(g);
  const double exact = exact_emission_integral(v);
  const int size = 64;
  const double height_mm = 48, pixel = height_mm / size;
  SplatOptions plain, merged;
  merged.hierarchical = true;
  SplatStats sp, sm;
  const double cam_y = 2.25;
  const render::Camera cam =
      render::Camera::orthographic({0, cam_y, 100}, {0, cam_y, 0}, {0, 1, 0}, height_mm);
  const double total_plain =
      image_sum(render_splat(v, cam, size, size, plain, &sp)) * pixel * pixel;
  const double total_merged =
      image_sum(render_splat(v, cam, size, size, merged, &sm)) * pixel * pixel;
  EXPECT_EQ(sp.saved_splats, 0);
  EXPECT_GT(sm.saved_splats, sm.samples / 10) << "merged " << sm.merged_samples;
  EXPECT_EQ(sm.samples - sm.splats, sm.saved_splats);
  // Footprints of 0.33 px standard deviation (0.62 px after the filter) are point-sampled by the
  // pixel centres: the sum differs from the integral by 2·exp(−2π²·0.62²) ≈ 1% at worst for one
  // footprint, much less on average over many differently placed ones: 0.5% bounds it.
  EXPECT_NEAR(total_plain, exact, 5e-3 * exact);
  // Merging keeps Σ ε·V exactly; only where the merged footprints fall on the pixel centres
  // changes (merged ones are larger, so sampled better): 0.1% bounds it (measured 0.013%).
  EXPECT_NEAR(total_merged, total_plain, 1e-3 * total_plain);
  std::printf(
      "hierarchy: %ld samples, %ld splats (%ld saved), plain total %.6g, merged %.6g, "
      "exact %.6g\n",
      sm.samples, sm.splats, sm.saved_splats, total_plain, total_merged, exact);
}

TEST(CylSplat, BadOptionsAreInputErrors) {
  const grid::CylindricalGrid g = make_grid(4, 3, 8, 1.0, 1.0, 0.0);
  const grid::CylindricalVolume v = thin_volume(g);
  const render::Camera cam = top_ortho(g, 10);
  SplatOptions o;
  o.overlap = 1.0;
  EXPECT_THROW(render_splat(v, cam, 8, 8, o), InputError);
  o = {};
  o.footprint_table_size = 1;
  EXPECT_THROW(render_splat(v, cam, 8, 8, o), InputError);
  grid::CylindricalVolume wrong(g, {"intensity"});
  EXPECT_THROW(render_splat(wrong, cam, 8, 8), InputError);
  grid::CylindricalVolume negative = v;
  negative.at(0, 2, 1, 3) = -1.0f;
  EXPECT_THROW(render_splat(negative, cam, 8, 8), InputError);
  negative.coverage()[g.index(2, 1, 3)] = grid::kNotData;  // not data: never read
  EXPECT_NO_THROW(render_splat(negative, cam, 8, 8));
  grid::CylindricalVolume infinite = v;
  infinite.at(1, 1, 1, 1) = std::numeric_limits<float>::infinity();
  EXPECT_THROW(render_splat(infinite, cam, 8, 8), InputError);
}

}  // namespace
}  // namespace echo4d::recon
