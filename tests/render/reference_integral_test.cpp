// The reference quadrature itself, and the shared tests/data references through it.
#include "tests/render/reference_integral.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "tests/render/reference_cases.h"

namespace echo4d::test {

GaussLegendre::GaussLegendre(int n) : nodes(n), weights(n) {
  // Newton's method on P_n from Chebyshev-like starting points, in quad precision.
  for (int i = 0; i < n; ++i) {
    Quad x = cosq(acosq(Quad(-1)) * (i + Quad(0.75)) / (n + Quad(0.5)));
    Quad dp = 0;
    for (int it = 0; it < 100; ++it) {
      Quad p0 = 1, p1 = x;
      for (int k = 2; k <= n; ++k) {
        const Quad p2 = ((2 * k - 1) * x * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (x * p1 - p0) / (x * x - 1);
      const Quad dx = p1 / dp;
      x -= dx;
      if (fabsq(dx) < Quad(1e-33)) break;
    }
    // Map [-1,1] to [0,1].
    nodes[i] = (1 - x) / 2;
    weights[i] = 1 / ((1 - x * x) * dp * dp);
  }
}

ReferenceValue reference_integral(const ReferenceCell& cell, Quad length) {
  static const GaussLegendre outer(24);
  static const GaussLegendre inner(2);
  Quad d[3];
  for (int i = 0; i < 3; ++i) d[i] = Quad(cell.to[i]) - Quad(cell.from[i]);
  if (length < 0) length = sqrtq(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
  auto at = [&](const std::array<double, 8>& c, Quad s) {
    return trilinear(c, cell.from[0] + s * d[0], cell.from[1] + s * d[1], cell.from[2] + s * d[2]);
  };
  auto depth_between = [&](Quad a, Quad b) {  // L ∫_a^b σ, exact for the cubic
    Quad sum = 0;
    for (std::size_t i = 0; i < inner.nodes.size(); ++i)
      sum += inner.weights[i] * at(cell.sigma, a + (b - a) * inner.nodes[i]);
    return length * (b - a) * sum;
  };
  // Panels: at most 1/2 optical depth each (σ_max from the corners bounds σ in the cell); the
  // 24-point rule's error on such a panel is of order 0.5^48/48!, far below 1e-30.
  const double sigma_max = *std::max_element(cell.sigma.begin(), cell.sigma.end());
  const double total_max = sigma_max * double(length);
  const int panels = std::max(8, int(std::ceil(total_max * 2)));
  ReferenceValue r;
  Quad depth = 0;
  for (int p = 0; p < panels; ++p) {
    const Quad a = Quad(p) / panels, b = Quad(p + 1) / panels;
    // Beyond optical depth 150 the rest is below e^-150 ≈ 7e-66 times the largest emission (≤ 1e6
    // in every test), far below the 1e-30 this reference promises.
    if (depth > 150) break;
    Quad sum = 0;
    for (std::size_t i = 0; i < outer.nodes.size(); ++i) {
      const Quad s = a + (b - a) * outer.nodes[i];
      sum += outer.weights[i] * at(cell.emission, s) * expq(-(depth + depth_between(a, s)));
    }
    r.intensity += length * (b - a) * sum;
    depth += depth_between(a, b);
  }
  r.transparency = expq(-depth_between(0, 1));
  return r;
}

std::string quad_to_string(Quad v) {
  char buf[64];
  quadmath_snprintf(buf, sizeof buf, "%.30Qg", v);
  return buf;
}

Quad parse_quad(const std::string& text) {
  return strtoflt128(text.c_str(), nullptr);
}

namespace {

// The shared 25-digit references (computed independently with 40-digit tanh-sinh) agree with
// this quadrature: a check of the checker before it judges the rules.
TEST(ReferenceIntegral, AgreesWithSharedReferences) {
  const auto cases = load_reference_cases();
  ASSERT_GE(cases.size(), 50u);
  for (const auto& c : cases) {
    const ReferenceValue v = reference_integral(c.cell);
    const Quad i_ref = parse_quad(c.intensity), t_ref = parse_quad(c.transparency);
    // 25 significant digits in the file: agreement to 1e-23 relative (plus 1e-30 absolute for
    // values near zero) is what both references can promise.
    EXPECT_LE(fabsq(v.intensity - i_ref), Quad(1e-23) * fabsq(i_ref) + Quad(1e-30))
        << "case " << c.id << " (" << c.family << "): quad " << quad_to_string(v.intensity)
        << " vs file " << c.intensity;
    EXPECT_LE(fabsq(v.transparency - t_ref), Quad(1e-23) * fabsq(t_ref) + Quad(1e-30))
        << "case " << c.id << " (" << c.family << "): quad " << quad_to_string(v.transparency)
        << " vs file " << c.transparency;
  }
}

// Closed form: constant σ and ε give I = ε/σ (1 - e^{-σL}).
TEST(ReferenceIntegral, ConstantCellClosedForm) {
  ReferenceCell c;
  c.sigma.fill(3.5);
  c.emission.fill(0.75);
  c.from = {0.1, 0.2, 0.3};
  c.to = {0.9, 0.7, 1.0};
  const ReferenceValue v = reference_integral(c);
  const Quad L = sqrtq(Quad(0.8) * 0.8 + Quad(0.5) * 0.5 + Quad(0.7) * 0.7);
  // The inputs are doubles: compute the closed form from the same doubles.
  const Quad dx = Quad(0.9) - Quad(0.1), dy = Quad(0.7) - Quad(0.2), dz = Quad(1.0) - Quad(0.3);
  const Quad L_exact = sqrtq(dx * dx + dy * dy + dz * dz);
  (void)L;
  const Quad expected = Quad(0.75) / 3.5 * (1 - expq(-3.5 * L_exact));
  EXPECT_LE(fabsq(v.intensity - expected), Quad(1e-30)) << quad_to_string(v.intensity);
  EXPECT_LE(fabsq(v.transparency - expq(-3.5 * L_exact)), Quad(1e-30));
}

}  // namespace
}  // namespace echo4d::test
