// Image files: OpenEXR for the float layers (certified bounds survive: the layers are written
// as 32-bit floats, lossless ZIP compression) and 8-bit greyscale PNG for looking at. Both are
// written atomically (temporary sibling, then rename). Bad paths and unreadable files throw
// InputError naming the file.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "render/image.h"

namespace echo4d::render {

// Every layer of `image` becomes a FLOAT channel of the same name.
void write_exr(const std::filesystem::path& path, const Image& image);
// All channels of an EXR file as float layers (any pixel type; the data window must be
// non-empty).
Image read_exr(const std::filesystem::path& path);

// The scale write_png uses by default: the largest finite value of the layer (the brightest
// pixel), or 0 for an image without a positive pixel.
double brightest(const Image& image, const std::string& layer = "estimate");

// The 8-bit grey levels of one layer, row by row: round(255 · value / scale) clamped to
// [0, 255], non-finite values 0; all 0 when scale <= 0 or is not finite. write_png writes these,
// and the workstation paints them, so a window shows the file's pixels.
std::vector<unsigned char> grey_levels(const Image& image, const std::string& layer,
                                       double scale);

// 8-bit grey PNG of one layer: grey = round(255 · value / scale), clamped to [0, 255]; scale
// defaults to brightest(image, layer). A scale <= 0 gives a black image.
void write_png(const std::filesystem::path& path, const Image& image,
               const std::string& layer = "estimate", std::optional<double> scale = {});

// Writes by extension: .exr (all layers) or .png (the estimate, scaled to the brightest pixel
// or `png_scale`). Throws InputError for any other extension.
void write_image(const std::filesystem::path& path, const Image& image,
                 std::optional<double> png_scale = {});

}  // namespace echo4d::render
