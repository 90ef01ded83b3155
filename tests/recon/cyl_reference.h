// An independent high-precision reference for integrals along rays through cylindrical volumes
// (moved from tests/recon/cyl_raycast_test.cpp so cylcp and cylaeb tests share it).
//
// It shares no code with recon/cyl_raycast or recon/cyl_aeb: σ and ε are its own
// trilinear-cylindrical interpolant of the raw samples in long double (point → hypotl/atan2l →
// index coordinates → trilinear), and the emission-absorption integral is composite
// Gauss–Legendre in long double over pieces split at the traversal's crossings and at the closest
// approach to the axis (where r(t) has its kink or near-singularity), with the optical depth
// integrated by a nested Gauss–Legendre rule from each piece's start. Its own error is estimated
// by comparing `sub` = 4 and 8 sub-intervals per piece. Fields 0 and 1 of the volume are σ and ε.
#pragma once

#include <algorithm>
#include <cmath>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include "recon/cylindrical/cyl_traversal.h"
#include "recon/grid/cylindrical.h"
#include "render/camera.h"
#include "tests/recon/ray_reference.h"

namespace echo4d::recon::cyl_reference {

using Real = long double;
constexpr Real kPi = 3.141592653589793238462643383279502884L;

// The small grid of the cylindrical ray tests (6 × 5 × 12 samples: r <= 6.5 mm, y in [−2, 1.6]).
inline grid::CylindricalGrid small_grid(double phi0 = 0.3) {
  grid::CylindricalGrid g;
  g.nr = 6;
  g.ny = 5;
  g.nphi = 12;
  g.dr = 1.3;
  g.y0 = -2.0;
  g.dy = 0.9;
  g.phi0 = phi0;
  return g;
}

// Fields `absorption` (σ) and `emission` (ε), uniform random in [0, scale) per sample (seeded;
// per sample σ then ε), all covered; the axis samples unified (one point per j) if asked.
// `sparsity`: the probability that a sample is zero in both fields (exercises the exact skipping
// of clear cells; 0 draws nothing extra, so the values are those of a dense volume).
inline grid::CylindricalVolume random_volume(const grid::CylindricalGrid& g, unsigned seed,
                                             double sigma_scale, double emission_scale,
                                             bool unify_axis = true, double sparsity = 0) {
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const bool zero = sparsity > 0 && u(rng) < sparsity;
        v.at(0, i, j, k) = zero ? 0.0f : static_cast<float>(sigma_scale * u(rng));
        v.at(1, i, j, k) = zero ? 0.0f : static_cast<float>(emission_scale * u(rng));
      }
  for (auto& c : v.coverage()) c = grid::kMeasured;
  if (unify_axis) v.unify_axis();
  return v;
}

// The interpolant at continuous index coordinates (r and y clamped into the grid, φ wrapping)
// of fields 0 (σ) and 1 (ε) of `v`, in long double.
inline void interpolate(const grid::CylindricalVolume& v, Real ri, Real yj, Real p, Real& sigma,
                        Real& emission) {
  const auto& g = v.grid();
  p = std::fmod(p, static_cast<Real>(g.nphi));
  if (p < 0) p += g.nphi;
  ri = std::clamp<Real>(ri, 0, g.nr - 1);  // the clip's rounding: nearest point inside
  yj = std::clamp<Real>(yj, 0, g.ny - 1);
  const int i0 = std::min(static_cast<int>(ri), g.nr - 2);
  const int j0 = std::min(static_cast<int>(yj), g.ny - 2);
  const int k0 = static_cast<int>(p) % g.nphi;
  const Real wr = ri - i0, wy = yj - j0, wp = p - std::floor(p);
  Real out[2] = {0, 0};
  for (int f = 0; f < 2; ++f)
    for (int c = 0; c < 8; ++c) {
      const int di = c & 1, dj = (c >> 1) & 1, dk = (c >> 2) & 1;
      const Real w = (di ? wr : 1 - wr) * (dj ? wy : 1 - wy) * (dk ? wp : 1 - wp);
      out[f] += w * v.at(f, i0 + di, j0 + dj, (k0 + dk) % g.nphi);
    }
  sigma = out[0];
  emission = out[1];
}

