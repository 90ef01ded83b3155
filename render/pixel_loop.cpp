#include "render/pixel_loop.h"

#include <algorithm>
#include <cmath>
#include <exception>
#include <numeric>

#include "render/util/error.h"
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

double anchored_tolerance(const Image& quick, const Camera& camera, double relative,
                          const std::function<double(const Ray&, double)>& certified_lower,
                          int candidates) {
  ECHO4D_CHECK(relative > 0 && std::isfinite(relative) && candidates > 0);
  const std::vector<float>& values = quick.layer("estimate");
  std::vector<std::size_t> order(values.size());
  std::iota(order.begin(), order.end(), 0);
  const std::size_t keep =
      std::min<std::size_t>(static_cast<std::size_t>(candidates), order.size());
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(keep), order.end(),
                    [&](std::size_t a, std::size_t b) { return values[a] > values[b]; });
  double best_lower = 0;
  for (std::size_t c = 0; c < keep; ++c) {
    const std::size_t n = order[c];
    if (!(values[n] > 0)) break;
    const int x = static_cast<int>(n % static_cast<std::size_t>(quick.width()));
    const int y = static_cast<int>(n / static_cast<std::size_t>(quick.width()));
    best_lower =
        std::max(best_lower,
                 certified_lower(camera.pixel_ray(x, y, quick.width(), quick.height()), values[n]));
  }
  return relative * best_lower;
}

}  // namespace echo4d::render
