// Property tests of the outward-rounded Interval (render/interval.h) and of the midpoint-radius
// Ball (render/ball.h): a million seeded random operand pairs, endpoints picked often, every
// result checked to contain the exact value computed in __float128 (113-bit significand: sums,
// products and quotients of doubles are exact or within 2^-113 relative, far inside the half-ulp
// margin that outward rounding leaves).
#include "render/interval.h"

#include <gtest/gtest.h>
#include <quadmath.h>

#include <cmath>
#include <random>
#include <string>

#include "render/ball.h"

namespace echo4d::render {
namespace {

using Quad = __float128;

constexpr std::uint64_t kSeed = 20240604;

std::string q2s(Quad v) {
  char buf[64];
  quadmath_snprintf(buf, sizeof buf, "%.36Qg", v);
  return buf;
}

// Doubles spread over many binades, with zeros, ±, denormals, powers of two and near-ties.
double random_double(std::mt19937_64& rng, int max_exponent) {
  std::uniform_int_distribution<int> kind(0, 19);
  std::uniform_real_distribution<double> mant(1.0, 2.0);
  std::uniform_int_distribution<int> ex(-max_exponent, max_exponent);
  const double sign = (rng() & 1) ? -1.0 : 1.0;
  switch (kind(rng)) {
    case 0:
      return 0.0;
    case 1:
      return sign * std::ldexp(1.0, ex(rng));  // a power of two
    case 2:
      return sign * std::numeric_limits<double>::denorm_min() * double(rng() % 1000 + 1);
    case 3:
      return sign * (1.0 + std::ldexp(double(rng() % 8), -52));  // near 1
    default:
      return sign * std::ldexp(mant(rng), ex(rng));
  }
}

Interval random_interval(std::mt19937_64& rng, int max_exponent) {
  double a = random_double(rng, max_exponent);
  if (rng() % 5 == 0) return Interval(a);  // a point
  double b = rng() % 3 == 0 ? a + random_double(rng, 4) : random_double(rng, max_exponent);
  if (std::isnan(b) || std::isinf(b)) b = a;
  return Interval(std::min(a, b), std::max(a, b));
}

// A member of the interval: an endpoint half of the time (where rounding bites), else inside.
double member(std::mt19937_64& rng, Interval x) {
  switch (rng() % 4) {
    case 0:
      return x.lo();
    case 1:
      return x.hi();
    default: {
      const double t = std::uniform_real_distribution<double>(0, 1)(rng);
      const double v = x.lo() + t * (x.hi() - x.lo());
      return std::isfinite(v) ? std::clamp(v, x.lo(), x.hi()) : x.lo();
    }
  }
}

::testing::AssertionResult encloses(Interval r, Quad exact, const std::string& what) {
  if (Quad(r.lo()) <= exact && exact <= Quad(r.hi())) return ::testing::AssertionSuccess();
  return ::testing::AssertionFailure()
         << what << ": " << r << " misses " << q2s(exact) << " (seed " << kSeed
         << "; replay: render_tests --gtest_filter=Interval*)";
}

TEST(Interval, ArithmeticContainsExactResultMillionPairs) {
  std::mt19937_64 rng(kSeed);
  long failures = 0;
  for (long i = 0; i < 1'000'000 && failures < 10; ++i) {
    const Interval a = random_interval(rng, 500), b = random_interval(rng, 500);
    const double x = member(rng, a), y = member(rng, b);
    const Quad qx = x, qy = y;
    auto in = [](Interval r, Quad exact) { return Quad(r.lo()) <= exact && exact <= Quad(r.hi()); };
    const char* failed = nullptr;
    if (!in(a + b, qx + qy)) failed = "sum";
    if (!in(a - b, qx - qy)) failed = "difference";
    if (!in(a * b, qx * qy)) failed = "product";
    if (!in(square(a), qx * qx)) failed = "square";
    if (b.lo() <= 0 && b.hi() >= 0) {
      const Interval q = a / b;  // divisor straddles or touches 0: the whole line
      if (q.lo() != -std::numeric_limits<double>::infinity() ||
          q.hi() != std::numeric_limits<double>::infinity())
        failed = "quotient by an interval containing 0";
    } else if (!in(a / b, qx / qy)) {
      failed = "quotient";
    }
    if (failed) {
      ++failures;
      ADD_FAILURE() << failed << " fails for pair " << i << ": a=" << a << " b=" << b << " x=" << x
                    << " y=" << y << " (seed " << kSeed
                    << "; replay: render_tests --gtest_filter=Interval.ArithmeticContains*)";
    }
  }
  EXPECT_EQ(failures, 0);
}

TEST(Interval, ExpContainsExactResult) {
  std::mt19937_64 rng(kSeed + 1);
  std::uniform_real_distribution<double> arg(-745.0, 709.0);
  for (long i = 0; i < 200'000; ++i) {
    double lo = arg(rng), hi = rng() % 4 == 0 ? lo : arg(rng);
    if (rng() % 8 == 0) lo = hi = std::ldexp(arg(rng), -int(rng() % 60));  // tiny arguments
    if (lo > hi) std::swap(lo, hi);
    const Interval x(lo, hi);
    const double v = member(rng, x);
    const Interval e = exp(x);
    ASSERT_TRUE(encloses(e, expq(Quad(v)), "exp of " + x.to_string() + " at " + std::to_string(v)));
    ASSERT_GE(e.lo(), 0.0);
  }
}

// Outward rounding must not be wildly wide: a few ulps, not orders of magnitude.
TEST(Interval, ResultsAreTight) {
  std::mt19937_64 rng(kSeed + 2);
  std::uniform_real_distribution<double> d(0.5, 2.0);
  for (int i = 0; i < 10'000; ++i) {
    const Interval a(d(rng)), b(d(rng));
    for (const Interval r : {a + b, a - b, a * b, a / b, exp(a)}) {
      const double ulp =
          std::nextafter(std::fabs(r.midpoint()), INFINITY) - std::fabs(r.midpoint());
      EXPECT_LE(r.hi() - r.lo(), 4 * ulp + 4 * std::numeric_limits<double>::denorm_min()) << r;
    }
  }
}

// Ball: the same property for the operations the quadrature loops use.
Ball random_ball(std::mt19937_64& rng) {
  const double m = random_double(rng, 60);
  const double r = rng() % 3 == 0 ? 0.0 : std::fabs(m) * std::ldexp(1.0, -int(rng() % 60));
  return Ball(m, r);
}
double ball_member(std::mt19937_64& rng, Ball b) {
  const Interval x(b.mid - b.rad, b.mid + b.rad);  // exact endpoints not needed: inside is enough
  double v = member(rng, x);
  if (Quad(v) < Quad(b.mid) - Quad(b.rad) || Quad(v) > Quad(b.mid) + Quad(b.rad)) v = b.mid;
  return v;
}
::testing::AssertionResult ball_encloses(Ball r, Quad exact, const std::string& what) {
  if (Quad(r.lo()) <= exact && exact <= Quad(r.hi())) return ::testing::AssertionSuccess();
  char buf[128];
  std::snprintf(buf, sizeof buf, "(%.17g ± %.3g)", r.mid, r.rad);
  return ::testing::AssertionFailure()
         << what << ": " << buf << " misses " << q2s(exact) << " (seed " << kSeed << ")";
}

TEST(Ball, ArithmeticContainsExactResult) {
  std::mt19937_64 rng(kSeed + 3);
  for (long i = 0; i < 300'000; ++i) {
    const Ball a = random_ball(rng), b = random_ball(rng), c = random_ball(rng);
    const double x = ball_member(rng, a), y = ball_member(rng, b), z = ball_member(rng, c);
    const double k = random_double(rng, 8);
    const std::string where = std::to_string(i);
    ASSERT_TRUE(ball_encloses(a + b, Quad(x) + Quad(y), (std::string("sum ") + where).c_str()));
    ASSERT_TRUE(ball_encloses(a * b, Quad(x) * Quad(y), (std::string("product ") + where).c_str()));
    ASSERT_TRUE(ball_encloses(a * k, Quad(x) * Quad(k), "scale " + where));
    ASSERT_TRUE(ball_encloses(fused_add_mul(c, a, b), Quad(z) + Quad(x) * Quad(y), "fma " + where));
    if (k != 0) {
      ASSERT_TRUE(ball_encloses(a / k, Quad(x) / Quad(k), "divide " + where));
    }
  }
}

TEST(Ball, ExpAndAccumulatorContainExactResult) {
  std::mt19937_64 rng(kSeed + 4);
  std::uniform_real_distribution<double> arg(-700.0, 700.0);
  for (long i = 0; i < 100'000; ++i) {
    const double m = arg(rng) * std::ldexp(1.0, -int(rng() % 40));
    const Ball b(m, rng() % 2 ? 0.0 : std::fabs(m) * std::ldexp(1.0, -int(rng() % 50)) + 1e-300);
    const double x = ball_member(rng, b);
    ASSERT_TRUE(ball_encloses(exp(b), expq(Quad(x)), "exp case " + std::to_string(i)));
  }
  // Long sums: the compensated accumulator against the exact quad sum of 100,000 terms.
  BallAccumulator acc;
  Quad exact = 0;
  std::uniform_real_distribution<double> term(-1.0, 1.0);
  for (int i = 0; i < 100'000; ++i) {
    const double t = term(rng) * std::ldexp(1.0, int(rng() % 40) - 20);
    acc.add(Ball(t));
    exact += t;
  }
  const Ball s = acc.result();
  EXPECT_TRUE(ball_encloses(s, exact, "accumulated sum"));
  // And it is tight: the radius stays within a few ulps of the sum, far below n·u·|S|.
  EXPECT_LE(s.rad, 1e-12 * std::fabs(s.mid) + 1e-300);
}

}  // namespace
}  // namespace echo4d::render
