// echo4d slice: the PNG shows no data in its own colour and tissue in grey, the EXR carries the
// same samples as float layers with a data mask, and bad planes, phases and outputs exit 2
// writing nothing.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <string>

#include "render/image_io.h"
#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

fs::path sorted_sample(const ScratchDir& dir) {
  const CliRun r =
      run_echo4d("sort --manifest " + quoted(kSample / "manifest.csv") + " --probe " +
                     quoted(kSample / "probe.json") + " --out " + quoted(dir / "study"),
                 dir.path());
  EXPECT_EQ(r.status, 0) << r.err;
  return dir / "study";
}

TEST(SliceCli, PngAndExrShowTheSameSamplesWithNoDataMarked) {
  ScratchDir dir("slice");
  const fs::path study = sorted_sample(dir);
  const std::string base =
      "slice --study " + quoted(study) + " --phase 2 --plane sagittal " + "--size 160x120 --out ";
  ASSERT_EQ(run_echo4d(base + quoted(dir / "s.png"), dir.path()).status, 0);
  ASSERT_EQ(run_echo4d(base + quoted(dir / "s.exr"), dir.path()).status, 0);
  const cv::Mat png = cv::imread((dir / "s.png").string(), cv::IMREAD_COLOR);
  const render::Image exr = render::read_exr(dir / "s.exr");
  ASSERT_EQ(png.cols, 160);
  ASSERT_EQ(png.rows, 120);
  const std::vector<float>& intensity = exr.layer("intensity");
  const std::vector<float>& data = exr.layer("data");
  long no_data = 0, tissue = 0;
  for (int y = 0; y < png.rows; ++y)
    for (int x = 0; x < png.cols; ++x) {
      const cv::Vec3b bgr = png.at<cv::Vec3b>(y, x);
      const std::size_t at = static_cast<std::size_t>(y * png.cols + x);
      if (data[at] == 0) {
        ++no_data;
        EXPECT_EQ(bgr, cv::Vec3b(160, 70, 0)) << x << "," << y;  // the no-data blue
        EXPECT_EQ(intensity[at], 0.0f);
      } else {
        ++tissue;
        const int grey = static_cast<int>(std::lround(255.0 * std::clamp(intensity[at], 0.f, 1.f)));
        EXPECT_EQ(bgr, cv::Vec3b(static_cast<uchar>(grey), static_cast<uchar>(grey),
                                 static_cast<uchar>(grey)))
            << x << "," << y;
      }
    }
  // The fan: the top corners (shallow, far from the axis) are outside every slice's sector.
  EXPECT_EQ(data[0], 0.0f);
  EXPECT_EQ(data[159], 0.0f);
  EXPECT_GT(no_data, 1000);
  EXPECT_GT(tissue, 5000);
}

// The acquired slice is the scan plane through the axis at the grid angle nearest the one asked
// for, with the fan's data on both halves.
TEST(SliceCli, TheAcquiredSliceIsTheScanPlaneThroughTheAxis) {
  ScratchDir dir("slice");
  const fs::path study = sorted_sample(dir);
  const CliRun r = run_echo4d("slice --study " + quoted(study) + " --plane acquired --angle 31 " +
                                  "--size 96x96 --out " + quoted(dir / "a.exr"),
                              dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  // The sample study has 24 angles 7.5 degrees apart: 31 snaps to 30.
  EXPECT_NE(r.out.find("the acquired slice at 30 degrees"), std::string::npos) << r.out;
  const render::Image a = render::read_exr(dir / "a.exr");
  long data = 0;
  for (float d : a.layer("data")) data += d > 0;
  EXPECT_GT(data, 96 * 96 / 4);  // the fan, both halves
}

TEST(SliceCli, BadPlanesPhasesAndOutputsExitTwoAndWriteNothing) {
  ScratchDir dir("slice");
  const fs::path study = sorted_sample(dir);
  const fs::path out = dir / "s.png";
  for (const std::string& options :
       {std::string("--plane oblique"), std::string("--plane 0,0,0,5"),
        std::string("--plane 1,2,3"), std::string("--plane axial --phase 8"),
        std::string("--plane 1,0,0,5 --centre 0,1,0"), std::string("--plane axial --size 0x10")}) {
    const CliRun r = run_echo4d(
        "slice --study " + quoted(study) + " " + options + " --out " + quoted(out), dir.path());
    EXPECT_EQ(r.status, 2) << options << "\n" << r.err;
    EXPECT_FALSE(fs::exists(out)) << options;
  }
  const CliRun r =
      run_echo4d("slice --study " + quoted(study) + " --plane axial --out " + quoted(dir / "s.jpg"),
                 dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("must end in .png or .exr"), std::string::npos) << r.err;
}

}  // namespace
}  // namespace echo4d::testing
