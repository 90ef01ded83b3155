// An independent long-double reference for rays through a RectVolume, for tests only: the
// cell crossings by brute force (every grid plane's crossing parameter, sorted), σ and ε
// trilinear from the raw samples, and the emission-absorption integral by composite
// Gauss–Legendre quadrature in long double. Along a straight line through one trilinear cell σ
// is a cubic, so 3-point Gauss–Legendre integrates the optical depth exactly (up to rounding);
// the outer integrand ε·e^{−τ} is analytic in each cell and converges spectrally. Shares no code
// with recon/rect_traversal or recon/rect_raycast.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <vector>

#include "recon/grid/rect_volume.h"
#include "render/camera.h"

namespace echo4d::testing {

using Real = long double;

struct RefSegment {
  std::array<int, 3> cell{};
  Real t0 = 0, t1 = 0;
};

struct RefRay {
  bool hit = false;
  Real t_enter = 0, t_exit = 0;
  std::vector<RefSegment> segments;
};

// Gauss–Legendre nodes and weights on [-1, 1] by Newton's method on P_n, in long double.
inline void gauss_legendre(int n, std::vector<Real>& nodes, std::vector<Real>& weights) {
  nodes.assign(n, 0);
  weights.assign(n, 0);
  const Real pi = 3.141592653589793238462643383279502884L;
  for (int i = 0; i < n; ++i) {
    Real x = std::cos(pi * (i + 0.75L) / (n + 0.5L));
    Real dp = 0;
    for (int iter = 0; iter < 100; ++iter) {
      Real p0 = 1, p1 = x;
      for (int k = 2; k <= n; ++k) {
        const Real p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (x * p1 - p0) / (x * x - 1);
      const Real dx = p1 / dp;
      x -= dx;
      if (std::fabs(dx) < 1e-19L) break;
    }
    nodes[i] = x;
    weights[i] = 2 / ((1 - x * x) * dp * dp);
  }
}

// The ray's grid-coordinate origin and direction in long double. The ray direction is
// normalised in long double too (the contract: origin + t·direction/|direction|).
inline void grid_line(const grid::RectVolume& v, const render::Ray& ray, std::array<Real, 3>& g0,
                      std::array<Real, 3>& dg) {
  const Real norm = std::sqrt(static_cast<Real>(ray.direction[0]) * ray.direction[0] +
                              static_cast<Real>(ray.direction[1]) * ray.direction[1] +
                              static_cast<Real>(ray.direction[2]) * ray.direction[2]);
  for (int a = 0; a < 3; ++a) {
    g0[a] = (static_cast<Real>(ray.origin[a]) - v.origin()[a]) / v.spacing()[a];
    dg[a] = static_cast<Real>(ray.direction[a]) / norm / v.spacing()[a];
  }
}

// Brute-force cell sequence: all plane crossings inside the box, sorted, merged when closer than
// `merge`; each piece's cell is the floor of its midpoint (clamped to the last cell), the
// traversal's documented convention for rays lying in a plane.
inline RefRay reference_cells(const grid::RectVolume& v, const render::Ray& ray,
                              Real merge = 1e-12L) {
  std::array<Real, 3> g0, dg;
  grid_line(v, ray, g0, dg);
  RefRay out;
  Real t_enter = 0, t_exit = INFINITY;
  for (int a = 0; a < 3; ++a) {
    const Real top = v.dims()[a] - 1;
    if (dg[a] == 0) {
      if (g0[a] < 0 || g0[a] > top) return out;
      continue;
    }
    Real t0 = -g0[a] / dg[a], t1 = (top - g0[a]) / dg[a];
    if (t0 > t1) std::swap(t0, t1);
    t_enter = std::max(t_enter, t0);
    t_exit = std::min(t_exit, t1);
  }
  if (!(t_enter < t_exit)) return out;
  out.hit = true;
  out.t_enter = t_enter;
  out.t_exit = t_exit;
  std::vector<Real> ts{t_enter, t_exit};
  for (int a = 0; a < 3; ++a) {
    if (dg[a] == 0) continue;
    for (int m = 0; m < v.dims()[a]; ++m) {
      const Real t = (m - g0[a]) / dg[a];
      if (t > t_enter && t < t_exit) ts.push_back(t);
    }
  }
  std::sort(ts.begin(), ts.end());
  std::vector<Real> merged;
  for (Real t : ts)
    if (merged.empty() || t - merged.back() > merge * (1 + std::fabs(t))) merged.push_back(t);
  if (merged.back() != t_exit) merged.back() = t_exit;
  for (std::size_t n = 0; n + 1 < merged.size(); ++n) {
    RefSegment s;
    s.t0 = merged[n];
    s.t1 = merged[n + 1];
    const Real mid = 0.5L * (s.t0 + s.t1);
    for (int a = 0; a < 3; ++a) {
      const Real g = g0[a] + mid * dg[a];
      s.cell[a] = std::clamp(static_cast<int>(std::floor(g)), 0, v.dims()[a] - 2);
    }
    out.segments.push_back(s);
  }
  return out;
}

struct RefIntegral {
  Real intensity = 0;
  Real transparency = 1;
};

// σ, ε trilinear at grid coordinates g inside the given cell (long double).
inline void trilinear_ld(const grid::RectVolume& v, const std::array<int, 3>& cell,
                         const std::array<Real, 3>& g, Real& sigma, Real& emission) {
  sigma = emission = 0;
  const Real fx = g[0] - cell[0], fy = g[1] - cell[1], fz = g[2] - cell[2];
  for (int c = 0; c < 8; ++c) {
    const int a = c & 1, b = (c >> 1) & 1, d = (c >> 2) & 1;
    const Real w = (a ? fx : 1 - fx) * (b ? fy : 1 - fy) * (d ? fz : 1 - fz);
    sigma += w * v.sigma(cell[0] + a, cell[1] + b, cell[2] + d);
    emission += w * v.emission(cell[0] + a, cell[1] + b, cell[2] + d);
  }
}

// The emission-absorption integral along the whole ray, `pieces` sub-intervals per cell
// segment with `order`-point Gauss–Legendre.
inline RefIntegral reference_integral(const grid::RectVolume& v, const render::Ray& ray,
                                      int pieces = 16, int order = 10) {
  std::vector<Real> xn, wn, x3, w3;
  gauss_legendre(order, xn, wn);
  gauss_legendre(3, x3, w3);
  std::array<Real, 3> g0, dg;
  grid_line(v, ray, g0, dg);
  const RefRay cells = reference_cells(v, ray);
  RefIntegral out;
  Real tau = 0;
  const auto sigma_at = [&](const RefSegment& s, Real t) {
    std::array<Real, 3> g;
    for (int a = 0; a < 3; ++a) g[a] = g0[a] + t * dg[a];
    Real sg, em;
    trilinear_ld(v, s.cell, g, sg, em);
    return std::array<Real, 2>{sg, em};
  };
  // ∫_a^b σ, exact for the cubic σ(t) along one cell.
  const auto depth = [&](const RefSegment& s, Real a, Real b) {
    Real sum = 0;
    for (int i = 0; i < 3; ++i)
      sum += w3[i] * sigma_at(s, 0.5L * (a + b) + 0.5L * (b - a) * x3[i])[0];
    return 0.5L * (b - a) * sum;
  };
  for (const RefSegment& s : cells.segments) {
    const Real h = (s.t1 - s.t0) / pieces;
    for (int p = 0; p < pieces; ++p) {
      const Real a = s.t0 + p * h, b = a + h;
      Real sum = 0;
      for (int i = 0; i < order; ++i) {
        const Real t = 0.5L * (a + b) + 0.5L * h * xn[i];
        sum += wn[i] * sigma_at(s, t)[1] * std::exp(-(tau + depth(s, a, t)));
      }
      out.intensity += 0.5L * h * sum;
      tau += depth(s, a, b);
    }
  }
  out.transparency = std::exp(-tau);
  return out;
}

}  // namespace echo4d::testing
