// A float image with named layers (e.g. `estimate`, `lower`, `upper`, `error`), row 0 at the
// top. Floats because that is what EXR and displays take; certified bounds stored here are
// rounded outward (float_down / float_up) so a stored lower/upper still encloses the exact value.
#pragma once

#include <cstddef>
#include <deque>
#include <string>
#include <utility>
#include <vector>

namespace echo4d::render {

// The largest float <= v and the smallest float >= v (v finite or infinite; NaN stays NaN).
float float_down(double v);
float float_up(double v);

class Image {
 public:
  Image() = default;
  // Throws InputError unless 1 <= width, height <= 65536.
  Image(int width, int height);

  int width() const { return width_; }
  int height() const { return height_; }
  std::size_t pixel_count() const {
    return static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_);
  }

  // Adds a zero-filled layer (or returns the existing one of that name). References to layers
  // stay valid when more layers are added.
  std::vector<float>& add_layer(const std::string& name);
  bool has_layer(const std::string& name) const;
  // Throws InternalError if absent.
  std::vector<float>& layer(const std::string& name);
  const std::vector<float>& layer(const std::string& name) const;
  std::vector<std::string> layer_names() const;  // in the order they were added

  float& at(const std::string& name, int x, int y) { return layer(name)[index(x, y)]; }
  float at(const std::string& name, int x, int y) const { return layer(name)[index(x, y)]; }
  std::size_t index(int x, int y) const {
    return static_cast<std::size_t>(y) * static_cast<std::size_t>(width_) +
           static_cast<std::size_t>(x);
  }

 private:
  int width_ = 0;
  int height_ = 0;
  std::deque<std::pair<std::string, std::vector<float>>> layers_;  // deque: stable references
};

}  // namespace echo4d::render
