// Restriction of a trilinear cell to a chord (render/trilinear_line.h) against an independent
// quad-precision evaluation of the interpolant along the chord: the nominal Bernstein cubic
// times the declared error factors must enclose L·f(P(s)) at every s, for both fields, on random
// cells and the hard cases (σ = 0, dense and bright cells, denormal corners, chords in a face,
// along an edge, 1e-12 long, corner to corner).
#include "render/trilinear_line.h"

#include <gtest/gtest.h>

#include <random>

#include "tests/render/random_chords.h"
#include "tests/render/reference_integral.h"

namespace echo4d::render {
namespace {

using test::Quad;

constexpr std::uint64_t kSeed = 4207;

// Bernstein cubic at s in quad.
Quad bernstein(const std::array<double, 4>& b, Quad s) {
  const Quad t = 1 - s;
  return b[0] * t * t * t + 3 * b[1] * s * t * t + 3 * b[2] * s * s * t + b[3] * s * s * s;
}

using test::Chord;
using test::random_chord;

// |exact - nominal| ≤ relative·nominal + absolute at s, both in quad.
::testing::AssertionResult encloses(const std::array<double, 8>& corners,
                                    const std::array<double, 4>& nominal, double relative,
                                    double absolute, const Chord& c, Quad length) {
  for (int i = 0; i <= 32; ++i) {
    const Quad s = Quad(i) / 32;
    const Quad x = c.from[0] + s * (Quad(c.to[0]) - c.from[0]);
    const Quad y = c.from[1] + s * (Quad(c.to[1]) - c.from[1]);
    const Quad z = c.from[2] + s * (Quad(c.to[2]) - c.from[2]);
    const Quad exact = length * test::trilinear(corners, x, y, z);
    const Quad nom = bernstein(nominal, s);
    const Quad error = exact > nom ? exact - nom : nom - exact;
    if (!(error <= Quad(relative) * nom + Quad(absolute)))
      return ::testing::AssertionFailure()
             << "at s = " << i << "/32: exact " << test::quad_to_string(exact) << " nominal "
             << test::quad_to_string(nom) << " error " << test::quad_to_string(error);
  }
  return ::testing::AssertionSuccess();
}

TEST(TrilinearLine, RestrictionEnclosesTheInterpolantAlongTheChord) {
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> unit(0, 1);
  const double sigma_scales[] = {1.0, 0.0, 1e4, 3e-320, 1.0, 30.0, 1e-310};
  const double emission_scales[] = {1.0, 1e6, 1.0, 1e-310, 5e-324};
  int failures = 0;
  for (int i = 0; i < 3000 && failures < 5; ++i) {
    CellValues cell;
    for (double& v : cell.sigma) v = sigma_scales[i % 7] * unit(rng) * (rng() % 6 ? 1.0 : 0.0);
    for (double& v : cell.emission) v = emission_scales[i % 5] * unit(rng);
    if (i % 11 == 3) cell.emission[rng() % 8] = -0.0;  // valid input: a zero
    const Chord c = random_chord(rng, i);
    const Ball length = euclidean_length(c.from, c.to);
    Quad exact_length = 0;
    for (int k = 0; k < 3; ++k)
      exact_length += (Quad(c.to[k]) - c.from[k]) * (Quad(c.to[k]) - c.from[k]);
    exact_length = sqrtq(exact_length);
    ASSERT_LE(Quad(length.lo()), exact_length);
    ASSERT_GE(Quad(length.hi()), exact_length);
    const SegmentPolynomials seg = restrict_to_segment(cell, c.from, c.to, length);
    const std::string where = "case " + std::to_string(i) + " (seed " + std::to_string(kSeed) +
                              "); replay: render_tests "
                              "--gtest_filter=TrilinearLine."
                              "RestrictionEnclosesTheInterpolantAlongTheChord";
    auto zero = [](const std::array<double, 8>& v) {
      for (double x : v)
        if (x != 0) return false;
      return true;
    };
    EXPECT_EQ(seg.absorption_zero, zero(cell.sigma)) << where;
    EXPECT_EQ(seg.emission_zero, zero(cell.emission)) << where;
    const auto sigma_ok = encloses(cell.sigma, seg.absorption, seg.absorption_relative_error,
                                   seg.absorption_absolute_error, c, exact_length);
    const auto emission_ok = encloses(cell.emission, seg.emission, seg.emission_relative_error,
                                      seg.emission_absolute_error, c, exact_length);
    if (!sigma_ok || !emission_ok) {
      ++failures;
      ADD_FAILURE() << where << ": sigma " << sigma_ok.message() << " emission "
                    << emission_ok.message();
    }
    // The two fields are computed side by side: each must equal the one-field computation from
    // the public box corners (bitwise; a zero field has exact +0 coefficients).
    for (int field = 0; field < 2; ++field) {
      const auto& corners = field == 0 ? cell.sigma : cell.emission;
      const auto& got = field == 0 ? seg.absorption : seg.emission;
      if (zero(corners)) {
        for (double v : got) EXPECT_TRUE(v == 0 && !std::signbit(v)) << where;
        continue;
      }
      const std::array<Ball, 8> box = box_corner_values(corners, c.from, c.to);
      const std::array<double, 4> alone = {
          box[0].mid * length.mid, ((box[1].mid + box[2].mid) + box[4].mid) / 3.0 * length.mid,
          ((box[6].mid + box[5].mid) + box[3].mid) / 3.0 * length.mid, box[7].mid * length.mid};
      for (int k = 0; k < 4; ++k) EXPECT_EQ(got[k], alone[k]) << where << " field " << field;
    }
  }
}

}  // namespace
}  // namespace echo4d::render
