// Every rule against independent answers: the shared 25-digit references, closed forms, our own
// __float128 quadrature on many seeded random cells, and the hard cases of issue 4.
#include "render/rules.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <limits>
#include <random>
#include <vector>

#include "render/segment.h"
#include "render/series_double.h"
#include "render/trilinear_line.h"
#include "render/util/error.h"
#include "tests/render/reference_cases.h"
#include "tests/render/reference_integral.h"

namespace echo4d::render {
namespace {

using test::Quad;
using test::quad_to_string;

constexpr Rule kAllRules[] = {Rule::pcb, Rule::trapezoid, Rule::simpson, Rule::power,
                              Rule::automatic};

CellValues cell_of(const test::ReferenceCell& c) {
  CellValues v;
  v.sigma = c.sigma;
  v.emission = c.emission;
  return v;
}
Eigen::Vector3d vec(const std::array<double, 3>& p) {
  return {p[0], p[1], p[2]};
}

SegmentResult run(const test::ReferenceCell& c, Rule rule, double tol) {
  return integrate_chord(cell_of(c), vec(c.from), vec(c.to), rule, tol);
}

// lower ≤ exact ≤ upper compared in quad precision (the double bounds convert exactly).
::testing::AssertionResult contains(const Amended& a, Quad exact, const char* what) {
  if (Quad(a.lower) <= exact && exact <= Quad(a.upper) && a.lower <= a.estimate &&
      a.estimate <= a.upper)
    return ::testing::AssertionSuccess();
  char buf[256];
  std::snprintf(buf, sizeof buf, "%s: [%.17g, %.17g, %.17g] does not contain %s", what, a.lower,
                a.estimate, a.upper, quad_to_string(exact).c_str());
  return ::testing::AssertionFailure() << buf;
}

// Rules whose work caps are far beyond a tolerance: met must hold there (pcb is first order).
bool must_meet(Rule rule, int bits) {
  switch (rule) {
    case Rule::pcb:
      return bits <= 12;
    case Rule::trapezoid:
      return bits <= 30;
    default:
      return bits <= 44;
  }
}

TEST(Rules, SharedReferencesEveryRuleEveryTolerance) {
  const auto cases = test::load_reference_cases();
  for (const auto& c : cases) {
    const Quad i_ref = test::parse_quad(c.intensity), t_ref = test::parse_quad(c.transparency);
    for (Rule rule : kAllRules) {
      for (int bits : {4, 8, 12, 16, 20, 24, 30, 36, 40, 44, 48, 50}) {
        // The low-order rules get slow at tight tolerances (pcb is first order, trapezoid second:
        // ~10^5 pieces at 2^-16, resp. panels at 2^-32); speed belongs in bench/, not here.
        if (rule == Rule::pcb && bits > 12) continue;
        if (rule == Rule::trapezoid && bits > 24) continue;
        const double tol = std::ldexp(1.0, -bits);
        const SegmentResult r = run(c.cell, rule, tol);
        const std::string where = "case " + std::to_string(c.id) + " (" + c.family + ") rule " +
                                  std::string(rule_name(rule)) + " tol 2^-" + std::to_string(bits);
        EXPECT_TRUE(contains(r.intensity, i_ref, ("I " + where).c_str()));
        EXPECT_TRUE(contains(r.transparency, t_ref, ("T " + where).c_str()));
        if (r.met) {
          EXPECT_LE(r.intensity.width(), tol) << where;
          EXPECT_LE(r.transparency.width(), tol) << where;
        } else if (must_meet(rule, bits)) {
          ADD_FAILURE() << where << ": not met, I width " << r.intensity.width() << " T width "
                        << r.transparency.width();
        }
      }
    }
  }
}

// ---- closed forms ----

struct ClosedCase {
  const char* name;
  test::ReferenceCell cell;
  Quad intensity;
  Quad transparency;
};

Quad chord_length(const test::ReferenceCell& c) {
  Quad s = 0;
  for (int i = 0; i < 3; ++i)
    s += (Quad(c.to[i]) - Quad(c.from[i])) * (Quad(c.to[i]) - Quad(c.from[i]));
  return sqrtq(s);
}

// ∫_0^1 of a cubic along the chord: 2-point Gauss–Legendre is exact for cubics.
Quad chord_mean(const std::array<double, 8>& v, const test::ReferenceCell& c) {
  const Quad r = sqrtq(Quad(3)) / 6, nodes[2] = {Quad(0.5) - r, Quad(0.5) + r};
  Quad sum = 0;
  for (Quad s : nodes)
    sum += test::trilinear(v, c.from[0] + s * (Quad(c.to[0]) - c.from[0]),
                           c.from[1] + s * (Quad(c.to[1]) - c.from[1]),
                           c.from[2] + s * (Quad(c.to[2]) - c.from[2])) /
           2;
  return sum;
}

std::vector<ClosedCase> closed_cases() {
  std::vector<ClosedCase> out;
  auto chord = [](test::ReferenceCell c) {
    c.from = {0.1, 0.0, 0.35};
    c.to = {0.95, 1.0, 0.6};
    return c;
  };
  for (double sigma : {0.25, 1.0, 7.5, 300.0, 1e4}) {
    for (double eps : {0.5, 1e6}) {
      test::ReferenceCell c = chord({});
      c.sigma.fill(sigma);
      c.emission.fill(eps);
      const Quad L = chord_length(c), T = expq(-Quad(sigma) * L);
      out.push_back({"constant", c, Quad(eps) / sigma * (1 - T), T});
    }
  }
  {  // σ = 0: I = ∫ε exactly, T = 1.
    test::ReferenceCell c = chord({});
    c.emission = {0.1, 0.9, 0.4, 0.3, 0.8, 0.05, 0.6, 0.7};
    out.push_back({"transparent", c, chord_length(c) * chord_mean(c.emission, c), 1});
  }
  {  // ε = 0: I = 0.
    test::ReferenceCell c = chord({});
    c.sigma = {0.1, 0.9, 0.4, 0.3, 0.8, 0.05, 0.6, 0.7};
    out.push_back({"dark", c, 0, expq(-chord_length(c) * chord_mean(c.sigma, c))});
  }
  for (double scale : {1.0, 30.0}) {  // σ linear in x, ε = κσ: I = κ(1 - T).
    test::ReferenceCell c = chord({});
    for (int i = 0; i < 8; ++i) {
      c.sigma[i] = scale * (0.2 + 0.7 * (i & 1));
      c.emission[i] = 0.375 * c.sigma[i];  // κ and the σ values are exact in double
    }
    const Quad T = expq(-chord_length(c) * chord_mean(c.sigma, c));
    out.push_back({"linear, eps/sigma constant", c, Quad(0.375) * (1 - T), T});
  }
  return out;
}

TEST(Rules, ClosedFormsEveryRule) {
  for (const ClosedCase& cc : closed_cases()) {
    for (Rule rule : kAllRules) {
      for (int bits : {6, 12, 24, 40}) {
        if (rule == Rule::pcb && bits > 12) continue;
        if (rule == Rule::trapezoid && bits > 24) continue;
        // Absolute tolerance, so bright cells (ε = 1e6) are asked for relative 2^-bits·1e-6.
        const double tol = std::ldexp(1.0, -bits);
        const SegmentResult r = run(cc.cell, rule, tol);
        const std::string where = std::string(cc.name) + " sigma " +
                                  std::to_string(cc.cell.sigma[0]) + " eps " +
                                  std::to_string(cc.cell.emission[0]) + " rule " +
                                  std::string(rule_name(rule)) + " 2^-" + std::to_string(bits);
        EXPECT_TRUE(contains(r.intensity, cc.intensity, ("I " + where).c_str()));
        EXPECT_TRUE(contains(r.transparency, cc.transparency, ("T " + where).c_str()));
        if (r.met) {
          EXPECT_LE(r.intensity.width(), tol) << where;
        }
        // Absolute tolerance on a bright cell (I ~ 1e6) asks for 20 more bits of relative
        // precision: judge feasibility by the relative precision requested.
        const int relative_bits =
            bits + std::max(0, int(std::ceil(std::log2(double(cc.intensity)))));
        if (must_meet(rule, relative_bits)) {
          EXPECT_TRUE(r.met) << where << " width " << r.intensity.width();
        }
      }
    }
  }
}

TEST(Rules, ExactAnswersWhereTheFieldsVanish) {
  test::ReferenceCell c;
  c.from = {0.2, 0.3, 0.4};
  c.to = {0.9, 0.1, 0.8};
  c.sigma = {1, 2, 3, 4, 5, 6, 7, 8};
  for (Rule rule : kAllRules) {
    const SegmentResult dark = run(c, rule, 1e-9);  // ε = 0 exactly: I = [0, 0]
    EXPECT_EQ(dark.intensity.lower, 0.0);
    EXPECT_EQ(dark.intensity.upper, 0.0);
    EXPECT_TRUE(dark.met);
    test::ReferenceCell e = c;
    e.sigma.fill(0.0);
    e.emission.fill(1.0);
    const SegmentResult clear = run(e, rule, 1e-9);  // σ = 0 exactly: T = [1, 1], no 0/0
    EXPECT_EQ(clear.transparency.lower, 1.0);
    EXPECT_EQ(clear.transparency.upper, 1.0);
    EXPECT_TRUE(std::isfinite(clear.intensity.estimate));
    EXPECT_TRUE(contains(clear.intensity, chord_length(e), std::string(rule_name(rule)).c_str()));
  }
}

// ---- hard cases ----

TEST(Rules, ZeroLengthAndTinySegments) {
  test::ReferenceCell c;
  c.sigma = {0.5, 0.9, 0.1, 0.3, 0.7, 0.2, 0.6, 0.4};
  c.emission = {0.3, 0.2, 0.9, 0.5, 0.1, 0.8, 0.7, 0.6};
  c.from = c.to = {0.3, 0.6, 0.2};
  for (Rule rule : kAllRules) {
    const SegmentResult zero = run(c, rule, 1e-12);
    EXPECT_EQ(zero.intensity.lower, 0.0);
    EXPECT_EQ(zero.intensity.upper, 0.0);
    EXPECT_EQ(zero.transparency.lower, 1.0);
    EXPECT_TRUE(zero.met);
    // integrate_segment with world_length exactly 0 as well.
    const SegmentResult zero_length =
        integrate_segment(cell_of(c), vec(c.from), vec(c.from), 0.0, rule, 1e-12);
    EXPECT_EQ(zero_length.intensity.upper, 0.0);
  }
  for (double len : {1e-6, 1e-9, 1e-12}) {
    test::ReferenceCell t = c;
    t.to = {c.from[0] + len, c.from[1] + len / 2, c.from[2]};
    const test::ReferenceValue ref = test::reference_integral(t);
    for (Rule rule : kAllRules) {
      for (double tol : {1e-3, 1e-20, 0.0}) {
        const SegmentResult r = run(t, rule, tol);
        const std::string where =
            "len " + std::to_string(len) + " rule " + std::string(rule_name(rule));
        EXPECT_TRUE(contains(r.intensity, ref.intensity, where.c_str()));
        EXPECT_TRUE(contains(r.transparency, ref.transparency, where.c_str()));
        // Relative precision ~1e-13 of a ≤ 1e-9 value is reachable: an absolute 1e-20 is met
        // by I (T ≈ 1 - 1e-9 cannot have a width below its ulp 1.1e-16, so r.met is false).
        if (tol == 1e-20 && rule != Rule::pcb && len <= 1e-9) {
          EXPECT_LE(r.intensity.width(), tol) << where;
        }
      }
    }
  }
}

TEST(Rules, DenormalInputs) {
  const double dm = std::numeric_limits<double>::denorm_min();
  test::ReferenceCell c;
  c.sigma = {dm, 3 * dm, 0, 1e-310, dm, 0, 2e-320, 5 * dm};
  c.emission = {1e-310, dm, 7 * dm, 0, 2e-315, dm, 0, 1e-308};
  c.from = {0.0, 0.25, 0.5};
  c.to = {1.0, 0.75, 0.5};
  const test::ReferenceValue ref = test::reference_integral(c);
  for (Rule rule : kAllRules) {
    for (double tol : {1e-3, 0.0}) {
      const SegmentResult r = run(c, rule, tol);
      EXPECT_TRUE(contains(r.intensity, ref.intensity, std::string(rule_name(rule)).c_str()));
      EXPECT_TRUE(contains(r.transparency, ref.transparency, std::string(rule_name(rule)).c_str()));
      EXPECT_TRUE(std::isfinite(r.intensity.upper) && std::isfinite(r.intensity.estimate));
      if (tol > 0) {
        EXPECT_TRUE(r.met);
      }
    }
  }
}

TEST(Rules, SegmentsInAFaceAndAlongAnEdge) {
  test::ReferenceCell c;
  c.sigma = {2.0, 0.1, 1.5, 0.7, 0.3, 2.5, 0.9, 1.1};
  c.emission = {0.4, 1.0, 0.2, 0.6, 0.9, 0.1, 0.5, 0.8};
  const std::array<std::array<double, 6>, 5> chords{{
      {0, 0, 0, 1, 0, 0},        // along an edge
      {1, 1, 0, 1, 1, 1},        // along another edge
      {0, 0.3, 0, 1, 0.8, 0},    // in the face z = 0
      {0.2, 1, 0.1, 0.9, 1, 1},  // in the face y = 1
      {1, 1, 1, 0, 0, 0},        // the long diagonal, backwards
  }};
  for (const auto& ch : chords) {
    test::ReferenceCell t = c;
    t.from = {ch[0], ch[1], ch[2]};
    t.to = {ch[3], ch[4], ch[5]};
    const test::ReferenceValue ref = test::reference_integral(t);
    for (Rule rule : kAllRules) {
      for (int bits : {8, 30}) {
        if (rule == Rule::pcb && bits > 12) continue;
        const double tol = std::ldexp(1.0, -bits);
        const SegmentResult r = run(t, rule, tol);
        EXPECT_TRUE(contains(r.intensity, ref.intensity, std::string(rule_name(rule)).c_str()));
        EXPECT_TRUE(
            contains(r.transparency, ref.transparency, std::string(rule_name(rule)).c_str()));
        EXPECT_TRUE(r.met);
      }
    }
  }
}

TEST(Rules, ToleranceZeroOrTinyTerminatesWithValidBounds) {
  test::ReferenceCell c;
  c.sigma = {0.8, 0.1, 0.5, 0.9, 0.3, 0.6, 0.2, 0.4};
  c.emission = {0.1, 0.7, 0.3, 0.8, 0.9, 0.2, 0.5, 0.6};
  c.from = {0.0, 0.1, 0.2};
  c.to = {1.0, 0.9, 0.7};
  const test::ReferenceValue ref = test::reference_integral(c);
  for (Rule rule : kAllRules) {
    for (double tol : {0.0, 1e-300}) {
      const SegmentResult r = run(c, rule, tol);
      EXPECT_FALSE(r.met);
      EXPECT_TRUE(contains(r.intensity, ref.intensity, std::string(rule_name(rule)).c_str()));
      // Work stays bounded by the rule's cap (no runaway loop).
      EXPECT_LE(r.evaluations, 2 * kMaxPcbPieces + 2 * kMaxTrapezoidPanels);
    }
  }
  // The high-order rules end at the rounding floor, a few hundred ulps at most.
  EXPECT_LE(run(c, Rule::power, 0.0).intensity.width(), 1e-13);
  EXPECT_LE(run(c, Rule::simpson, 0.0).intensity.width(), 1e-13);
}

// Issue 18: σ = 1e308 made the Bernstein coefficients inf and the piece length 0, so every rule
// but pcb looped for ever; σ·L near 1e305 made ~1e305 pieces, each short of the tail bound at
// tolerance 0. Every answer now ends within the segment cap, holds the exact value (here a few
// ulps of 1e-308 or of 1e-305: the lower bound must be below it) and has no NaN.
TEST(Rules, HugeAbsorptionEndsUnmetWithHonestBounds) {
  const Eigen::Vector3d from(0, 0, 0), to(1, 1, 1);
  for (double sigma : {1e280, 1e305, 1e307, 1e308, 1.7976931348623157e308}) {
    for (bool mixed : {false, true}) {
      CellValues cell;
      for (int i = 0; i < 8; ++i) {
        cell.sigma[i] = mixed && i % 3 == 0 ? 0.0 : sigma;
        cell.emission[i] = 1.0 + 0.1 * i;
      }
      for (Rule rule : kAllRules) {
        // (Tolerance 0 on in-range coefficients: SegmentWorkIsCappedAtToleranceZero.)
        for (double tol : {1e-6, 0.0}) {
          if (tol == 0 && sigma < 1e300) continue;
          const SegmentResult r = integrate_chord(cell, from, to, rule, tol);
          const std::string what = std::string(rule_name(rule)) + " sigma " +
                                   std::to_string(sigma) + (mixed ? " mixed" : "") + " tol " +
                                   std::to_string(tol);
          EXPECT_LE(r.evaluations, kMaxSegmentEvaluations + 2 * kMaxTrapezoidPanels + 2) << what;
          for (const Amended& a : {r.intensity, r.transparency}) {
            EXPECT_FALSE(std::isnan(a.lower) || std::isnan(a.estimate) || std::isnan(a.upper))
                << what;
            EXPECT_TRUE(a.lower <= a.estimate && a.estimate <= a.upper) << what;
          }
          // The exact intensity is at most ε_max/σ (uniform σ) or, where σ rises from 0 like
          // 3σs at the start of the diagonal, about ε·√(π/(6√3σ))·√3 < 2/√σ: a lower bound must
          // be below that; the upper bound is finite (∫ε ≤ 1.8·√3).
          EXPECT_LE(r.intensity.lower, mixed ? 2.0 / std::sqrt(sigma) : 2.0 / sigma) << what;
          EXPECT_TRUE(std::isfinite(r.intensity.upper)) << what;
          EXPECT_GE(r.intensity.upper, r.intensity.lower) << what;
          EXPECT_GE(r.transparency.lower, 0.0) << what;
          EXPECT_LE(r.transparency.upper, 1.0) << what;
          if (tol == 0) {
            EXPECT_FALSE(r.met) << what;
          }
        }
      }
    }
  }
}

// Tolerance 0 on a dense cell (σ·L ≈ 1.7e5: ~10^5 pieces of optical depth 1) never reaches the
// tail bound (it stays ≥ 2^-1074 > 0): without the segment cap the power rule evaluated every
// piece, ~10^7 evaluations; now it stops at the cap with the rest bounded.
TEST(Rules, SegmentWorkIsCappedAtToleranceZero) {
  CellValues cell;
  for (int i = 0; i < 8; ++i) {
    cell.sigma[i] = 1e5;
    cell.emission[i] = 0.5 + 0.125 * i;
  }
  for (Rule rule : kAllRules) {
    const SegmentResult r = integrate_chord(cell, {0, 0, 0}, {1, 1, 1}, rule, 0.0);
    EXPECT_LE(r.evaluations, kMaxSegmentEvaluations + 2 * kMaxTrapezoidPanels + 2)
        << rule_name(rule);
    EXPECT_FALSE(r.met);
    // I ≤ ε_max/σ = 1.375e-5 and I ≥ ε_min/σ·(1 − e^{−σL}) = 5e-6.
    EXPECT_LE(r.intensity.lower, 1.375e-5) << rule_name(rule);
    EXPECT_GE(r.intensity.upper, 5e-6) << rule_name(rule);
    EXPECT_TRUE(r.intensity.lower <= r.intensity.estimate &&
                r.intensity.estimate <= r.intensity.upper);
  }
}

// Emission near the largest double: the bounds overflow (upper +inf, never met), the estimate
// and the lower bound are numbers, not NaN, and the work is not the 10^6 evaluations of a rule
// fed NaN derivative bounds.
TEST(Rules, EmissionNearTheLargestDoubleHasNoNaN) {
  CellValues cell;
  for (int i = 0; i < 8; ++i) {
    cell.sigma[i] = 1.0;
    cell.emission[i] = 1.7e308;
  }
  for (Rule rule : kAllRules) {
    const SegmentResult r = integrate_chord(cell, {0, 0, 0}, {1, 1, 1}, rule, 1e-6);
    EXPECT_FALSE(r.met) << rule_name(rule);
    EXPECT_FALSE(std::isnan(r.intensity.lower) || std::isnan(r.intensity.estimate))
        << rule_name(rule);
    EXPECT_TRUE(r.intensity.lower <= r.intensity.estimate) << rule_name(rule);
    EXPECT_EQ(r.intensity.upper, std::numeric_limits<double>::infinity()) << rule_name(rule);
    EXPECT_LE(r.evaluations, 1) << rule_name(rule);
  }
}

TEST(Rules, RejectsBadInput) {
  const CellValues good = [] {
    CellValues v;
    v.sigma.fill(1.0);
    v.emission.fill(1.0);
    return v;
  }();
  const Eigen::Vector3d a(0.1, 0.2, 0.3), b(0.9, 0.8, 0.7);
  auto expect_error = [&](CellValues cell, Eigen::Vector3d from, Eigen::Vector3d to, double tol,
                          const std::string& needle) {
    try {
      integrate_chord(cell, from, to, Rule::automatic, tol);
      ADD_FAILURE() << "accepted input that should fail with '" << needle << "'";
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  CellValues bad = good;
  bad.sigma[3] = std::nan("");
  expect_error(bad, a, b, 1e-6, "sigma[3]");
  bad = good;
  bad.emission[5] = -0.5;
  expect_error(bad, a, b, 1e-6, "negative");
  bad = good;
  bad.emission[0] = std::numeric_limits<double>::infinity();
  expect_error(bad, a, b, 1e-6, "finite");
  expect_error(good, Eigen::Vector3d(1.5, 0, 0), b, 1e-6, "outside the cell");
  expect_error(good, a, Eigen::Vector3d(0, -1e-300, 0), 1e-6, "outside the cell");
  expect_error(good, a, Eigen::Vector3d(0, std::nan(""), 0), 1e-6, "finite");
  expect_error(good, a, b, -1.0, "tolerance");
  expect_error(good, a, b, std::numeric_limits<double>::infinity(), "tolerance");
  EXPECT_THROW(integrate_segment(good, a, b, -1.0, Rule::power, 1e-6), InputError);
  EXPECT_THROW(integrate_segment(good, a, b, std::nan(""), Rule::power, 1e-6), InputError);
  EXPECT_THROW(parse_rule("simpsons"), InputError);
  for (Rule rule : kAllRules) EXPECT_EQ(parse_rule(rule_name(rule)), rule);
}

// The all-valid check runs two values per comparison: every one of the 16 corner values and 6
// coordinates must still be checked on its own (each bad value in each position is rejected,
// with its name in the message), and ±0 are valid.
TEST(Rules, ValidationChecksEveryCornerAndCoordinate) {
  CellValues good;
  good.sigma.fill(0.5);
  good.emission.fill(0.25);
  const Eigen::Vector3d a(0.1, 0.2, 0.3), b(0.9, 0.8, 0.7);
  const double bad_values[] = {std::nan(""), std::numeric_limits<double>::infinity(),
                               -std::numeric_limits<double>::infinity(), -1e-300, -5e-324};
  for (double v : bad_values) {
    for (int field = 0; field < 2; ++field)
      for (int i = 0; i < 8; ++i) {
        CellValues bad = good;
        (field ? bad.emission : bad.sigma)[i] = v;
        const std::string name = std::string(field ? "emission[" : "sigma[") + std::to_string(i);
        try {
          integrate_chord(bad, a, b, Rule::automatic, 1e-3);
          ADD_FAILURE() << name << "] = " << v << " accepted";
        } catch (const InputError& e) {
          EXPECT_NE(std::string(e.what()).find(name), std::string::npos) << e.what();
        }
      }
    for (int end = 0; end < 2; ++end)
      for (int k = 0; k < 3; ++k) {
        Eigen::Vector3d from = a, to = b;
        (end ? to : from)[k] = v;
        EXPECT_THROW(integrate_chord(good, from, to, Rule::automatic, 1e-3), InputError)
            << (end ? "to" : "from") << "[" << k << "] = " << v;
      }
  }
  for (int end = 0; end < 2; ++end)
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d from = a, to = b;
      (end ? to : from)[k] = std::nextafter(1.0, 2.0);
      EXPECT_THROW(integrate_chord(good, from, to, Rule::automatic, 1e-3), InputError);
    }
  CellValues zeros = good;
  zeros.sigma[2] = -0.0;
  zeros.emission[7] = -0.0;
  const Eigen::Vector3d corner0(-0.0, 0.0, 1.0), corner1(1.0, -0.0, 0.0);
  const SegmentResult r = integrate_chord(zeros, corner0, corner1, Rule::automatic, 1e-3);
  EXPECT_TRUE(r.met);
  EXPECT_THROW(integrate_chord(good, a, b, Rule::automatic, std::nan("")), InputError);
  EXPECT_THROW(integrate_chord(good, a, b, Rule::automatic, -0x1p-1074), InputError);
}

// integrate_segment takes the world length as given (the ray caster's cell spacing).
TEST(Rules, WorldLengthScalesTheCell) {
  test::ReferenceCell c;
  c.sigma = {0.8, 0.1, 0.5, 0.9, 0.3, 0.6, 0.2, 0.4};
  c.emission = {0.1, 0.7, 0.3, 0.8, 0.9, 0.2, 0.5, 0.6};
  c.from = {0.0, 0.5, 0.5};
  c.to = {1.0, 0.5, 0.5};
  for (double world : {0.25, 3.0, 40.0}) {
    const test::ReferenceValue ref = test::reference_integral(c, Quad(world));
    for (Rule rule : kAllRules) {
      const double tol = rule == Rule::pcb ? 1e-3 : 1e-7;  // pcb is first order
      const SegmentResult r =
          integrate_segment(cell_of(c), vec(c.from), vec(c.to), world, rule, tol);
      EXPECT_TRUE(contains(r.intensity, ref.intensity, std::string(rule_name(rule)).c_str()));
      EXPECT_TRUE(contains(r.transparency, ref.transparency, std::string(rule_name(rule)).c_str()));
      EXPECT_TRUE(r.met);
    }
  }
}

// ---- many seeded random cells and chords against our own quad reference ----

constexpr std::uint64_t kRandomSeed = 4102;

test::ReferenceCell random_cell(std::mt19937_64& rng, double sigma_scale) {
  std::uniform_real_distribution<double> d(0, 1);
  test::ReferenceCell c;
  for (double& v : c.sigma) v = sigma_scale * d(rng) * (rng() % 7 == 0 ? 0.0 : 1.0);
  for (double& v : c.emission) v = d(rng) * (rng() % 9 == 0 ? 0.0 : 1.0);
  // Random chord between points on two different faces (the thesis's test), or interior points.
  auto on_face = [&](int face) {
    std::array<double, 3> p{d(rng), d(rng), d(rng)};
    p[face / 2] = face % 2;
    return p;
  };
  const int f0 = int(rng() % 6);
  int f1 = int(rng() % 6);
  if (f1 == f0) f1 = (f0 + 1) % 6;
  c.from = rng() % 4 == 0 ? std::array<double, 3>{d(rng), d(rng), d(rng)} : on_face(f0);
  c.to = on_face(f1);
  return c;
}

TEST(Rules, RandomCellsAgainstQuadReference) {
  std::mt19937_64 rng(kRandomSeed);
  int failures = 0;
  for (int i = 0; i < 160 && failures < 5; ++i) {
    // Mostly the thesis's cells (σ ≤ 1), some dense (40) and very dense (800) ones.
    const double scale = i % 4 == 0 ? 40.0 : (i % 8 == 1 ? 800.0 : 1.0);
    const test::ReferenceCell c = random_cell(rng, scale);
    const test::ReferenceValue ref = test::reference_integral(c);
    for (Rule rule : kAllRules) {
      for (int bits : {5, 17, 33, 45}) {
        if (rule == Rule::pcb && bits > 5) continue;
        if (rule == Rule::trapezoid && bits > 17) continue;
        const double tol = std::ldexp(1.0, -bits);
        const SegmentResult r = run(c, rule, tol);
        const bool ok = contains(r.intensity, ref.intensity, "I") &&
                        contains(r.transparency, ref.transparency, "T") &&
                        (!r.met || r.intensity.width() <= tol);
        if (!ok) {
          ++failures;
          ADD_FAILURE()
              << "random cell " << i << " (seed " << kRandomSeed << ", sigma scale " << scale
              << ") rule " << rule_name(rule) << " tol 2^-" << bits << ": I [" << r.intensity.lower
              << ", " << r.intensity.upper << "] ref " << quad_to_string(ref.intensity)
              << "; replay: render_tests --gtest_filter=Rules.RandomCellsAgainstQuadReference";
        }
        if (bits <= 33 && rule != Rule::pcb) {
          EXPECT_TRUE(r.met) << "random cell " << i << " " << rule_name(rule);
        }
      }
    }
  }
}

// The low-precision path the benchmark measures (one piece, plain-double series, the cheap
// upward roundings) on many more cells than above: the thesis's cells (σ, ε ≤ 1), chords between
// faces, inside a face, along an edge and interior, plus σ = 0, dense and bright cells.
TEST(Rules, LowPrecisionAutoEnclosesManyRandomChords) {
  constexpr std::uint64_t kSeed = kRandomSeed + 11;
  std::mt19937_64 rng(kSeed);
  int failures = 0;
  for (int i = 0; i < 1500 && failures < 5; ++i) {
    test::ReferenceCell c = random_cell(rng, i % 10 == 7 ? 0.0 : (i % 10 == 8 ? 6.0 : 1.0));
    if (i % 10 == 9)
      for (double& v : c.emission) v *= 1e6;
    if (i % 7 == 1) c.from[2] = c.to[2] = 1.0;                        // in the face z = 1
    if (i % 7 == 2) c.from[0] = c.to[0] = c.from[1] = c.to[1] = 0.0;  // along an edge
    const test::ReferenceValue ref = test::reference_integral(c);
    const double scale = i % 10 == 9 ? 1e6 : 1.0;
    for (int bits : {4, 8, 12}) {
      const double tol = std::ldexp(scale, -bits);
      const SegmentResult r = run(c, Rule::automatic, tol);
      const bool ok = contains(r.intensity, ref.intensity, "I") &&
                      contains(r.transparency, ref.transparency, "T") && r.met &&
                      r.intensity.width() <= tol;
      if (!ok) {
        ++failures;
        ADD_FAILURE() << "cell " << i << " (seed " << kSeed << ") tol " << tol << ": I ["
                      << r.intensity.lower << ", " << r.intensity.upper << "] ref "
                      << quad_to_string(ref.intensity) << " met " << r.met
                      << "; replay: render_tests "
                         "--gtest_filter=Rules.LowPrecisionAutoEnclosesManyRandomChords";
      }
    }
  }
}

// A field known only as a cubic plus a bounded remainder (how recon/ hands over a Taylor model of
// a cylindrical cell): exact(s) = nominal(s) + α·sin(ωs + ϕ), |α·sin| ≤ α. Every rule's bounds
// must contain the integral of the exact field, computed independently in quad precision (τ in
// closed form: the Bernstein mean of the cubic part plus the sine's antiderivative).
TEST(Rules, AbsoluteErrorOfAnApproximatedFieldIsEnclosed) {
  std::mt19937_64 rng(kRandomSeed + 7);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  static const test::GaussLegendre gl(24);
  int failures = 0;
  for (int i = 0; i < 120 && failures < 5; ++i) {
    const double sigma_scale = i % 3 == 0 ? 20.0 : 2.0;
    const double alpha_s = (i % 4 == 0 ? 0.0 : 0.05) * sigma_scale * unit(rng);
    const double alpha_e = (i % 5 == 0 ? 0.0 : 0.1) * unit(rng);
    const double ws = 1 + 20 * unit(rng), ps = 6 * unit(rng);
    const double we = 1 + 20 * unit(rng), pe = 6 * unit(rng);
    SegmentPolynomials seg;
    for (int k = 0; k < 4; ++k) {
      // Bernstein coefficients ≥ α keep the exact field ≥ 0, as fields are.
      seg.absorption[k] = alpha_s + sigma_scale * unit(rng);
      seg.emission[k] = alpha_e + unit(rng);
    }
    seg.absorption_absolute_error = std::max(alpha_s, SegmentPolynomials::kAbsoluteError);
    seg.emission_absolute_error = std::max(alpha_e, SegmentPolynomials::kAbsoluteError);
    auto bern = [](const std::array<double, 4>& b, Quad s) {
      const Quad t = 1 - s;
      return b[0] * t * t * t + 3 * b[1] * s * t * t + 3 * b[2] * s * s * t + b[3] * s * s * s;
    };
    auto depth = [&](Quad s) {  // ∫_0^s σ: Bernstein antiderivative + sine part
      const auto& b = seg.absorption;
      const Quad t = 1 - s;
      const Quad c1 = Quad(b[0]) / 4, c2 = c1 + Quad(b[1]) / 4, c3 = c2 + Quad(b[2]) / 4,
                 c4 = c3 + Quad(b[3]) / 4;
      const Quad poly = 4 * c1 * s * t * t * t + 6 * c2 * s * s * t * t + 4 * c3 * s * s * s * t +
                        c4 * s * s * s * s;
      return poly + Quad(alpha_s) * (cosq(Quad(ps)) - cosq(Quad(ws) * s + Quad(ps))) / Quad(ws);
    };
    Quad intensity = 0;
    const int panels = 64;
    for (int p = 0; p < panels; ++p)
      for (std::size_t g = 0; g < gl.nodes.size(); ++g) {
        const Quad s = (p + gl.nodes[g]) / panels;
        const Quad e = bern(seg.emission, s) + Quad(alpha_e) * sinq(Quad(we) * s + Quad(pe));
        intensity += gl.weights[g] / panels * e * expq(-depth(s));
      }
    const Quad transparency = expq(-depth(1));
    for (Rule rule : kAllRules) {
      for (int bits : {4, 12, 30}) {
        if (rule == Rule::pcb && bits > 12) continue;
        const double tol = std::ldexp(1.0, -bits);
        const SegmentResult r = integrate_polynomials(seg, rule, tol);
        const bool ok =
            contains(r.intensity, intensity, "I") && contains(r.transparency, transparency, "T");
        if (!ok) {
          ++failures;
          ADD_FAILURE() << "case " << i << " (seed " << kRandomSeed + 7 << ") rule "
                        << rule_name(rule) << " tol 2^-" << bits << " alpha " << alpha_s << ", "
                        << alpha_e
                        << "; replay: render_tests "
                           "--gtest_filter=Rules.AbsoluteErrorOfAnApproximatedFieldIsEnclosed";
        }
        // The remainder alone makes the interval at least ~α_ε wide; a tolerance well above the
        // remainders must still be met.
        if (rule != Rule::pcb && tol > 8 * (alpha_e + sigma_scale * alpha_s + 0.01)) {
          EXPECT_TRUE(r.met) << "case " << i << " " << rule_name(rule) << " tol " << tol;
        }
      }
    }
  }
}

// ---- the plain-double power series and its a-priori rounding bound ----

// ∫_0^1 q(u) e^{-τ(u)} du for exact double monomial coefficients, τ = ∫σ, in quad precision:
// composite 24-point Gauss–Legendre on panels across which τ changes by ≤ 1/2 (τ in closed
// form from the coefficients).
Quad series_reference(const std::array<double, 4>& sigma, const std::array<double, 4>& q) {
  static const test::GaussLegendre gl(24);
  auto tau = [&](Quad u) {
    return u * (Quad(sigma[0]) +
                u * (Quad(sigma[1]) / 2 + u * (Quad(sigma[2]) / 3 + u * Quad(sigma[3]) / 4)));
  };
  auto poly = [&](Quad u) {
    return Quad(q[0]) + u * (Quad(q[1]) + u * (Quad(q[2]) + u * Quad(q[3])));
  };
  Quad spread = 0;
  for (double s : sigma) spread += fabsq(Quad(s));
  const int panels = std::max(4, int(4 * double(spread)) + 1);
  Quad sum = 0;
  for (int p = 0; p < panels; ++p)
    for (std::size_t g = 0; g < gl.nodes.size(); ++g) {
      const Quad u = (p + gl.nodes[g]) / panels;
      sum += gl.weights[g] / panels * poly(u) * expq(-tau(u));
    }
  return sum;
}

// Random pieces as the power rule builds them (σ ≥ 0 Bernstein → monomial; the conversion's
// doubles are the exact input here), from thin to the depth cap 40 of Σ|σ_j|/(j+1), bright,
// tiny and denormal emission, zero fields; every budget from loose to 0 (which leaves only the
// rounding bound between value and reference).
TEST(Series, DoublePowerSeriesEnclosesTheQuadReference) {
  constexpr std::uint64_t kSeed = 77;
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int failures = 0;
  for (int i = 0; i < 400 && failures < 5; ++i) {
    const double sigma_scale = std::array<double, 6>{0.0, 1e-3, 0.5, 2.0, 4.0, 9.0}[i % 6];
    const double q_scale = std::array<double, 5>{1.0, 1e6, 1e-12, 1e-310, 3.0}[i % 5];
    std::array<double, 4> bs, bq;
    for (int k = 0; k < 4; ++k) {
      bs[k] = sigma_scale * unit(rng) * (rng() % 5 == 0 ? 0.0 : 1.0);
      bq[k] = q_scale * unit(rng) * (rng() % 6 == 0 ? 0.0 : 1.0);
    }
    auto monomial = [](const std::array<double, 4>& b) {
      return std::array<double, 4>{b[0], 3 * (b[1] - b[0]), 3 * ((b[2] - 2 * b[1]) + b[0]),
                                   ((b[3] - 3 * b[2]) + 3 * b[1]) - b[0]};
    };
    const auto sigma = monomial(bs), q = monomial(bq);
    // The computed σ may dip below 0 by rounding: a0 = 1 + 1e-12 bounds e^{-τ} (checked).
    const double a0 = 1 + 1e-12;
    const Quad exact = series_reference(sigma, q);
    for (double budget : {0x1p-6, 0x1p-20, 0x1p-40, 1e-300, 0.0}) {
      const double scaled = budget * std::max(q_scale, 1e-300);
      const SeriesEnclosure s = power_series_double(sigma, q, a0, scaled);
      if (!std::isfinite(s.rounding)) {
        // Refused (the majorant's depth is beyond the underflow allowance): only thick pieces,
        // which the rules never build (their pieces have depth ≤ 2).
        EXPECT_GE(sigma_scale, 4.0) << "case " << i;
        continue;
      }
      const Quad error = fabsq(Quad(s.value) - exact);
      const bool ok =
          error <= Quad(s.rounding) + Quad(s.remainder) && s.radius() >= s.rounding + s.remainder;
      if (!ok) {
        ++failures;
        ADD_FAILURE() << "case " << i << " (seed " << kSeed << ") budget " << scaled << ": value "
                      << s.value << " rounding " << s.rounding << " remainder " << s.remainder
                      << " terms " << s.terms << ", error " << quad_to_string(error)
                      << "; replay: render_tests "
                         "--gtest_filter=Series.DoublePowerSeriesEnclosesTheQuadReference";
      }
      // The bound is useful for pieces as thin as the rules cut them (depth ≤ 2): within 2^-34
      // of the emission scale (measured up to 2^-36.7 here: the sup bounds of the majorant
      // are loose, which is why the rules fall back to balls at tight tolerances).
      if (sigma_scale <= 2.0) {
        EXPECT_LE(s.rounding, 0x1p-34 * 4 * q_scale + 1e-280) << "case " << i;
      }
      // Reachable (met) for thin pieces (the remainder's majorant from sup bounds of all σ
      // derivatives converges slowly for wiggly depth-2 pieces, in the ball rule as well).
      if (budget == 0x1p-20 && q_scale >= 1e-12 && sigma_scale <= 0.5) {
        EXPECT_LE(s.radius(), scaled) << "case " << i;  // reachable: met
      }
    }
  }
}

TEST(Series, DoublePowerSeriesRefusesWhatItsUnderflowAllowanceDoesNotCover) {
  const SeriesEnclosure s = power_series_double({90.0, 0, 0, 0}, {1, 0, 0, 0}, 1.0, 1e-6);
  EXPECT_TRUE(std::isinf(s.rounding));
  EXPECT_TRUE(std::isinf(s.radius()));
}

// The power rule (plain double, falling back to balls per piece) and the all-ball power rule on
// hard cells: σ = 0, σL up to 1e4, ε up to 1e6, segments down to 1e-12, denormal corners, against
// the independent quad reference, at tolerances from loose to below the rounding floor.
TEST(Rules, PowerDoubleAndBallPathsEncloseHardCells) {
  constexpr std::uint64_t kSeed = 4111;
  std::mt19937_64 rng(kSeed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  int failures = 0;
  for (int i = 0; i < 120 && failures < 5; ++i) {
    test::ReferenceCell c = random_cell(rng, 1.0);
    const double sigma_scale = std::array<double, 6>{0.0, 1.0,   30.0, 1e4 / std::sqrt(3.0),
                                                     1.0, 3e-320}[i % 6];  // 3e-320: denormal
    const double emission_scale = std::array<double, 4>{1.0, 1e6, 1.0, 1e-310}[i % 4];
    for (double& v : c.sigma) v *= sigma_scale;
    for (double& v : c.emission) v *= emission_scale;
    if (i % 5 == 2) {  // a segment of 1e-12 (or 1e-9) inside the cell
      const double len = i % 2 ? 1e-12 : 1e-9;
      for (int k = 0; k < 3; ++k) c.from[k] = 0.25 + 0.5 * unit(rng);
      c.to = {c.from[0] + len, c.from[1] - len / 3, c.from[2] + len / 2};
    }
    const test::ReferenceValue ref = test::reference_integral(c);
    const SegmentPolynomials seg = restrict_to_segment(cell_of(c), vec(c.from), vec(c.to),
                                                       euclidean_length(vec(c.from), vec(c.to)));
    for (int bits : {4, 12, 24, 36, 40, 44, 48, 60}) {
      const double tol = std::ldexp(1.0, -bits) * std::max(1.0, emission_scale);
      for (const bool balls : {false, true}) {
        const SegmentResult r = balls ? integrate_power_balls(seg, tol) : integrate_power(seg, tol);
        const bool ok = contains(r.intensity, ref.intensity, "I") &&
                        contains(r.transparency, ref.transparency, "T") &&
                        (!r.met || r.intensity.width() <= tol);
        if (!ok) {
          ++failures;
          ADD_FAILURE() << "cell " << i << " (seed " << kSeed << ", sigma x" << sigma_scale
                        << ", emission x" << emission_scale << ") " << (balls ? "balls" : "double")
                        << " tol " << tol << ": I [" << r.intensity.lower << ", "
                        << r.intensity.upper << "] ref " << quad_to_string(ref.intensity)
                        << "; replay: render_tests "
                           "--gtest_filter=Rules.PowerDoubleAndBallPathsEncloseHardCells";
        }
        if (bits <= 36 && !balls) {
          EXPECT_TRUE(r.met) << "cell " << i << " tol " << tol << " width " << r.intensity.width();
        }
      }
    }
  }
}

// σ = 0 exactly has the closed form ∫ε (the Bernstein mean): exact up to the coefficients'
// rounding (24u relative: 2.7e-15 wide here), so 2^-47 of a unit value is met.
TEST(Rules, TransparentCellIsClosedForm) {
  test::ReferenceCell c;
  c.emission = {0.1, 0.9, 0.4, 0.3, 0.8, 0.05, 0.6, 0.7};
  c.from = {0.0, 0.2, 0.3};
  c.to = {1.0, 0.7, 0.9};
  const test::ReferenceValue ref = test::reference_integral(c);
  const SegmentResult r = run(c, Rule::power, 0x1p-47);
  EXPECT_TRUE(contains(r.intensity, ref.intensity, "I"));
  EXPECT_EQ(r.transparency.lower, 1.0);
  EXPECT_TRUE(r.met) << r.intensity.width();
  EXPECT_EQ(r.evaluations, 0);
}

}  // namespace
}  // namespace echo4d::render
