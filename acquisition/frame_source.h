// Reading digitized frames with OpenCV: still images (PNG, TIFF, BMP, JPEG; 8- or 16-bit grey, or
// colour converted to luminance) and frames of a video file (AVI, MP4, ... via cv::VideoCapture).
// Every frame becomes a single-channel float image with values in [0, 1] (pixel value divided by
// the largest value of its bit depth), so 8- and 16-bit studies sort to the same scale.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <opencv2/core.hpp>
#include <optional>
#include <string>
#include <vector>

namespace echo4d::acquisition {

// A frame that could not be used; `what()` is the reason (for the QC report).
class FrameError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Converts a decoded image (CV_8U or CV_16U; 1, 3 (BGR) or 4 (BGRA) channels) to CV_32FC1 in
// [0, 1]; colour becomes luminance (OpenCV's BGR2GRAY weights, ITU-R BT.601). Throws FrameError
// for any other depth or channel count.
cv::Mat unit_grey(const cv::Mat& decoded);

// An image's width and height in pixels.
struct ImageSize {
  int columns = 0, rows = 0;
  bool operator==(const ImageSize&) const = default;
};

// The size a still image's header declares, read without decoding it, so a small file declaring
// 30000 x 30000 pixels is refused before anything is allocated. Reads PNG (IHDR), JPEG (the SOF
// segment), BMP, TIFF (the first IFD) and PNM (P1-P6) headers; any other format, or a header that
// is cut short, throws FrameError saying so.
ImageSize still_image_size(const std::vector<std::uint8_t>& bytes);

// Decodes a still image held in memory (the bytes of an image file). Throws FrameError when the
// bytes are not a complete image OpenCV can decode.
cv::Mat decode_still_image(const std::vector<std::uint8_t>& bytes);

// The whole content of a file. Throws FrameError when it cannot be read.
std::vector<std::uint8_t> read_file_bytes(const std::filesystem::path& path);

// Reads frame `index` (0-based) of a video file. Throws FrameError when the video cannot be
// opened or has no such frame. Keeps the last video open, so reading frames of one video in
// increasing order decodes each frame once; one reader per thread.
class VideoFrameReader {
 public:
  VideoFrameReader();
  ~VideoFrameReader();
  VideoFrameReader(const VideoFrameReader&) = delete;
  VideoFrameReader& operator=(const VideoFrameReader&) = delete;

  cv::Mat read(const std::filesystem::path& path, int index);
  // The frame size the video's stream declares, before any frame is decoded.
  ImageSize size(const std::filesystem::path& path);

 private:
  struct Open;
  void open(const std::filesystem::path& path);
  std::unique_ptr<Open> open_;
};

}  // namespace echo4d::acquisition
