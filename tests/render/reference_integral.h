// Independent high-precision references for the emission-absorption integral of one trilinear
// cell along a chord, in __float128 (113-bit significand): the interpolant is evaluated directly
// at each point of the line (no polynomial coefficients, no Bernstein form, nothing shared with
// the code under test), the inner integral τ is exact by 2-point Gauss–Legendre on each panel
// (exact for the cubic σ), and the outer integral is composite 24-point Gauss–Legendre on panels
// split so the optical depth across each is at most 1/2 (truncation far below 1e-30 relative).
#pragma once

#include <quadmath.h>

#include <array>
#include <string>
#include <vector>

namespace echo4d::test {

using Quad = __float128;

struct ReferenceCell {
  std::array<double, 8> sigma{};
  std::array<double, 8> emission{};
  std::array<double, 3> from{};
  std::array<double, 3> to{};
};

struct ReferenceValue {
  Quad intensity = 0;
  Quad transparency = 1;
};

// Gauss–Legendre nodes and weights on [0,1], computed once in quad precision.
struct GaussLegendre {
  std::vector<Quad> nodes, weights;
  explicit GaussLegendre(int n);
};

inline Quad trilinear(const std::array<double, 8>& c, Quad x, Quad y, Quad z) {
  Quad v = 0;
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int i = 0; i < 2; ++i)
        v += Quad(c[i + 2 * j + 4 * k]) * (i ? x : 1 - x) * (j ? y : 1 - y) * (k ? z : 1 - z);
  return v;
}

// `length` overrides the Euclidean chord length (the integrate_segment contract takes it as an
// argument); negative means |to - from|.
ReferenceValue reference_integral(const ReferenceCell& cell, Quad length = -1);

std::string quad_to_string(Quad v);  // 30 significant digits
Quad parse_quad(const std::string& text);

}  // namespace echo4d::test
