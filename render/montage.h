// Labelled side-by-side montages of image layers (the demo's and `compare`'s overview picture):
// each tile is one layer mapped to 8-bit grey with its own scale, with a caption strip above it.
// Drawing is OpenCV's (putText), written atomically as PNG.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "render/image.h"

namespace echo4d::render {

struct MontageTile {
  const Image* image = nullptr;
  std::string layer = "estimate";
  double scale = 0;  // value mapped to white; <= 0: the layer's brightest value
  std::string caption;
  std::string subcaption;  // second caption line (e.g. time and error)
};

// Tiles in row-major order, `columns` per row; tiles of different sizes are centred in cells
// of the largest size. An empty `title` adds no title strip.
void write_montage(const std::filesystem::path& path, const std::vector<MontageTile>& tiles,
                   int columns, const std::string& title = "");

// |a − b| per pixel of two same-sized layers, as a new single-layer image (layer "difference").
Image absolute_difference(const Image& a, const std::string& layer_a, const Image& b,
                          const std::string& layer_b);

}  // namespace echo4d::render
