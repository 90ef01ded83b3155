// recon::relative_tolerance: δ = relative × a certified lower bound of some pixel's intensity,
// found from a cheap candidate pass (every other pixel and row, four grid spacings). δ must never
// be looser than relative × the brightest pixel's exact intensity (bounded above by the largest
// upper bound of a tightly certified image), and should not be needlessly tight either.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>

#include "recon/rectilinear/rect_raycast.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::recon {
namespace {

TEST(CpRelativeTolerance, NeverLooserThanAskedAndNotFarTighter) {
  for (const std::array<int, 3>& dims : {std::array<int, 3>{24, 20, 18}, {33, 17, 25}}) {
    const grid::RectVolume volume = ct_phantom(dims);
    for (const double aspect : {1.0, 1.5}) {
      const render::Camera camera = render::Camera::framing(volume.bounds(), aspect);
      const int w = static_cast<int>(24 * aspect), h = 24;  // odd strides at the edges too
      const double relative = 0.01;
      const double delta =
          relative_tolerance(volume, camera, w, h, relative, render::Rule::automatic);
      const render::Image tight = render_cp(volume, camera, w, h, CpOptions{1e-3 * delta});
      const auto& upper = tight.layer("upper");
      const auto& lower = tight.layer("lower");
      const double brightest_upper = *std::max_element(upper.begin(), upper.end());
      const double brightest_lower = *std::max_element(lower.begin(), lower.end());
      const std::string ctx = "dims " + std::to_string(dims[0]) + " aspect " +
                              std::to_string(aspect) +
                              " (replay: --gtest_filter=CpRelativeTolerance.*)";
      EXPECT_GT(delta, 0) << ctx;
      EXPECT_LE(delta, relative * brightest_upper) << ctx;
      // The candidates miss the brightest pixel by at most a neighbour and the coarse pass's
      // error; on this smooth phantom that costs well under a quarter (a looser δ would be a bug
      // above, a much tighter one only wasted work: this bound is about usefulness, not rigour).
      EXPECT_GE(delta, 0.75 * relative * brightest_lower) << ctx;
    }
  }
}

}  // namespace
}  // namespace echo4d::recon
