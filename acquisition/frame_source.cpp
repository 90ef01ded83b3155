#include "acquisition/frame_source.h"

#include <zlib.h>

#include <cctype>
#include <cstdint>
#include <cstdlib>
#include <fstream>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>
#include <string>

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

namespace {

// Reads integers of a header that may be cut short: every read past the end throws FrameError.
class HeaderBytes {
 public:
  HeaderBytes(const std::vector<std::uint8_t>& bytes, const char* format)
      : b_(bytes), format_(format) {}
  std::uint32_t byte(std::size_t at) const {
    if (at >= b_.size())
      throw FrameError(std::string("the ") + format_ + " header is cut short (" +
                       std::to_string(b_.size()) + " bytes)");
    return b_[at];
  }
  std::uint32_t big16(std::size_t at) const { return byte(at) << 8 | byte(at + 1); }
  std::uint32_t big32(std::size_t at) const { return big16(at) << 16 | big16(at + 2); }
  std::uint32_t little16(std::size_t at) const { return byte(at) | byte(at + 1) << 8; }
  std::uint32_t little32(std::size_t at) const { return little16(at) | little16(at + 2) << 16; }
  std::size_t size() const { return b_.size(); }
  const std::uint8_t* data() const { return b_.data(); }

 private:
  const std::vector<std::uint8_t>& b_;
  const char* format_;
};

ImageSize checked_size(std::int64_t columns, std::int64_t rows, const char* format) {
  if (columns < 1 || rows < 1 || columns > INT32_MAX || rows > INT32_MAX)
    throw FrameError(std::string("the ") + format + " header declares " + std::to_string(columns) +
                     "x" + std::to_string(rows) + " pixels");
  return {static_cast<int>(columns), static_cast<int>(rows)};
}

// Every chunk (length, type, data, CRC) up to IEND must be in the file with a CRC that matches.
// A truncated or damaged PNG is refused here, with where and what, instead of by libpng, whose
// default handler (OpenCV installs no other) prints "libpng error: ..." on stderr before
// echo4d's own message.
void check_png_chunks(const HeaderBytes& h) {
  for (std::size_t at = 8;;) {
    const std::uint64_t length = h.big32(at);
    const std::string type = {static_cast<char>(h.byte(at + 4)), static_cast<char>(h.byte(at + 5)),
                              static_cast<char>(h.byte(at + 6)), static_cast<char>(h.byte(at + 7))};
    const std::uint64_t end = at + 12 + length;  // length, type, data, CRC
    if (end > h.size())
      throw FrameError("the PNG file is cut short in its '" + type + "' chunk at byte " +
                       std::to_string(at) + " (" + std::to_string(h.size()) +
                       " bytes; truncated?)");
    const std::uint32_t crc =
        static_cast<std::uint32_t>(::crc32(0L, h.data() + at + 4, static_cast<uInt>(length + 4)));
    if (crc != h.big32(static_cast<std::size_t>(end - 4)))
      throw FrameError("the PNG file's '" + type + "' chunk at byte " + std::to_string(at) +
                       " fails its CRC (damaged)");
    if (type == "IEND") return;
    at = static_cast<std::size_t>(end);
  }
}

ImageSize png_size(const HeaderBytes& h) {
  // The signature, then the IHDR chunk: length, "IHDR", width, height (big-endian).
  if (h.big32(12) != 0x49484452u) throw FrameError("the PNG file does not start with IHDR");
  return checked_size(h.big32(16), h.big32(20), "PNG");
}

ImageSize jpeg_size(const HeaderBytes& h) {
  for (std::size_t at = 2;;) {
    if (h.byte(at) != 0xFF) throw FrameError("the JPEG header has a damaged segment");
    const std::uint32_t marker = h.byte(at + 1);
    if (marker == 0xFF) {  // fill byte
      ++at;
      continue;
    }
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) {
      at += 2;  // markers without a length
      continue;
    }
    if (marker == 0xDA || marker == 0xD9)
      throw FrameError("the JPEG header has no frame (SOF) segment before its data");
    // SOF0..SOF15 but DHT (C4), JPG (C8) and DAC (CC): length, precision, height, width.
    if (marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC)
      return checked_size(h.big16(at + 7), h.big16(at + 5), "JPEG");
    at += 2 + h.big16(at + 2);
  }
}

ImageSize bmp_size(const HeaderBytes& h) {
  // BITMAPCOREHEADER (12 bytes: 16-bit sizes) or any later info header (32-bit, signed; a
  // negative height means rows stored top-down).
  if (h.little32(14) == 12) return checked_size(h.little16(18), h.little16(20), "BMP");
  const auto width = static_cast<std::int32_t>(h.little32(18));
  const auto height = static_cast<std::int32_t>(h.little32(22));
  return checked_size(width, std::abs(static_cast<std::int64_t>(height)), "BMP");
}

