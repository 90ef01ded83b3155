// The per-piece numerics of cylcp (recon/cylindrical/cyl_piece.h) against an independent
// long-double reference: the interpolant evaluated directly at exact points of the ray (hypotl,
// atan2l, nested linear interpolation of the raw samples), the coordinate models checked at dense
// points of each piece, and the piece integrals by composite Gauss–Legendre in long double with a
// nested rule for the optical depth (error estimated by doubling the panels).
//
// Long double carries 11 more bits than double, so its own rounding (~1e-19 relative) is far below
// the bounds under test; where a check compares a bound to a long-double value a slack of
// 64·LDBL_EPSILON·scale covers the reference's rounding, nothing else.
#include "recon/cylindrical/cyl_piece.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cfloat>
#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "recon/cylindrical/cyl_traversal.h"
#include "tests/recon/cyl_reference.h"
#include "tests/recon/ray_reference.h"

namespace echo4d::recon {
namespace {

using Real = long double;
constexpr Real kPi = 3.141592653589793238462643383279502884L;
constexpr unsigned kSeed = 70613;
constexpr Real kSlack = 64 * LDBL_EPSILON;

grid::CylindricalVolume random_volume(unsigned seed, double sigma_scale, double emission_scale,
                                      double phi0 = 0.3, double sparsity = 0) {
  return cyl_reference::random_volume(cyl_reference::small_grid(phi0), seed, sigma_scale,
                                      emission_scale, true, sparsity);
}

// Exact index coordinates of the point at t (long double).
struct IndexPoint {
  Real ri, yj, pk;  // pk in [0, nphi)
};

IndexPoint index_at(const grid::CylindricalGrid& g, const render::Ray& ray, Real t) {
  const Real x = ray.origin.x() + t * static_cast<Real>(ray.direction.x());
  const Real y = ray.origin.y() + t * static_cast<Real>(ray.direction.y());
  const Real z = ray.origin.z() + t * static_cast<Real>(ray.direction.z());
  Real p = (std::atan2(z, x) - static_cast<Real>(g.phi0)) * g.nphi / (2 * kPi);
  p = std::fmod(p, static_cast<Real>(g.nphi));
  if (p < 0) p += g.nphi;
  return {std::hypot(x, z) / static_cast<Real>(g.dr), (y - static_cast<Real>(g.y0)) / g.dy, p};
}

// The interpolant at index coordinates: r and y clamped into the grid, φ wrapping; nested
// linear interpolation (φ, then y, then r) of the raw samples.
Real interpolant(const grid::CylindricalVolume& v, int f, const IndexPoint& q) {
  const auto& g = v.grid();
  const Real ri = std::clamp<Real>(q.ri, 0, g.nr - 1), yj = std::clamp<Real>(q.yj, 0, g.ny - 1);
  const int i = std::min(static_cast<int>(ri), g.nr - 2),
            j = std::min(static_cast<int>(yj), g.ny - 2);
  const int k = static_cast<int>(q.pk) % g.nphi;
  const Real a = ri - i, b = yj - j, c = q.pk - std::floor(q.pk);
  auto line = [&](int di, int dj) {
    const Real p0 = v.at(f, i + di, j + dj, k), p1 = v.at(f, i + di, j + dj, (k + 1) % g.nphi);
    return p0 + c * (p1 - p0);
  };
  auto sheet = [&](int di) { return line(di, 0) + b * (line(di, 1) - line(di, 0)); };
  return sheet(0) + a * (sheet(1) - sheet(0));
}

std::string describe(const render::Ray& ray, double ta, double tb) {
  std::ostringstream os;
  os.precision(17);
  os << "origin (" << ray.origin.transpose() << ") direction (" << ray.direction.transpose()
     << ") piece [" << ta << ", " << tb << "]";
  return os.str();
}

render::Ray towards(const Eigen::Vector3d& origin, const Eigen::Vector3d& target) {
  return render::Ray{origin, (target - origin).normalized()};
}

// Random rays plus the hard ones: through the axis, grazing it, tangent to r_2, along y, on the
// axis, eye inside, across the φ wrap.
std::vector<render::Ray> test_rays(unsigned seed, int random_count) {
  std::vector<render::Ray> rays = {
      render::Ray{{-9, 0.1, 0}, {1, 0, 0}},     towards({-9, -1, 1e-6}, {9, 1.2, 1e-6}),
      towards({-9, -1, 1e-3}, {9, 1.2, -1e-3}), render::Ray{{-9, 0.3, 2.6}, {1, 0, 0}},
      render::Ray{{1.1, -5, -2.2}, {0, 1, 0}},  render::Ray{{0, 5, 0}, {0, -1, 0}},
      towards({0.7, 0.2, -0.4}, {5, -1, 3}),    towards({6, 0.4, -3}, {6, 0.1, 3}),
  };
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int n = 0; n < random_count; ++n) {
    const Eigen::Vector3d origin(12 * u(rng), 6 * u(rng), 12 * u(rng));
    const Eigen::Vector3d target(6 * u(rng), -0.2 + 1.6 * u(rng), 6 * u(rng));
    rays.push_back(towards(origin, target));
  }
  return rays;
}

// Pieces of a ray: its traversal segments and, for every third one, a random sub-piece.
struct TestPiece {
  CylCell cell;
  double ta, tb;
};

std::vector<TestPiece> pieces_of(const grid::CylindricalGrid& g, const render::Ray& ray,
                                 std::mt19937_64& rng) {
  std::vector<TestPiece> out;
  std::uniform_real_distribution<double> u(0, 1);
  int n = 0;
  traverse_cylindrical(g, ray, [&](const CylSegment& s) {
    out.push_back({s.cell, s.t_enter, s.t_exit});
    if (n++ % 3 == 0) {
      double a = s.t_enter + u(rng) * s.length(), b = s.t_enter + u(rng) * s.length();
      if (a > b) std::swap(a, b);
      if (b > a) out.push_back({s.cell, a, b});
    }
  });
  return out;
}

Real model_value(const CylCoordinateModel& m, Real h, Real& radius) {
  Real value = 0, power = 1;
  radius = m.remainder;
  for (int n = 0; n < 4; ++n) {
    value += m.mid[n] * power;
    radius += m.rad[n] * std::fabs(power);
    power *= h;
  }
  return value;
}

Real bernstein(const std::array<double, 4>& b, Real s) {
  const Real r = 1 - s;
  return b[0] * r * r * r + 3 * b[1] * s * r * r + 3 * b[2] * s * s * r + b[3] * s * s * s;
}

TEST(CylPiece, ModelsEncloseTheExactCoordinatesAndFields) {
  for (double phi0 : {0.3, -2.9}) {
    const grid::CylindricalVolume v = random_volume(kSeed, 2.0, 1.5, phi0);
    const CylField field(v);
    const auto& g = v.grid();
    std::mt19937_64 rng(kSeed);
    long checked = 0, with_polynomials = 0, total = 0;
    for (const render::Ray& ray : test_rays(kSeed, 30)) {
      const CylRayGeometry geometry(ray);
      for (const TestPiece& p : pieces_of(g, ray, rng)) {
        ++total;
        const CylPieceModels m = cyl_piece_models(field, geometry, p.cell, p.ta, p.tb);
        if (!m.ok) continue;
        ++checked;
        SCOPED_TRACE(
            describe(ray, p.ta, p.tb) + " cell " + std::to_string(p.cell[0]) + "," +
            std::to_string(p.cell[1]) + "," + std::to_string(p.cell[2]) + " phi0 " +
            std::to_string(phi0) + " (seed " + std::to_string(kSeed) +
            "; replay: --gtest_filter=CylPiece.ModelsEncloseTheExactCoordinatesAndFields)");
        if (m.has_polynomials) ++with_polynomials;
        for (int q = 0; q <= 64; ++q) {
          const Real s = q / 64.0L, h = s - 0.5L;
          const Real t = p.ta + s * (static_cast<Real>(p.tb) - p.ta);
          const IndexPoint e = index_at(g, ray, t);
          Real ru, rv, rw;
          const Real mu = model_value(m.u, h, ru), mv = model_value(m.v, h, rv),
                     mw = model_value(m.w, h, rw);
          const Real eu = e.ri - p.cell[0], ev = e.yj - p.cell[1];
          // The exact φ index modulo nphi, taken nearest the model's value.
          Real ew = e.pk - p.cell[2];
          ew -= g.nphi * std::round((ew - mw) / g.nphi);
          ASSERT_LE(std::fabs(eu - mu), ru + kSlack * (1 + std::fabs(e.ri))) << "u at s " << s;
          ASSERT_LE(std::fabs(ev - mv), rv + kSlack * (1 + std::fabs(e.yj))) << "v at s " << s;
          ASSERT_LE(std::fabs(ew - mw), rw + kSlack * g.nphi) << "w at s " << s;
          if (!m.has_polynomials) continue;
          const Real L = static_cast<Real>(p.tb) - p.ta;
          const Real sigma = L * interpolant(v, 0, e), emission = L * interpolant(v, 1, e);
          const auto& poly = m.polynomials;
          EXPECT_EQ(poly.absorption_relative_error, 0.0);
          ASSERT_LE(std::fabs(sigma - bernstein(poly.absorption, s)),
                    poly.absorption_absolute_error + kSlack * (1 + sigma))
              << "sigma at s " << s;
          ASSERT_LE(std::fabs(emission - bernstein(poly.emission, s)),
                    poly.emission_absolute_error + kSlack * (1 + emission))
              << "emission at s " << s;
        }
        if (m.has_polynomials) {
          for (int n = 0; n < 4; ++n) {
            EXPECT_GE(m.polynomials.absorption[n], 0.0);
            EXPECT_GE(m.polynomials.emission[n], 0.0);
          }
        }
      }
    }
    // The expansion applies almost everywhere (it fails only at the axis).
    EXPECT_GT(with_polynomials, 0.8 * static_cast<double>(total))
        << checked << " models of " << total;
  }
}

// Reference I and T over [ta, tb]: `panels` equal panels of 12-point Gauss–Legendre, the optical
// depth at each node by a nested 12-point rule from the panel's start.
struct RefPiece {
  Real intensity = 0, transparency = 1;
};

RefPiece reference_piece(const grid::CylindricalVolume& v, const render::Ray& ray, Real ta, Real tb,
                         int panels) {
  std::vector<Real> x, w;
  testing::gauss_legendre(12, x, w);
  const auto& g = v.grid();
  auto depth = [&](Real from, Real to) {
    Real sum = 0;
    for (std::size_t q = 0; q < x.size(); ++q)
      sum += w[q] *
             interpolant(v, 0, index_at(g, ray, 0.5L * (from + to) + 0.5L * (to - from) * x[q]));
    return 0.5L * (to - from) * sum;
  };
  // The closest approach to the axis is where r(t) bends most: a panel boundary there.
  std::vector<Real> cuts = {ta, tb};
  const Real a =
      Real(ray.direction.x()) * ray.direction.x() + Real(ray.direction.z()) * ray.direction.z();
  if (a > 0) {
    const Real ts =
        -(Real(ray.origin.x()) * ray.direction.x() + Real(ray.origin.z()) * ray.direction.z()) / a;
    if (ts > ta && ts < tb) cuts.insert(cuts.begin() + 1, ts);
  }
  RefPiece out;
  Real tau = 0;
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
    for (int m = 0; m < panels; ++m) {
      const Real u0 = cuts[c] + (cuts[c + 1] - cuts[c]) * m / panels;
      const Real u1 = cuts[c] + (cuts[c + 1] - cuts[c]) * (m + 1) / panels;
      Real sum = 0;
      for (std::size_t q = 0; q < x.size(); ++q) {
        const Real t = 0.5L * (u0 + u1) + 0.5L * (u1 - u0) * x[q];
        sum += w[q] * interpolant(v, 1, index_at(g, ray, t)) * std::exp(-(tau + depth(u0, t)));
      }
      out.intensity += 0.5L * (u1 - u0) * sum;
      tau += depth(u0, u1);
    }
  }
  out.transparency = std::exp(-tau);
  return out;
}

