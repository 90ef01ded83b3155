// The optical depth of one cell piece alone (render/segment.h: segment_optical_depth, which AEB's
// transparency walk uses) against independent answers: the
// shared 25-digit reference integrals (T = e^{−τ}) and, on random cells with the hard cases
// (σ = 0, dense, denormal corners, chords in a face, along an edge, 1e-12 long, corner to
// corner), τ in quad precision by 2-point Gauss–Legendre, exact for the cubic σ is along a chord.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "render/segment.h"
#include "tests/render/random_chords.h"
#include "tests/render/reference_cases.h"
#include "tests/render/reference_integral.h"

namespace echo4d::render {
namespace {

using test::Quad;

constexpr std::uint64_t kSeed = 9151;

// L·∫_0^1 σ(from + s·(to − from)) ds in quad: 2-point Gauss–Legendre is exact for cubics.
Quad reference_depth(const std::array<double, 8>& sigma, const Eigen::Vector3d& from,
                     const Eigen::Vector3d& to, Quad length) {
  const Quad half = Quad(1) / 2, half_gap = half / sqrtq(Quad(3));
  Quad sum = 0;
  for (const Quad s : {half - half_gap, half + half_gap}) {
    const Quad x = from[0] + s * (Quad(to[0]) - from[0]);
    const Quad y = from[1] + s * (Quad(to[1]) - from[1]);
    const Quad z = from[2] + s * (Quad(to[2]) - from[2]);
    sum += test::trilinear(sigma, x, y, z);
  }
  return length * sum / 2;
}

Eigen::Vector3d point(const std::array<double, 3>& p) {
  return {p[0], p[1], p[2]};
}

// The shared reference cases give T to 25 digits for the Euclidean chord: exp(−τ) of the
// interval must contain it (the double length's rounding is carried into the
// reference by scaling τ with L_double / L_exact).
TEST(OpticalDepth, ContainsTheSharedReferenceTransparencies) {
  const std::vector<test::ReferenceCase> cases = test::load_reference_cases();
  ASSERT_GT(cases.size(), 40u);
  for (const test::ReferenceCase& c : cases) {
    const Eigen::Vector3d from = point(c.cell.from), to = point(c.cell.to);
    const double length = (to - from).norm();
    Quad exact_length = 0;
    for (int k = 0; k < 3; ++k) exact_length += (Quad(to[k]) - from[k]) * (Quad(to[k]) - from[k]);
    exact_length = sqrtq(exact_length);
    const Quad t = test::parse_quad(c.transparency);
    if (!(t > 0)) continue;  // opaque beyond what a double exp can resolve
    const Quad tau = -logq(t) * (Quad(length) / exact_length);
    const std::string where = "case " + std::to_string(c.id) + " (" + c.family + ")";
    const Interval depth = segment_optical_depth({c.cell.sigma, c.cell.emission}, from, to, length);
    // 1e-22 relative: the reference's 25 digits.
    EXPECT_LE(Quad(depth.lo()), tau * (1 + Quad(1e-22))) << where;
    EXPECT_GE(Quad(depth.hi()), tau * (1 - Quad(1e-22))) << where;
  }
}

TEST(OpticalDepth, ContainsQuadReferenceAndIsTight) {
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> unit(0, 1);
  const double scales[] = {1.0, 0.0, 1e4, 3e-320, 30.0, 1e-310, 1e6};
  int failures = 0;
  for (int i = 0; i < 5000 && failures < 5; ++i) {
    std::array<double, 8> sigma{};
    for (double& v : sigma) v = scales[i % 7] * unit(rng) * (rng() % 5 ? 1.0 : 0.0);
    const test::Chord chord = test::random_chord(rng, i);
    const Eigen::Vector3d &p = chord.from, &q = chord.to;
    // World lengths from cell-sized to very long pieces, and 0.
    const double length = i % 13 == 0 ? 0.0 : std::pow(10.0, 4 * unit(rng) - 2);
    const Interval depth = segment_optical_depth({sigma, {}}, p, q, length);
    const Quad exact = reference_depth(sigma, p, q, length);
    const std::string where = "case " + std::to_string(i) + " (seed " + std::to_string(kSeed) +
                              "); replay: render_tests --gtest_filter=OpticalDepth.*";
    const bool contains = Quad(depth.lo()) <= exact && exact <= Quad(depth.hi());
    // Tight: within 2^-44 of the value plus the absolute terms' scale (the underflow floor
    // (1 + L)·2^-1040 dominates for subnormal corners).
    double sigma_max = 0;
    for (double v : sigma) sigma_max = std::max(sigma_max, v);
    const bool tight = depth.hi() - depth.lo() <= 0x1p-44 * static_cast<double>(exact) +
                                                      0x1p-46 * length * sigma_max +
                                                      (1 + length) * 0x1p-1038;
    if (!contains || !tight) {
      ++failures;
      ADD_FAILURE() << where << ": [" << depth.lo() << ", " << depth.hi() << "] exact "
                    << test::quad_to_string(exact);
    }
    // σ = 0 or a zero length: exactly 0.
    if (sigma_max == 0 || length == 0) {
      EXPECT_EQ(depth.lo(), 0) << where;
      EXPECT_EQ(depth.hi(), 0) << where;
    }
  }
}

}  // namespace
}  // namespace echo4d::render