ImageSize tiff_size(const HeaderBytes& h) {
  const bool little = h.byte(0) == 'I';
  const auto u16 = [&](std::size_t at) { return little ? h.little16(at) : h.big16(at); };
  const auto u32 = [&](std::size_t at) { return little ? h.little32(at) : h.big32(at); };
  if (u16(2) != 42) throw FrameError("the TIFF file is a BigTIFF or damaged (echo4d reads TIFF)");
  const std::size_t ifd = u32(4);
  std::int64_t width = -1, height = -1;
  for (std::uint32_t e = 0, n = u16(ifd); e < n; ++e) {
    const std::size_t at = ifd + 2 + 12 * std::size_t{e};
    const std::uint32_t tag = u16(at), type = u16(at + 2);
    if (tag != 256 && tag != 257) continue;
    const std::int64_t value = type == 3 ? u16(at + 8) : u32(at + 8);  // SHORT or LONG
    (tag == 256 ? width : height) = value;
  }
  if (width < 0 || height < 0)
    throw FrameError("the TIFF file's first image has no ImageWidth or ImageLength");
  return checked_size(width, height, "TIFF");
}

ImageSize pnm_size(const HeaderBytes& h) {
  // "P1".."P6", then the width and the height in decimal, with '#' comments and white space.
  std::int64_t numbers[2] = {0, 0};
  std::size_t at = 2;
  for (std::int64_t& n : numbers) {
    for (;;) {
      const std::uint32_t c = h.byte(at);
      if (c == '#')
        while (h.byte(at) != '\n') ++at;
      else if (std::isspace(static_cast<int>(c)))
        ++at;
      else
        break;
    }
    if (!std::isdigit(static_cast<int>(h.byte(at))))
      throw FrameError("the PNM header's size is not a number");
    for (; std::isdigit(static_cast<int>(h.byte(at))) && n <= INT32_MAX; ++at)
      n = n * 10 + (h.byte(at) - '0');
  }
  return checked_size(numbers[0], numbers[1], "PNM");
}

bool starts_with(const std::vector<std::uint8_t>& bytes, std::initializer_list<int> prefix) {
  std::size_t i = 0;
  for (const int b : prefix)
    if (i >= bytes.size() || bytes[i++] != b) return false;
  return true;
}

}  // namespace

ImageSize still_image_size(const std::vector<std::uint8_t>& bytes) {
  if (bytes.empty()) throw FrameError("file is empty");
  if (starts_with(bytes, {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'}))
    return png_size(HeaderBytes(bytes, "PNG"));
  if (starts_with(bytes, {0xFF, 0xD8})) return jpeg_size(HeaderBytes(bytes, "JPEG"));
  if (starts_with(bytes, {'B', 'M'})) return bmp_size(HeaderBytes(bytes, "BMP"));
  if (starts_with(bytes, {'I', 'I'}) || starts_with(bytes, {'M', 'M'}))
    return tiff_size(HeaderBytes(bytes, "TIFF"));
  if (bytes.size() >= 2 && bytes[0] == 'P' && bytes[1] >= '1' && bytes[1] <= '6')
    return pnm_size(HeaderBytes(bytes, "PNM"));
  throw FrameError(
      "not a PNG, JPEG, BMP, TIFF or PNM image (echo4d reads a frame's size from its header "
      "before decoding it, and reads these formats' headers)");
}

cv::Mat decode_still_image(const std::vector<std::uint8_t>& bytes) {
  if (bytes.empty()) throw FrameError("file is empty");
  if (starts_with(bytes, {0x89, 'P', 'N', 'G', '\r', '\n', 0x1A, '\n'}))
    check_png_chunks(HeaderBytes(bytes, "PNG"));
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

void VideoFrameReader::open(const fs::path& path) {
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
}

ImageSize VideoFrameReader::size(const fs::path& path) {
  open(path);
  const double columns = open_->capture.get(cv::CAP_PROP_FRAME_WIDTH);
  const double rows = open_->capture.get(cv::CAP_PROP_FRAME_HEIGHT);
  if (!(columns >= 1 && rows >= 1 && columns <= INT32_MAX && rows <= INT32_MAX))
    throw FrameError("the video does not declare its frame size");
  return {static_cast<int>(columns), static_cast<int>(rows)};
}

cv::Mat VideoFrameReader::read(const fs::path& path, int index) {
  open(path);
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
