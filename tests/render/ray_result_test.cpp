// Issue 18: no certified answer leaves echo4d with a NaN bound. render::honest (applied to every
// image's pixels and every `echo4d ray` line) turns one into the widest honest bound, unmet.
#include "render/ray_result.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <vector>

#include "render/image_driver.h"

namespace echo4d::render {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

CertifiedRay ray_of(double lower, double estimate, double upper, bool met) {
  CertifiedRay r;
  r.intensity = {lower, estimate, upper};
  r.transparency = {0.25, 0.5, 0.75};
  r.met = met;
  return r;
}

TEST(HonestRay, NaNBoundsBecomeTheWidestHonestOnesAndUnmet) {
  const CertifiedRay nan_upper = honest(ray_of(1, kNaN, kNaN, true));
  EXPECT_FALSE(nan_upper.met);
  EXPECT_EQ(nan_upper.intensity.lower, 1);
  EXPECT_EQ(nan_upper.intensity.upper, kInf);
  EXPECT_EQ(nan_upper.intensity.estimate, 1);
  const CertifiedRay nan_lower = honest(ray_of(kNaN, 2, 3, true));
  EXPECT_FALSE(nan_lower.met);
  EXPECT_EQ(nan_lower.intensity.lower, 0);
  EXPECT_EQ(nan_lower.intensity.upper, 3);
  EXPECT_EQ(nan_lower.intensity.estimate, 2);
  CertifiedRay t = ray_of(1, 2, 3, true);
  t.transparency = {kNaN, kNaN, kNaN};
  const CertifiedRay nan_t = honest(t);
  EXPECT_FALSE(nan_t.met);
  EXPECT_EQ(nan_t.transparency.lower, 0);
  EXPECT_EQ(nan_t.transparency.upper, 1);
  EXPECT_EQ(nan_t.transparency.estimate, 0);
  // An overflowing upper bound stays +inf (nothing known above), unmet.
  const CertifiedRay overflow = honest(ray_of(5, kNaN, kInf, true));
  EXPECT_FALSE(overflow.met);
  EXPECT_EQ(overflow.intensity.upper, kInf);
  EXPECT_EQ(overflow.intensity.estimate, 5);
  // A finite answer is untouched, met or not.
  const CertifiedRay fine = honest(ray_of(1, 2, 3, true));
  EXPECT_TRUE(fine.met);
  EXPECT_EQ(fine.intensity.lower, 1);
  EXPECT_EQ(fine.intensity.estimate, 2);
  EXPECT_EQ(fine.intensity.upper, 3);
}

TEST(HonestRay, CertifiedImagesHaveNoNaNLayersAndCountTheRayUnmet) {
  const std::vector<CertifiedRay> results = {ray_of(1, 2, 3, true), ray_of(kNaN, kNaN, kNaN, true)};
  RenderStats stats;
  const Image image = certified_image(2, 1, results, &stats, false);
  for (const char* layer : {"estimate", "lower", "upper", "error"})
    for (float v : image.layer(layer)) EXPECT_FALSE(std::isnan(v)) << layer;
  EXPECT_EQ(image.layer("lower")[1], 0.0f);
  EXPECT_EQ(image.layer("upper")[1], std::numeric_limits<float>::infinity());
  EXPECT_EQ(stats.unmet_pixels, 1);
}

}  // namespace
}  // namespace echo4d::render
