// `echo4d movie` on a sorted study: the video read back with OpenCV (frame count, size, frames in
// phase order and equal, up to the codec's loss, to the images `echo4d compare` renders), tiled
// layouts, the cut-away in the frames, and bad input that exits 2 and writes nothing.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "render/image_io.h"
#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";
constexpr int kPhases = 8;  // the sample study's

// Every frame of a video, as 8-bit grey (the movie's frames are grey, written as BGR).
std::vector<cv::Mat> read_frames(const fs::path& path) {
  cv::VideoCapture reader(path.string());
  EXPECT_TRUE(reader.isOpened()) << path;
  std::vector<cv::Mat> frames;
  for (cv::Mat bgr; reader.read(bgr);) {
    cv::Mat grey;
    cv::cvtColor(bgr, grey, cv::COLOR_BGR2GRAY);
    frames.push_back(grey);
  }
  return frames;
}

// Mean |a − b| in grey levels.
double mean_difference(const cv::Mat& a, const cv::Mat& b) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  return cv::mean(d)[0];
}

class MovieCli : public ::testing::Test {
 protected:
  void SetUp() override {
    const CliRun r =
        run_echo4d("sort --manifest " + quoted(kSample / "manifest.csv") + " --probe " +
                       quoted(kSample / "probe.json") + " --out " + quoted(dir_ / "study"),
                   dir_.path());
    ASSERT_EQ(r.status, 0) << r.err;
  }
  std::string movie(const std::string& args) const {
    return "movie --study " + quoted(dir_ / "study") + " " + args;
  }
  ScratchDir dir_{"movie"};
};

// One frame per phase in phase order, twice for --loops 2, each the image compare renders for
// that phase with the same method, camera and size, scaled to the cycle's brightest pixel.
//
// The codec is lossy: H.264 and MPEG-4 Part 2 store 4:2:0 YUV in the limited range 16..235, so a
// grey level comes back within about one level before any quantisation, and the encoder's
// quantisation of a 32x32 picture adds more at the heart's edges (measured with H.264 here: a mean
// of 0.5 to 1.6 grey levels per frame). A mean difference below 3 grey levels says the frame is
// that phase's image; since neighbouring phases differ by only 2 to 3 levels on the mean (the
// heart moves little between phases at 32x32), the order is checked separately and more sharply:
// frame k must match phase k better than any other phase.
TEST_F(MovieCli, FramesAreThePhasesInOrderAsCompareRendersThem) {
  const fs::path out = dir_ / "cycle.mp4", cmp = dir_ / "cmp";
  const CliRun r = run_echo4d(
      movie("--methods cylpc --size 32x32 --fps 12 --loops 2 --out " + quoted(out)), dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("16 frames (8 phases x 2 loops) of 32x32 at 12 fps"), std::string::npos)
      << r.out;
  // Which codec this machine's OpenCV wrote is said on stdout (H.264 where FFmpeg has it).
  EXPECT_TRUE(r.out.find("'avc1'") != std::string::npos ||
              r.out.find("'mp4v'") != std::string::npos)
      << r.out;
  std::printf("movie said: %s", r.out.c_str());
  const CliRun c = run_echo4d("compare --study " + quoted(dir_ / "study") +
                                  " --phases all --methods cylpc --reference cylcp:rel-tol=0.05 "
                                  "--size 32x32 --out " +
                                  quoted(cmp),
                              dir_.path());
  ASSERT_EQ(c.status, 0) << c.err;

  // The movie's white: cylpc's brightest pixel over the cycle (no certified method is filmed).
  std::vector<render::Image> images;
  double white = 0;
  for (int k = 0; k < kPhases; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "phase_%02d", k);
    images.push_back(render::read_exr(cmp / name / "cylpc.exr"));
    white = std::max(white, render::brightest(images.back(), "estimate"));
  }
  std::vector<cv::Mat> expected;
  for (const render::Image& image : images) {
    std::vector<unsigned char> grey = render::grey_levels(image, "estimate", white);
    expected.push_back(cv::Mat(32, 32, CV_8UC1, grey.data()).clone());
  }

  const std::vector<cv::Mat> frames = read_frames(out);
  ASSERT_EQ(frames.size(), static_cast<std::size_t>(2 * kPhases));
  for (std::size_t n = 0; n < frames.size(); ++n) {
    ASSERT_EQ(frames[n].cols, 32);
    ASSERT_EQ(frames[n].rows, 32);
    const std::size_t k = n % kPhases;
    const double own = mean_difference(frames[n], expected[k]);
    EXPECT_LT(own, 3.0) << "frame " << n;
    for (std::size_t j = 0; j < expected.size(); ++j) {
      if (j == k) continue;
      EXPECT_LT(own, mean_difference(frames[n], expected[j])) << n << " vs " << j;
    }
  }
}

