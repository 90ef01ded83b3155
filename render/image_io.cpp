#include "render/image_io.h"

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>
#include <OpenEXR/ImfOutputFile.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::render {
namespace fs = std::filesystem;

void write_exr(const fs::path& path, const Image& image) {
  write_file_atomically(path, [&](const fs::path& tmp) {
    try {
      Imf::Header header(image.width(), image.height());
      header.compression() = Imf::ZIP_COMPRESSION;
      Imf::FrameBuffer frame;
      for (const std::string& name : image.layer_names()) {
        header.channels().insert(name, Imf::Channel(Imf::FLOAT));
        // OpenEXR's Slice takes a non-const pointer for both directions; it only reads here.
        char* base = reinterpret_cast<char*>(const_cast<float*>(image.layer(name).data()));
        frame.insert(name, Imf::Slice(Imf::FLOAT, base, sizeof(float),
                                      sizeof(float) * static_cast<std::size_t>(image.width())));
      }
      Imf::OutputFile file(tmp.c_str(), header);
      file.setFrameBuffer(frame);
      file.writePixels(image.height());
    } catch (const std::exception& e) {
      throw InputError(path.string() + ": cannot write EXR: " + e.what());
    }
  });
}

Image read_exr(const fs::path& path) {
  try {
    Imf::InputFile file(path.c_str());
    const Imath::Box2i window = file.header().dataWindow();
    const int width = window.max.x - window.min.x + 1;
    const int height = window.max.y - window.min.y + 1;
    Image image(width, height);
    Imf::FrameBuffer frame;
    for (auto it = file.header().channels().begin(); it != file.header().channels().end(); ++it) {
      std::vector<float>& data = image.add_layer(it.name());
      // The slice base is addressed by absolute pixel coordinates of the data window.
      char* base = reinterpret_cast<char*>(data.data()) -
                   (static_cast<std::ptrdiff_t>(window.min.x) +
                    static_cast<std::ptrdiff_t>(window.min.y) * width) *
                       static_cast<std::ptrdiff_t>(sizeof(float));
      frame.insert(it.name(), Imf::Slice(Imf::FLOAT, base, sizeof(float),
                                         sizeof(float) * static_cast<std::size_t>(width)));
    }
    file.setFrameBuffer(frame);
    file.readPixels(window.min.y, window.max.y);
    return image;
  } catch (const InputError&) {
    throw;
  } catch (const std::exception& e) {
    throw InputError(path.string() + ": cannot read EXR: " + e.what());
  }
}

double brightest(const Image& image, const std::string& layer) {
  double best = 0;
  for (float v : image.layer(layer))
    if (std::isfinite(v)) best = std::max(best, static_cast<double>(v));
  return best;
}

std::vector<unsigned char> grey_levels(const Image& image, const std::string& layer,
                                       double scale) {
  const std::vector<float>& data = image.layer(layer);
  std::vector<unsigned char> grey(data.size(), 0);
  if (!(scale > 0 && std::isfinite(scale))) return grey;
  for (std::size_t n = 0; n < data.size(); ++n) {
    const double v = data[n];
    const double level = std::isfinite(v) ? std::round(255.0 * v / scale) : 0.0;
    grey[n] = static_cast<unsigned char>(std::clamp(level, 0.0, 255.0));
  }
  return grey;
}

void write_png(const fs::path& path, const Image& image, const std::string& layer,
               std::optional<double> scale) {
  std::vector<unsigned char> levels =
      grey_levels(image, layer, scale.value_or(brightest(image, layer)));
  const cv::Mat grey(image.height(), image.width(), CV_8UC1, levels.data());
  write_file_atomically(path, [&](const fs::path& tmp) {
    bool ok = false;
    try {
      ok = cv::imwrite(tmp.string(), grey);
    } catch (const cv::Exception& e) {
      throw InputError(path.string() + ": cannot write PNG: " + e.what());
    }
    if (!ok) throw InputError(path.string() + ": cannot write PNG");
  });
}

void write_image(const fs::path& path, const Image& image, std::optional<double> png_scale) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return std::tolower(c); });
  if (ext == ".exr") return write_exr(path, image);
  if (ext == ".png") return write_png(path, image, "estimate", png_scale);
  throw InputError(path.string() + ": unknown image type '" + ext + "' (use .exr or .png)");
}

}  // namespace echo4d::render