// Index coordinates (ri, yj, p) of the exact point o + t·d, p in [0, nphi).
inline void index_of(const grid::CylindricalGrid& g, const render::Ray& ray, Real t, Real& ri,
                     Real& yj, Real& p) {
  const Real x = ray.origin.x() + t * static_cast<Real>(ray.direction.x());
  const Real y = ray.origin.y() + t * static_cast<Real>(ray.direction.y());
  const Real z = ray.origin.z() + t * static_cast<Real>(ray.direction.z());
  ri = std::hypot(x, z) / static_cast<Real>(g.dr);
  yj = (y - static_cast<Real>(g.y0)) / static_cast<Real>(g.dy);
  p = (std::atan2(z, x) - static_cast<Real>(g.phi0)) / (2 * kPi / g.nphi);
  p = std::fmod(p, static_cast<Real>(g.nphi));
  if (p < 0) p += g.nphi;
}

struct Reference {
  const grid::CylindricalVolume& v;

  void fields(const render::Ray& ray, Real t, Real& sigma, Real& emission) const {
    Real ri, yj, p;
    index_of(v.grid(), ray, t, ri, yj, p);
    interpolate(v, ri, yj, p, sigma, emission);
  }
};

// Gauss–Legendre nodes and weights on [−1, 1] (long double), shared with the rectilinear
// reference.
using echo4d::testing::gauss_legendre;

struct RefResult {
  Real intensity = 0, transparency = 1;
};

// I and T with `sub` equal sub-intervals per piece, 10-point Gauss–Legendre (nested for τ).
inline RefResult reference_integral(const grid::CylindricalVolume& v, const render::Ray& ray,
                                    int sub) {
  const Reference ref{v};
  std::vector<Real> cuts;
  CylTraversal walk(v.grid(), ray);
  CylSegment s;
  while (walk.next(s)) {
    if (cuts.empty()) cuts.push_back(s.t_enter);
    cuts.push_back(s.t_exit);
  }
  RefResult out;
  if (cuts.empty()) return out;
  const Real a =
      Real(ray.direction.x()) * ray.direction.x() + Real(ray.direction.z()) * ray.direction.z();
  if (a > 0) {
    const Real ts =
        -(Real(ray.origin.x()) * ray.direction.x() + Real(ray.origin.z()) * ray.direction.z()) / a;
    if (ts > cuts.front() && ts < cuts.back()) cuts.push_back(ts);
    std::sort(cuts.begin(), cuts.end());
  }
  std::vector<Real> x, w;
  gauss_legendre(10, x, w);
  Real tau = 0;  // optical depth from the entry
  auto depth = [&](Real from, Real to) {
    Real sum = 0;
    for (std::size_t q = 0; q < x.size(); ++q) {
      const Real t = 0.5L * (from + to) + 0.5L * (to - from) * x[q];
      Real sg, em;
      ref.fields(ray, t, sg, em);
      sum += w[q] * sg;
    }
    return 0.5L * (to - from) * sum;
  };
  for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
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

inline std::string describe(const render::Ray& ray) {
  std::ostringstream os;
  os.precision(17);
  os << "origin (" << ray.origin.transpose() << ") direction (" << ray.direction.transpose() << ")";
  return os.str();
}

// The reference at 8 sub-intervals per piece and its estimated error (against 4).
struct Checked {
  RefResult value;
  Real intensity_error = 0, transparency_error = 0;
};
inline Checked checked_reference(const grid::CylindricalVolume& v, const render::Ray& ray) {
  const RefResult coarse = reference_integral(v, ray, 4), fine = reference_integral(v, ray, 8);
  return {fine, std::fabs(fine.intensity - coarse.intensity) + 1e-15L,
          std::fabs(fine.transparency - coarse.transparency) + 1e-15L};
}

}  // namespace echo4d::recon::cyl_reference
