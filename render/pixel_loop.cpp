#include "render/pixel_loop.h"

#include <exception>

#include "render/util/progress.h"

namespace echo4d::render {

void for_each_pixel(int width, int height, bool show_progress, const char* label,
                    const std::function<void(int x, int y)>& pixel) {
  Progress progress(label, static_cast<std::size_t>(height));
  const bool draw = show_progress && Progress::enabled();
  // An exception must not leave an OpenMP region: keep the first, rethrow after the loop.
  std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 1)
  for (int y = 0; y < height; ++y) {
    try {
      for (int x = 0; x < width; ++x) pixel(x, y);
    } catch (...) {
#pragma omp critical(echo4d_pixel_failure)
      if (!failure) failure = std::current_exception();
    }
    if (draw) progress.advance();
  }
  if (draw) progress.finish();
  if (failure) std::rethrow_exception(failure);
}

CertifiedLayers::CertifiedLayers(Image& image)
    : estimate(image.add_layer("estimate")),
      lower(image.add_layer("lower")),
      upper(image.add_layer("upper")),
      error(image.add_layer("error")) {}

void CertifiedLayers::store(std::size_t n, const Amended& intensity) {
  estimate[n] = static_cast<float>(intensity.estimate);
  lower[n] = float_down(intensity.lower);
  upper[n] = float_up(intensity.upper);
  error[n] = float_up(intensity.upper - intensity.lower);
}

}  // namespace echo4d::render
