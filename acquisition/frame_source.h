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

 private:
  struct Open;
  std::unique_ptr<Open> open_;
};

}  // namespace echo4d::acquisition
