// The cut-away flags --crop and --clip (issue 16) on `echo4d ray`, `render` and `compare` through
// the real binary: certified bounds containing the closed form over the kept length on a constant
// volume, an empty kept region exactly I = 0, T = 1, an image written with a cut-away, and every
// bad value refused with exit status 2 and a message naming the flag.
#include <gtest/gtest.h>

#include <QJsonObject>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "recon/grid/rect_volume.h"
#include "tests/app/cli_harness.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::testing {
namespace {

// Constant σ = 0.5, ε = 2; box x in [1, 3.5], y in [2, 6], z in [3, 9]: along a kept length L,
// I = 4·(1 − e^{−L/2}).
fs::path constant_volume(const ScratchDir& dir) {
  const fs::path p = dir / "constant.vti";
  echo4d::grid::write_vti(
      p, echo4d::recon::constant_volume({6, 5, 4}, {1, 2, 3}, {0.5, 1, 2}, 0.5, 2.0));
  return p;
}

// The ray (0, 4, 6) + t·(1, 0, 0) crosses x in [1, 3.5] (L = 2.5 unclipped).
const char* const kRay = " --origin 0,4,6 --direction 1,0,0";

TEST(ClipCli, RayCropAndClipContainTheClosedFormOfTheKeptLength) {
  ScratchDir dir{"clip"};
  const fs::path volume = constant_volume(dir);
  struct Case {
    const char* flags;
    double kept;
  };
  const Case cases[] = {
      {" --crop 1.5,3,0,10,0,10", 1.5},               // x in [1.5, 3]
      {" --clip 1,0,0,2.25", 1.25},                   // x <= 2.25
      {" --clip -2,0,0,-4", 1.5},                     // x >= 2
      {" --crop 0,3,0,10,0,10 --clip -1,0,0,-2", 1},  // x in [2, 3]
      {" --clip 0,1,0,4", 2.5},                       // parallel, y = 4 on the plane: kept whole
      {" --crop 1,3.5,2,6,3,9", 2.5},                 // the bounds themselves
  };
  for (const char* method : {"cp", "aeb", "ftb"}) {
    int count = 0;
    for (const Case& c : cases) {
      // (aeb and ftb share cp's clip code: two cases each keep the suite fast.)
      if (std::string(method) != "cp" && ++count > 2) break;
      const JsonCliRun r = run_echo4d_json(
          "ray --volume " + quoted(volume) + " --method " + method + " --tol 1e-9" + kRay + c.flags,
          dir.path());
      ASSERT_EQ(r.status, 0) << method << c.flags << ": " << r.err;
      ASSERT_EQ(r.objects.size(), 1u) << r.out;
      const QJsonObject& o = r.objects[0];
      const long double exact = 4.0L * -std::expm1(-0.5L * c.kept);
      EXPECT_LE(o["lower"].toDouble(), exact + 1e-15) << method << c.flags;
      EXPECT_GE(o["upper"].toDouble(), exact - 1e-15) << method << c.flags;
      EXPECT_LE(o["upper"].toDouble() - o["lower"].toDouble(), 1e-9) << method << c.flags;
      EXPECT_TRUE(o["met"].toBool()) << method << c.flags;
    }
  }
}

TEST(ClipCli, EmptyKeptRegionIsExactlyNothing) {
  ScratchDir dir{"clip"};
  const fs::path volume = constant_volume(dir);
  for (const char* flags : {" --crop 10,11,0,10,0,10", " --clip 0,1,0,3", " --clip 1,0,0,-5"}) {
    const JsonCliRun r = run_echo4d_json(
        "ray --volume " + quoted(volume) + " --method cp --tol 1e-9" + kRay + flags, dir.path());
    ASSERT_EQ(r.status, 0) << flags << ": " << r.err;
    ASSERT_EQ(r.objects.size(), 1u) << r.out;
    EXPECT_EQ(r.objects[0]["lower"].toDouble(), 0) << flags;
    EXPECT_EQ(r.objects[0]["upper"].toDouble(), 0) << flags;
    EXPECT_EQ(r.objects[0]["transparency"].toDouble(), 1) << flags;
  }
}

TEST(ClipCli, RenderWritesAClippedImage) {
  ScratchDir dir{"clip"};
  const fs::path volume = constant_volume(dir);
  const CliRun r = run_echo4d("render --volume " + quoted(volume) +
                                  " --method cp --tol 1e-6 --size 16x12 --crop 1,2.5,2,6,3,9 "
                                  "--clip 0,0,1,7 --out " +
                                  quoted(dir / "clipped.exr"),
                              dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_TRUE(fs::exists(dir / "clipped.exr"));
}

TEST(ClipCli, BadValuesExitTwoNamingTheFlag) {
  ScratchDir dir{"clip"};
  const fs::path volume = constant_volume(dir);
  struct Case {
    const char* flags;
    const char* fragment;
  };
  const Case cases[] = {
      {" --crop 1,2,3", "--crop needs six"},
      {" --crop 1,2,3,4,5,nan", "--crop"},
      {" --crop 1,2,3,4,5,inf", "--crop"},
      {" --crop 3,1,0,1,0,1", "--crop: xmin 3 is above xmax 1"},
      {" --crop 0,1,0,1,2,1", "--crop: zmin 2 is above zmax 1"},
      {" --clip 1,0,0", "--clip needs four"},
      {" --clip 0,0,0,1", "--clip: the normal nx,ny,nz must not be zero"},
      {" --clip 1,0,0,inf", "--clip"},
      {" --clip 1e300,0,0,1", "--clip"},
  };
  for (const char* command : {"ray", "render"}) {
    int count = 0;
    for (const Case& c : cases) {
      // (One parser for both commands: render gets a few cases.)
      if (std::string(command) == "render" && ++count > 3) break;
      const std::string tail = std::string(command) == "ray"
                                   ? std::string(kRay)
                                   : " --size 8x8 --out " + quoted(dir / "bad.exr");
      const CliRun r = run_echo4d(std::string(command) + " --volume " + quoted(volume) +
                                      " --method cp --tol 1e-6" + tail + c.flags,
                                  dir.path());
      EXPECT_EQ(r.status, 2) << command << c.flags << ": " << r.err;
      EXPECT_NE(r.err.find(c.fragment), std::string::npos) << command << c.flags << ": " << r.err;
      EXPECT_FALSE(fs::exists(dir / "bad.exr")) << command << c.flags;
    }
  }
}

// pc marches the kept range only; on a constant volume its piecewise-constant steps are exact, so
// it meets the closed form of the kept length to rounding.
TEST(ClipCli, PcOnAConstantVolumeMeetsTheClosedFormOfTheKeptLength) {
  ScratchDir dir{"clip-pc"};
  const fs::path volume = constant_volume(dir);
  const JsonCliRun r = run_echo4d_json(
      "ray --volume " + quoted(volume) + " --method pc --step 0.1" + kRay + " --clip 1,0,0,2.25",
      dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_EQ(r.objects.size(), 1u) << r.out;
  EXPECT_NEAR(r.objects[0]["estimate"].toDouble(), 4.0 * -std::expm1(-0.5 * 1.25), 1e-12) << r.out;
}

}  // namespace
}  // namespace echo4d::testing