void expect_piece_contains(const grid::CylindricalVolume& v, const CylField& field,
                           const render::Ray& ray, const TestPiece& p, double tolerance, bool pcb,
                           const std::string& label) {
  std::ostringstream trace;
  trace << label << ": " << describe(ray, p.ta, p.tb) << " tolerance " << tolerance;
  SCOPED_TRACE(trace.str());
  const CylRayGeometry geometry(ray);
  const render::SegmentResult r =
      pcb ? integrate_cyl_piece_pcb(field, geometry, p.ta, p.tb, tolerance)
          : integrate_cyl_piece(field, geometry, p.cell, p.ta, p.tb, tolerance);
  const RefPiece coarse = reference_piece(v, ray, p.ta, p.tb, 4);
  const RefPiece fine = reference_piece(v, ray, p.ta, p.tb, 8);
  const Real i_error = std::fabs(fine.intensity - coarse.intensity) + kSlack * (1 + fine.intensity);
  const Real t_error = std::fabs(fine.transparency - coarse.transparency) + kSlack;
  ASSERT_LE(r.intensity.lower, fine.intensity + i_error)
      << "reference " << static_cast<double>(fine.intensity);
  ASSERT_GE(r.intensity.upper, fine.intensity - i_error)
      << "reference " << static_cast<double>(fine.intensity);
  ASSERT_LE(r.transparency.lower, fine.transparency + t_error);
  ASSERT_GE(r.transparency.upper, fine.transparency - t_error);
  EXPECT_LE(r.intensity.lower, r.intensity.estimate);
  EXPECT_LE(r.intensity.estimate, r.intensity.upper);
  // Reachable tolerances are met (the reference's own error must stay far below them). Pieces
  // passing within 1% of a radial spacing of the axis are finished by PCB bisection with a
  // bounded budget (recon/cylindrical/cyl_piece.cpp), which reaches only moderate tolerances there.
  Real rho_min = INFINITY;
  for (int q = 0; q <= 256; ++q)
    rho_min =
        std::min(rho_min, index_at(v.grid(), ray, p.ta + q / 256.0L * (Real(p.tb) - p.ta)).ri);
  const Real a =
      Real(ray.direction.x()) * ray.direction.x() + Real(ray.direction.z()) * ray.direction.z();
  if (a > 0) {
    const Real ts =
        -(Real(ray.origin.x()) * ray.direction.x() + Real(ray.origin.z()) * ray.direction.z()) / a;
    if (ts > p.ta && ts < p.tb) rho_min = std::min(rho_min, index_at(v.grid(), ray, ts).ri);
  }
  if (rho_min < 0.01L) return;
  ASSERT_TRUE(r.met) << "width " << r.intensity.upper - r.intensity.lower << ", "
                     << r.transparency.upper - r.transparency.lower;
  EXPECT_LT(i_error, 0.05L * tolerance);
}

