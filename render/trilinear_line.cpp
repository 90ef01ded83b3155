#include "render/trilinear_line.h"

#include <algorithm>
#include <cmath>

namespace echo4d::render {

namespace {

// Each box-corner value is a sum of 8 products of a corner value with three weights w or 1-w;
// nested linear interpolation (1-w)a + wb rounds at most 9 times along any term (the 1-w,
// the two products and the sum at each of three levels), all terms non-negative, so
// |computed - exact| <= γ_9 exact <= 10u computed (Higham, Thm 3.1). `up` adds the underflow slack.
constexpr double kTrilinearRelativeError = 10 * ball_detail::kUnitRoundoff;

template <class T>
T lerp_nonnegative(T a, T b, double w) {
  return (1.0 - w) * a + w * b;
}

// Two lanes (σ, ε): restrict_to_segment computes both fields with the same weights in one
// vector operation; each lane rounds exactly like the scalar code.
using Pair = double __attribute__((vector_size(16)));

// Box-corner values by nested linear interpolation, for T = double or Pair (see the bound above).
template <class T>
std::array<T, 8> box_corners(const std::array<T, 8>& c, const Eigen::Vector3d& p0,
                             const Eigen::Vector3d& p1) {
  const double xs[2] = {p0.x(), p1.x()}, ys[2] = {p0.y(), p1.y()}, zs[2] = {p0.z(), p1.z()};
  // Along x: edge (j,k) at both x choices.
  T ex[2][2][2];  // [k][j][a]
  for (int k = 0; k < 2; ++k)
    for (int j = 0; j < 2; ++j)
      for (int a = 0; a < 2; ++a)
        ex[k][j][a] = lerp_nonnegative(c[2 * j + 4 * k], c[1 + 2 * j + 4 * k], xs[a]);
  T ey[2][2][2];  // [k][b][a]
  for (int k = 0; k < 2; ++k)
    for (int b = 0; b < 2; ++b)
      for (int a = 0; a < 2; ++a) ey[k][b][a] = lerp_nonnegative(ex[k][0][a], ex[k][1][a], ys[b]);
  std::array<T, 8> out;
  for (int cz = 0; cz < 2; ++cz)
    for (int b = 0; b < 2; ++b)
      for (int a = 0; a < 2; ++a)
        out[a + 2 * b + 4 * cz] = lerp_nonnegative(ey[0][b][a], ey[1][b][a], zs[cz]);
  return out;
}

}  // namespace

std::array<Ball, 8> box_corner_values(const std::array<double, 8>& c, const Eigen::Vector3d& p0,
                                      const Eigen::Vector3d& p1) {
  const std::array<double, 8> v = box_corners(c, p0, p1);
  std::array<Ball, 8> out;
  for (int i = 0; i < 8; ++i) out[i] = Ball(v[i], ball_detail::up(kTrilinearRelativeError * v[i]));
  return out;
}

namespace {

// Nominal Bernstein coefficients from the box corners (blossom: the k-th coefficient averages
// the box corners with k coordinates taken from p1). Relative error of each, on top of the box
// values' 10u: two sums, a division by 3 and the product with the nominal length (Higham's
// θ-algebra: at most γ_14 in total) plus the length's own relative uncertainty.
template <class T>
std::array<T, 4> bernstein_along_segment(const std::array<T, 8>& box, double length) {
  const T b1 = ((box[1] + box[2]) + box[4]) / 3.0;
  const T b2 = ((box[6] + box[5]) + box[3]) / 3.0;
  return {box[0] * length, b1 * length, b2 * length, box[7] * length};
}

double coefficient_relative_error(const Ball& length) {
  constexpr double u = ball_detail::kUnitRoundoff;
  const double length_relative = length.mid > 0 ? length.rad / length.mid : 0.0;
  return next_up((16 * u + 2 * length_relative) * ball_detail::kRadiusUp);
}

bool all_zero(const std::array<double, 8>& v) {
  return std::all_of(v.begin(), v.end(), [](double x) { return x == 0.0; });
}

}  // namespace

SegmentPolynomials restrict_to_segment(const CellValues& cell, const Eigen::Vector3d& p0,
                                       const Eigen::Vector3d& p1, Ball length) {
  SegmentPolynomials out;
  out.absorption_zero = all_zero(cell.sigma);
  out.emission_zero = all_zero(cell.emission);
  // Both fields at once (a zero field gives exact zero coefficients, as it would alone).
  std::array<Pair, 8> corners;
  for (int i = 0; i < 8; ++i) corners[i] = Pair{cell.sigma[i], cell.emission[i]};
  const std::array<Pair, 4> b = bernstein_along_segment(box_corners(corners, p0, p1), length.mid);
  for (int k = 0; k < 4; ++k) {
    out.absorption[k] = b[k][0];
    out.emission[k] = b[k][1];
  }
  const double g = coefficient_relative_error(length);
  // A zero field (corners ±0) keeps exact +0 coefficients and no error.
  if (out.absorption_zero)
    out.absorption = {};
  else
    out.absorption_relative_error = g;
  if (out.emission_zero)
    out.emission = {};
  else
    out.emission_relative_error = g;
  return out;
}

std::array<Ball, 5> optical_depth_bernstein(const std::array<double, 4>& absorption) {
  std::array<Ball, 5> tau{};
  Ball running(0.0);
  for (int k = 1; k <= 4; ++k) {
    running = running + Ball(absorption[k - 1]);
    tau[k] = running * 0.25;
  }
  return tau;
}

Ball euclidean_length(const Eigen::Vector3d& p0, const Eigen::Vector3d& p1) {
  // Each difference and square rounds once, the two sums twice, sqrt once (correctly rounded):
  // computed = exact·(1 + θ) with |θ| ≤ 3.5u + O(u²) (Higham's θ-algebra; sqrt halves the
  // relative error of its argument). 4u covers it.
  double sum = 0;
  for (int i = 0; i < 3; ++i) {
    const double d = p1[i] - p0[i];
    sum += d * d;
  }
  if (sum == 0.0 && p0 != p1) {  // the squares underflowed: fall back to outward intervals
    Interval s(0.0);
    for (int i = 0; i < 3; ++i) s += square(Interval(p1[i]) - Interval(p0[i]));
    const double hi = next_up(std::sqrt(s.hi()));
    return Ball(0.5 * hi, hi);
  }
  const double length = std::sqrt(sum);
  return Ball(length, ball_detail::up(4 * ball_detail::kUnitRoundoff * length));
}

}  // namespace echo4d::render
