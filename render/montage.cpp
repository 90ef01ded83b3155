#include "render/montage.h"

#include <algorithm>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "render/image_io.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::render {
namespace fs = std::filesystem;

namespace {

constexpr int kCaptionHeight = 34;
constexpr int kTitleHeight = 30;
constexpr int kGap = 4;

cv::Mat to_grey(const Image& image, const std::string& layer, double scale) {
  const double s = scale > 0 ? scale : brightest(image, layer);
  const std::vector<float>& data = image.layer(layer);
  cv::Mat grey(image.height(), image.width(), CV_8UC1, cv::Scalar(0));
  if (!(s > 0) || !std::isfinite(s)) return grey;
  for (int y = 0; y < image.height(); ++y) {
    auto* row = grey.ptr<unsigned char>(y);
    for (int x = 0; x < image.width(); ++x) {
      const double v = data[image.index(x, y)];
      const double level = std::isfinite(v) ? std::round(255.0 * v / s) : 0.0;
      row[x] = static_cast<unsigned char>(std::clamp(level, 0.0, 255.0));
    }
  }
  return grey;
}

// Long captions (method specs with knobs) shrink to fit `max_width` pixels instead of running
// into the next tile.
void put_caption(cv::Mat& canvas, const std::string& text, cv::Point origin, double size,
                 int max_width) {
  int baseline = 0;
  const int width = cv::getTextSize(text, cv::FONT_HERSHEY_SIMPLEX, size, 1, &baseline).width;
  if (width > max_width && width > 0) size *= static_cast<double>(max_width) / width;
  cv::putText(canvas, text, origin, cv::FONT_HERSHEY_SIMPLEX, size, cv::Scalar(235), 1,
              cv::LINE_AA);
}

}  // namespace

void write_montage(const fs::path& path, const std::vector<MontageTile>& tiles, int columns,
                   const std::string& title) {
  ECHO4D_CHECK_MSG(!tiles.empty() && columns >= 1, "montage needs tiles and columns");
  int cell_w = 0, cell_h = 0;
  for (const MontageTile& t : tiles) {
    ECHO4D_CHECK(t.image != nullptr);
    cell_w = std::max(cell_w, t.image->width());
    cell_h = std::max(cell_h, t.image->height());
  }
  cell_w = std::max(cell_w, 190);  // room for captions above small tiles
  const int cols = std::min<int>(columns, static_cast<int>(tiles.size()));
  const int rows = (static_cast<int>(tiles.size()) + cols - 1) / cols;
  const int title_h = title.empty() ? 0 : kTitleHeight;
  const int tile_h = cell_h + kCaptionHeight;
  cv::Mat canvas(title_h + rows * (tile_h + kGap), cols * (cell_w + kGap), CV_8UC1, cv::Scalar(25));
  if (!title.empty()) put_caption(canvas, title, {6, 21}, 0.55, canvas.cols - 12);
  for (std::size_t n = 0; n < tiles.size(); ++n) {
    const MontageTile& t = tiles[n];
    const int col = static_cast<int>(n) % cols, row = static_cast<int>(n) / cols;
    const int x0 = col * (cell_w + kGap), y0 = title_h + row * (tile_h + kGap);
    put_caption(canvas, t.caption, {x0 + 4, y0 + 14}, 0.42, cell_w - 8);
    if (!t.subcaption.empty())
      put_caption(canvas, t.subcaption, {x0 + 4, y0 + 29}, 0.36, cell_w - 8);
    cv::Mat grey = to_grey(*t.image, t.layer, t.scale);
    const int ox = x0 + (cell_w - grey.cols) / 2,
              oy = y0 + kCaptionHeight + (cell_h - grey.rows) / 2;
    grey.copyTo(canvas(cv::Rect(ox, oy, grey.cols, grey.rows)));
  }
  write_file_atomically(path, [&](const fs::path& tmp) {
    if (!cv::imwrite(tmp.string(), canvas)) throw InputError(path.string() + ": cannot write PNG");
  });
}

Image absolute_difference(const Image& a, const std::string& layer_a, const Image& b,
                          const std::string& layer_b) {
  ECHO4D_CHECK_MSG(a.width() == b.width() && a.height() == b.height(),
                   "difference of images of different sizes");
  Image out(a.width(), a.height());
  std::vector<float>& d = out.add_layer("difference");
  const std::vector<float>& pa = a.layer(layer_a);
  const std::vector<float>& pb = b.layer(layer_b);
  for (std::size_t n = 0; n < d.size(); ++n) d[n] = std::fabs(pa[n] - pb[n]);
  return out;
}

}  // namespace echo4d::render