TEST(CylPiece, IntegralsContainTheReference) {
  const grid::CylindricalVolume v = random_volume(kSeed + 1, 2.0, 1.5);
  const CylField field(v);
  std::mt19937_64 rng(kSeed + 1);
  int n = 0;
  for (const render::Ray& ray : test_rays(kSeed + 1, 10)) {
    for (const TestPiece& p : pieces_of(v.grid(), ray, rng)) {
      const double tolerance = std::array<double, 4>{1e-3, 1e-6, 1e-9, 1e-11}[n++ % 4];
      expect_piece_contains(v, field, ray, p, tolerance, false,
                            "seed " + std::to_string(kSeed + 1) +
                                "; replay: --gtest_filter=CylPiece.IntegralsContainTheReference");
      if (HasFatalFailure()) return;
    }
  }
}

TEST(CylPiece, DenseAndSparseFieldsContainTheReference) {
  for (int variant = 0; variant < 2; ++variant) {
    const grid::CylindricalVolume v = variant == 0 ? random_volume(kSeed + 2, 40.0, 30.0)
                                                   : random_volume(kSeed + 2, 1.0, 1.0, 0.3, 0.7);
    const CylField field(v);
    std::mt19937_64 rng(kSeed + 2);
    for (const render::Ray& ray : test_rays(kSeed + 2, 4)) {
      for (const TestPiece& p : pieces_of(v.grid(), ray, rng)) {
        expect_piece_contains(v, field, ray, p, 1e-6, false,
                              std::string(variant == 0 ? "dense" : "sparse") +
                                  " (replay: --gtest_filter=CylPiece.DenseAndSparse*)");
        if (HasFatalFailure()) return;
      }
    }
  }
}

