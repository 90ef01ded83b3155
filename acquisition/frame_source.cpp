#include "acquisition/frame_source.h"

#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "render/util/error.h"

namespace echo4d::acquisition {
namespace fs = std::filesystem;

cv::Mat unit_grey(const cv::Mat& decoded) {
  double scale = 0;
  switch (decoded.depth()) {
    case CV_8U:
      scale = 1.0 / 255.0;
      break;
    case CV_16U:
      scale = 1.0 / 65535.0;
      break;
    default:
      throw FrameError("pixel depth is not 8- or 16-bit unsigned (OpenCV depth " +
                       std::to_string(decoded.depth()) + ")");
  }
  cv::Mat grey;
  switch (decoded.channels()) {
    case 1:
      grey = decoded;
      break;
    case 3:
      cv::cvtColor(decoded, grey, cv::COLOR_BGR2GRAY);
      break;
    case 4:
      cv::cvtColor(decoded, grey, cv::COLOR_BGRA2GRAY);
      break;
    default:
      throw FrameError("image has " + std::to_string(decoded.channels()) +
                       " channels (expected grey, RGB or RGBA)");
  }
  cv::Mat unit;
  grey.convertTo(unit, CV_32F, scale);
  return unit;
}

std::vector<std::uint8_t> read_file_bytes(const fs::path& path) {
  if (const std::string problem = not_regular_file_problem(path); !problem.empty())
    throw FrameError("the frame " + problem);
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    std::error_code ec;
    throw FrameError(fs::exists(path, ec) ? "cannot open the file" : "file does not exist");
  }
  in.seekg(0, std::ios::end);
  const auto size = in.tellg();
  if (size < 0) throw FrameError("cannot read the file");
  std::vector<std::uint8_t> bytes(static_cast<std::size_t>(size));
  in.seekg(0);
  in.read(reinterpret_cast<char*>(bytes.data()), size);
  if (!in) throw FrameError("read failed");
  return bytes;
}

cv::Mat decode_still_image(const std::vector<std::uint8_t>& bytes) {
  if (bytes.empty()) throw FrameError("file is empty");
  cv::Mat decoded;
  try {
    decoded = cv::imdecode(bytes, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw FrameError(std::string("cannot decode the image (") + e.what() + ")");
  }
  if (decoded.empty())
    throw FrameError(
        "cannot decode the image (unreadable, truncated or not an image format "
        "OpenCV reads)");
  return unit_grey(decoded);
}

struct VideoFrameReader::Open {
  fs::path path;
  cv::VideoCapture capture;
  int next = 0;  // index of the frame the next read() returns
};

VideoFrameReader::VideoFrameReader() = default;
VideoFrameReader::~VideoFrameReader() = default;

cv::Mat VideoFrameReader::read(const fs::path& path, int index) {
  if (!open_ || open_->path != path) {
    open_.reset();
    auto o = std::make_unique<Open>();
    o->path = path;
    std::error_code ec;
    if (!fs::exists(path, ec)) throw FrameError("video file does not exist");
    if (const std::string problem = not_regular_file_problem(path); !problem.empty())
      throw FrameError("the video " + problem);
    if (!o->capture.open(path.string(), cv::CAP_ANY) || !o->capture.isOpened())
      throw FrameError("cannot open the video (unreadable or no OpenCV backend for its format)");
    open_ = std::move(o);
  }
  Open& o = *open_;
  if (index != o.next) {
    // Seeking is exact for the intra-coded formats frame grabbers write; a failed seek leaves
    // the stream where it was, which the frame count check below reports.
    o.capture.set(cv::CAP_PROP_POS_FRAMES, index);
    o.next = static_cast<int>(o.capture.get(cv::CAP_PROP_POS_FRAMES));
    if (o.next != index) {
      open_.reset();
      throw FrameError("video has no frame " + std::to_string(index));
    }
  }
  cv::Mat decoded;
  if (!o.capture.read(decoded) || decoded.empty()) {
    open_.reset();
    throw FrameError("video has no frame " + std::to_string(index) + " (it ended or is truncated)");
  }
  ++o.next;
  return unit_grey(decoded);
}

}  // namespace echo4d::acquisition
