// Frame sizes from image headers, without decoding: every format echo4d reads, as OpenCV writes
// it, gives the size OpenCV decodes; a header declaring a huge image gives that size from a few
// bytes; cut-short headers and other formats are refused saying why.
#include <gtest/gtest.h>

#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "acquisition/frame_source.h"
#include "tests/scratch_dir.h"

namespace echo4d::acquisition {
namespace {

std::vector<std::uint8_t> encoded(const std::string& ext, const cv::Mat& image,
                                  const std::vector<int>& params = {}) {
  std::vector<std::uint8_t> bytes;
  EXPECT_TRUE(cv::imencode(ext, image, bytes, params)) << ext;
  return bytes;
}

std::string frame_error(const std::vector<std::uint8_t>& bytes) {
  try {
    still_image_size(bytes);
  } catch (const FrameError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no FrameError";
  return "";
}

void big_endian32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<std::uint8_t>(v >> shift));
}

TEST(FrameHeader, EveryFormatGivesTheSizeOpenCvDecodes) {
  const cv::Mat grey8(23, 37, CV_8U, cv::Scalar(7)), grey16(23, 37, CV_16U, cv::Scalar(700));
  const cv::Mat colour(23, 37, CV_8UC3, cv::Scalar(1, 2, 3)), rgba(23, 37, CV_8UC4);
  for (const auto& [ext, image] : std::vector<std::pair<std::string, cv::Mat>>{{".png", grey8},
                                                                               {".png", grey16},
                                                                               {".png", colour},
                                                                               {".png", rgba},
                                                                               {".jpg", grey8},
                                                                               {".jpg", colour},
                                                                               {".bmp", grey8},
                                                                               {".bmp", colour},
                                                                               {".tif", grey8},
                                                                               {".tif", grey16},
                                                                               {".tif", colour},
                                                                               {".pgm", grey8},
                                                                               {".pgm", grey16},
                                                                               {".ppm", colour}}) {
    SCOPED_TRACE(ext + " of " + std::to_string(image.channels()) + " channel(s)");
    const std::vector<std::uint8_t> bytes = encoded(ext, image);
    const cv::Mat decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
    EXPECT_EQ(still_image_size(bytes), (ImageSize{decoded.cols, decoded.rows}));
    EXPECT_EQ(still_image_size(bytes), (ImageSize{37, 23}));
  }
  // A progressive JPEG (SOF2) and an ASCII PNM with a comment.
  EXPECT_EQ(still_image_size(encoded(".jpg", colour, {cv::IMWRITE_JPEG_PROGRESSIVE, 1})),
            (ImageSize{37, 23}));
  const std::string pnm = "P2\n# a comment\n37 23\n255\n";
  EXPECT_EQ(still_image_size(std::vector<std::uint8_t>(pnm.begin(), pnm.end())),
            (ImageSize{37, 23}));
}

TEST(FrameHeader, AHugeDeclaredSizeIsReadFromAFewBytes) {
  // The PNG signature and an IHDR declaring 30000 x 30000 grey pixels: nothing else.
  std::vector<std::uint8_t> png = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'};
  big_endian32(png, 13);
  for (const char c : std::string("IHDR")) png.push_back(static_cast<std::uint8_t>(c));
  big_endian32(png, 30000);
  big_endian32(png, 30000);
  EXPECT_EQ(still_image_size(png), (ImageSize{30000, 30000}));
}

TEST(FrameHeader, CutShortHeadersAndOtherFormatsAreRefusedSayingWhy) {
  const cv::Mat grey8(23, 37, CV_8U, cv::Scalar(7));
  for (const std::string ext : {".png", ".jpg", ".bmp", ".tif"}) {
    std::vector<std::uint8_t> bytes = encoded(ext, grey8);
    bytes.resize(ext == ".tif" ? 8 : 12);
    EXPECT_NE(frame_error(bytes).find("header is cut short"), std::string::npos) << ext;
  }
  const std::string gif = "GIF89a\x25\x00\x17\x00";
  EXPECT_NE(frame_error(std::vector<std::uint8_t>(gif.begin(), gif.end()))
                .find("not a PNG, JPEG, BMP, TIFF or PNM image"),
            std::string::npos);
  EXPECT_NE(frame_error({}).find("file is empty"), std::string::npos);
  // A JPEG whose data starts before any frame segment.
  EXPECT_NE(frame_error({0xFF, 0xD8, 0xFF, 0xDA, 0, 2}).find("no frame (SOF) segment"),
            std::string::npos);
}

// A truncated or damaged PNG is refused by echo4d's own chunk check, saying where, before libpng
// sees it (libpng's default handler prints on stderr, ahead of echo4d's message).
TEST(FrameHeader, TruncatedAndDamagedPngsAreRefusedBeforeDecoding) {
  cv::Mat ramp(40, 50, CV_8U);
  for (int y = 0; y < ramp.rows; ++y)
    for (int x = 0; x < ramp.cols; ++x)
      ramp.at<std::uint8_t>(y, x) = static_cast<std::uint8_t>(x * 5 + y);
  const std::vector<std::uint8_t> good = encoded(".png", ramp);
  cv::Mat expected;
  ramp.convertTo(expected, CV_32F, 1.0 / 255.0);
  EXPECT_LT(cv::norm(decode_still_image(good), expected, cv::NORM_INF), 1e-6);
  const auto decode_error = [](const std::vector<std::uint8_t>& bytes) {
    try {
      decode_still_image(bytes);
    } catch (const FrameError& e) {
      return std::string(e.what());
    }
    return std::string("decoded");
  };
  for (std::size_t cut : {good.size() - 1, good.size() / 2, std::size_t{60}}) {
    std::vector<std::uint8_t> truncated(good.begin(), good.begin() + static_cast<long>(cut));
    EXPECT_NE(decode_error(truncated).find("the PNG file is cut short in its '"), std::string::npos)
        << cut << ": " << decode_error(truncated);
  }
  std::vector<std::uint8_t> damaged = good;
  damaged[damaged.size() / 2] ^= 0x40;  // inside the IDAT data
  EXPECT_NE(decode_error(damaged).find("'IDAT' chunk at byte 33 fails its CRC"), std::string::npos)
      << decode_error(damaged);
}

}  // namespace
}  // namespace echo4d::acquisition