TEST(CylPiece, PcbBisectionContainsTheReference) {
  const grid::CylindricalVolume v = random_volume(kSeed + 3, 2.0, 1.5);
  const CylField field(v);
  std::mt19937_64 rng(kSeed + 3);
  for (const render::Ray& ray : test_rays(kSeed + 3, 3)) {
    for (const TestPiece& p : pieces_of(v.grid(), ray, rng)) {
      expect_piece_contains(v, field, ray, p, 1e-3, true,
                            "replay: --gtest_filter=CylPiece.PcbBisectionContainsTheReference");
      if (HasFatalFailure()) return;
    }
  }
}

TEST(CylPiece, BoundsContainTheInterpolantAlongThePiece) {
  const grid::CylindricalVolume v = random_volume(kSeed + 4, 2.0, 1.5, -2.9);
  const CylField field(v);
  std::mt19937_64 rng(kSeed + 4);
  for (const render::Ray& ray : test_rays(kSeed + 4, 10)) {
    const CylRayGeometry geometry(ray);
    for (const TestPiece& p : pieces_of(v.grid(), ray, rng)) {
      SCOPED_TRACE(describe(ray, p.ta, p.tb) +
                   " (replay: --gtest_filter=CylPiece.BoundsContainTheInterpolantAlongThePiece)");
      const CylPieceBounds b = cyl_piece_bounds(field, geometry, p.ta, p.tb);
      for (int q = 0; q <= 32; ++q) {
        const Real t = p.ta + q / 32.0L * (static_cast<Real>(p.tb) - p.ta);
        const IndexPoint e = index_at(v.grid(), ray, t);
        const Real sigma = interpolant(v, 0, e), emission = interpolant(v, 1, e);
        ASSERT_LE(b.sigma.lower, sigma + kSlack * sigma);
        ASSERT_GE(b.sigma.upper, sigma - kSlack * sigma);
        ASSERT_LE(b.emission.lower, emission + kSlack * emission);
        ASSERT_GE(b.emission.upper, emission - kSlack * emission);
      }
    }
  }
}

