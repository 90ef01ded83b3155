#include "render/image.h"

#include <cmath>
#include <limits>

#include "render/util/error.h"

namespace echo4d::render {

float float_down(double v) {
  float f = static_cast<float>(v);  // round to nearest (may overflow to inf)
  if (static_cast<double>(f) > v) f = std::nextafter(f, -std::numeric_limits<float>::infinity());
  return f;
}

float float_up(double v) {
  float f = static_cast<float>(v);
  if (static_cast<double>(f) < v) f = std::nextafter(f, std::numeric_limits<float>::infinity());
  return f;
}

Image::Image(int width, int height) : width_(width), height_(height) {
  if (width < 1 || height < 1 || width > 65536 || height > 65536)
    throw InputError("image size " + std::to_string(width) + "x" + std::to_string(height) +
                     " is outside 1..65536");
}

std::vector<float>& Image::add_layer(const std::string& name) {
  for (auto& [n, data] : layers_)
    if (n == name) return data;
  layers_.emplace_back(name, std::vector<float>(pixel_count(), 0.0f));
  return layers_.back().second;
}

bool Image::has_layer(const std::string& name) const {
  for (const auto& [n, data] : layers_)
    if (n == name) return true;
  return false;
}

std::vector<float>& Image::layer(const std::string& name) {
  for (auto& [n, data] : layers_)
    if (n == name) return data;
  throw InternalError("image has no layer '" + name + "'");
}

const std::vector<float>& Image::layer(const std::string& name) const {
  for (const auto& [n, data] : layers_)
    if (n == name) return data;
  throw InternalError("image has no layer '" + name + "'");
}

std::vector<std::string> Image::layer_names() const {
  std::vector<std::string> names;
  for (const auto& [n, data] : layers_) names.push_back(n);
  return names;
}

}  // namespace echo4d::render
