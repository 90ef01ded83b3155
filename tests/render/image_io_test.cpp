// Images: EXR written by render/image_io and read back with OpenEXR directly; PNG scaling read
// back with OpenCV; outward rounding of bounds to float; atomic writes.
#include "render/image_io.h"

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <random>

#include "render/util/error.h"

namespace echo4d::render {
namespace {
namespace fs = std::filesystem;

fs::path temp_dir() {
  static int counter = 0;
  const fs::path p = fs::temp_directory_path() / ("echo4d_image_io_" + std::to_string(::getpid()) +
                                                  "_" + std::to_string(counter++));
  fs::create_directories(p);
  return p;
}

Image test_image() {
  Image image(7, 5);
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(0, 2);
  for (const char* name : {"estimate", "lower", "upper", "error"})
    for (float& v : image.add_layer(name)) v = u(rng);
  return image;
}

TEST(ImageIo, ExrReadBackWithOpenExrHasEveryLayerAndValue) {
  const fs::path dir = temp_dir();
  const Image image = test_image();
  write_exr(dir / "a.exr", image);
  Imf::InputFile file((dir / "a.exr").c_str());
  const Imath::Box2i w = file.header().dataWindow();
  ASSERT_EQ(w.max.x - w.min.x + 1, 7);
  ASSERT_EQ(w.max.y - w.min.y + 1, 5);
  int channels = 0;
  for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it) {
    EXPECT_EQ(it.channel().type, Imf::FLOAT) << it.name();
    ++channels;
  }
  EXPECT_EQ(channels, 4);
  Imf::FrameBuffer frame;
  std::vector<std::vector<float>> data(4, std::vector<float>(35));
  const char* names[] = {"estimate", "lower", "upper", "error"};
  for (int c = 0; c < 4; ++c)
    frame.insert(names[c], Imf::Slice(Imf::FLOAT, reinterpret_cast<char*>(data[c].data()),
                                      sizeof(float), 7 * sizeof(float)));
  file.setFrameBuffer(frame);
  file.readPixels(w.min.y, w.max.y);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(data[c], image.layer(names[c])) << names[c];
  // And through our own reader.
  const Image back = read_exr(dir / "a.exr");
  for (int c = 0; c < 4; ++c) EXPECT_EQ(back.layer(names[c]), image.layer(names[c]));
  fs::remove_all(dir);
}

TEST(ImageIo, PngIsTheEstimateScaledToTheBrightestPixelOrAGivenScale) {
  const fs::path dir = temp_dir();
  Image image(4, 2);
  auto& e = image.add_layer("estimate");
  e = {0.0f, 0.5f, 1.0f, 2.0f, 0.25f, -1.0f, NAN, 1.999f};
  write_png(dir / "a.png", image);
  cv::Mat m = cv::imread((dir / "a.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(m.type(), CV_8UC1);
  ASSERT_EQ(m.cols, 4);
  ASSERT_EQ(m.rows, 2);
  const int expected[8] = {0, 64, 128, 255, 32, 0, 0, 255};  // round(255·v/2), clamped, NaN → 0
  for (int n = 0; n < 8; ++n) EXPECT_EQ(m.at<unsigned char>(n / 4, n % 4), expected[n]) << n;
  // A fixed scale: 1.0 maps to 255, brighter pixels clip.
  write_png(dir / "b.png", image, "estimate", 1.0);
  m = cv::imread((dir / "b.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(m.at<unsigned char>(0, 1), 128);
  EXPECT_EQ(m.at<unsigned char>(0, 3), 255);
  // A black image stays black (no division by zero).
  Image black(3, 3);
  black.add_layer("estimate");
  write_image(dir / "c.png", black);
  m = cv::imread((dir / "c.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(cv::countNonZero(m), 0);
  fs::remove_all(dir);
}

TEST(ImageIo, WritesAtomicallyAndRejectsUnknownTypes) {
  const fs::path dir = temp_dir();
  const Image image = test_image();
  EXPECT_THROW(write_image(dir / "a.tiff", image), InputError);
  EXPECT_THROW(write_image(dir / "missing_dir" / "a.exr", image), InputError);
  EXPECT_THROW(write_image(dir / "missing_dir" / "a.png", image), InputError);
  write_image(dir / "ok.exr", image);
  int files = 0;
  for ([[maybe_unused]] const auto& f : fs::directory_iterator(dir)) ++files;
  EXPECT_EQ(files, 1);  // no temporaries left behind
  EXPECT_THROW(read_exr(dir / "nothing.exr"), InputError);
  fs::remove_all(dir);
}

TEST(ImageIo, BoundsRoundOutwardToFloat) {
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-10, 10);
  for (int n = 0; n < 100000; ++n) {
    const double v = u(rng) * std::pow(10.0, static_cast<int>(u(rng)) * 3);
    EXPECT_LE(static_cast<double>(float_down(v)), v);
    EXPECT_GE(static_cast<double>(float_up(v)), v);
    // Tight: within one float step.
    EXPECT_LE(std::nextafter(float_down(v), INFINITY), float_up(v));
    if (HasFailure()) {
      ADD_FAILURE() << "seed 8, case " << n << ", v = " << v;
      return;
    }
  }
  EXPECT_EQ(float_down(0.1f), 0.1f);  // exactly representable values stay
  EXPECT_EQ(float_up(1e300), INFINITY);
  EXPECT_EQ(float_down(1e300), std::numeric_limits<float>::max());
}

}  // namespace
}  // namespace echo4d::render