TEST(CylField, ClearCellsHaveOnlyZeroSamplesAround) {
  const grid::CylindricalVolume v = random_volume(kSeed + 5, 1.0, 1.0, 0.3, 0.97);
  const CylField field(v);
  const auto& g = v.grid();
  long clear = 0;
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j + 1 < g.ny; ++j)
      for (int i = 0; i + 1 < g.nr; ++i) {
        bool zero = true;
        for (int di = -1; di <= 2; ++di)
          for (int dj = -1; dj <= 2; ++dj)
            for (int dk = -1; dk <= 2; ++dk) {
              const int a = std::clamp(i + di, 0, g.nr - 1), b = std::clamp(j + dj, 0, g.ny - 1);
              // Near the axis every k counts.
              for (int kk = (i <= 1 ? 0 : k + dk); kk <= (i <= 1 ? g.nphi - 1 : k + dk); ++kk)
                zero = zero && v.at(0, a, b, (kk + g.nphi) % g.nphi) == 0 &&
                       v.at(1, a, b, (kk + g.nphi) % g.nphi) == 0;
            }
        EXPECT_EQ(field.clear(i, j, k), zero) << i << " " << j << " " << k;
        clear += zero;
      }
  EXPECT_GT(clear, 0);  // the case is exercised
}

}  // namespace
}  // namespace echo4d::recon