// Several methods are tiled by the comparison montage (a caption strip above each tile, cells at
// least 190 pixels wide, 4 apart): 1x2 side by side, 2x1 stacked. An .avi is Motion JPEG.
TEST_F(MovieCli, SeveralMethodsAreTiledByTheLayout) {
  const std::string methods = "--methods cylpc,cylcp:rel-tol=0.05 --size 32x32 ";
  const fs::path wide = dir_ / "wide.mp4", tall = dir_ / "tall.avi";
  const CliRun a = run_echo4d(movie(methods + "--layout 1x2 --out " + quoted(wide)), dir_.path());
  ASSERT_EQ(a.status, 0) << a.err;
  const CliRun b = run_echo4d(movie(methods + "--layout 2x1 --out " + quoted(tall)), dir_.path());
  ASSERT_EQ(b.status, 0) << b.err;
  EXPECT_NE(b.out.find("'MJPG') in AVI"), std::string::npos) << b.out;
  // The certified method sets the white of both tiles.
  EXPECT_NE(a.out.find("brightest pixel of cylcp:rel-tol=0.05"), std::string::npos) << a.out;
  const std::vector<cv::Mat> w = read_frames(wide), t = read_frames(tall);
  ASSERT_EQ(w.size(), static_cast<std::size_t>(kPhases));
  ASSERT_EQ(t.size(), static_cast<std::size_t>(kPhases));
  EXPECT_EQ(w[0].cols, 2 * 194);
  EXPECT_EQ(w[0].rows, 32 + 38);
  EXPECT_EQ(t[0].cols, 194);
  EXPECT_EQ(t[0].rows, 2 * (32 + 38));
}

// A cut-away reaches every frame: with the half z > 0 clipped away the frames differ from the
// uncut movie's.
TEST_F(MovieCli, ACutAwayReachesTheFrames) {
  const std::string common = "--methods cylpc --size 32x32 ";
  const fs::path whole = dir_ / "whole.mp4", cut = dir_ / "cut.mp4";
  ASSERT_EQ(run_echo4d(movie(common + "--out " + quoted(whole)), dir_.path()).status, 0);
  const CliRun r = run_echo4d(movie(common + "--clip 0,0,1,0 --out " + quoted(cut)), dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const std::vector<cv::Mat> a = read_frames(whole), b = read_frames(cut);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t n = 0; n < a.size(); ++n)
    EXPECT_GT(mean_difference(a[n], b[n]), 4.0) << "frame " << n;  // beyond the codec's loss
}

// Bad input exits 2 naming the flag or file, before anything is written: no movie, no temporary.
TEST_F(MovieCli, BadInputExitsTwoAndWritesNothing) {
  const std::string out = " --out " + quoted(dir_ / "m.mp4");
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--methods cylpc,cylcp --layout 2x2", "--layout 2x2: 2 methods do not fill it"},
           {"--methods cylpc,cylcp --layout 1x3", "--layout 1x3"},
           {"--methods cylpc --layout 1by1", "--layout 1by1: must look like ROWSxCOLUMNS"},
           {"--methods cylpc --layout 0x1", "rows and columns must be >= 1"},
           {"--methods cylpc --fps 0", "--fps must be in (0, 1000]"},
           {"--methods cylpc --fps -2", "--fps must be in (0, 1000]"},
           {"--methods cylpc --loops 0", "--loops must be in 1..1000"},
           {"--methods cylpc,bogus", "unknown method 'bogus'"},
           {"--methods cylpc --size 31x32", "needs even frame dimensions"},
           {"--methods cylpc --cut-away open-apex --clip 1,0,0,0", "give it or --clip"}}) {
    const CliRun r = run_echo4d(movie("--size 8x8 " + args + out), dir_.path());
    EXPECT_EQ(r.status, 2) << args << ": " << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << args << ": " << r.err;
  }
  const CliRun ext =
      run_echo4d(movie("--methods cylpc --out " + quoted(dir_ / "m.mov")), dir_.path());
  EXPECT_EQ(ext.status, 2);
  EXPECT_NE(ext.err.find("must end in .mp4 or .avi"), std::string::npos) << ext.err;
  const CliRun missing = run_echo4d(
      "movie --study " + quoted(dir_ / "missing") + " --methods cylpc" + out, dir_.path());
  EXPECT_EQ(missing.status, 2);
  EXPECT_NE(missing.err.find("missing"), std::string::npos) << missing.err;
  // Nothing beside the study: no movie and no temporary.
  for (const auto& entry : fs::directory_iterator(dir_.path()))
    EXPECT_EQ(entry.path().filename(), "study") << entry.path();
}

// An existing movie is replaced (as `echo4d render` replaces an image), only once the new one is
// complete; a folder in its place is refused.
TEST_F(MovieCli, AnExistingMovieIsReplacedAndAFolderIsRefused) {
  const fs::path out = dir_ / "m.mp4";
  dir_.file("m.mp4", "not a movie");
  const CliRun r =
      run_echo4d(movie("--methods cylpc --size 16x16 --out " + quoted(out)), dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(read_frames(out).size(), static_cast<std::size_t>(kPhases));
  fs::create_directory(dir_ / "folder.mp4");
  const CliRun f = run_echo4d(
      movie("--methods cylpc --size 16x16 --out " + quoted(dir_ / "folder.mp4")), dir_.path());
  EXPECT_EQ(f.status, 2);
  EXPECT_NE(f.err.find("is a folder"), std::string::npos) << f.err;
}

}  // namespace
}  // namespace echo4d::testing
