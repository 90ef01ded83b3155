// What every per-pixel renderer shares: the parallel loop over pixels and the storage of a
// certified result in an image's layers.
#pragma once

#include <functional>
#include <vector>

#include "render/amended.h"
#include "render/camera.h"
#include "render/image.h"

namespace echo4d::render {

// Runs pixel(x, y) for every pixel, rows in parallel (OpenMP, dynamic schedule). Each pixel is
// computed independently, so results never depend on the thread count. An exception thrown by
// pixel() is rethrown after the loop (the first one). With show_progress, a bar labelled `label`
// counts rows on stderr.
void for_each_pixel(int width, int height, bool show_progress, const char* label,
                    const std::function<void(int x, int y)>& pixel);

// The layers of a certified image, added to `image` in the order estimate, lower, upper, error.
struct CertifiedLayers {
  explicit CertifiedLayers(Image& image);
  // Stores one pixel: the estimate as float, lower rounded down and upper rounded up to float
  // (so the stored bounds still enclose the exact value), error = upper − lower rounded up.
  void store(std::size_t index, const Amended& intensity);

  std::vector<float>& estimate;
  std::vector<float>& lower;
  std::vector<float>& upper;
  std::vector<float>& error;
};

// The absolute tolerance for a relative request (--rel-tol): relative × a certified lower bound
// of the brightest pixel. `quick` (an uncertified image of the same camera and size, layer
// `estimate`) picks the `candidates` brightest pixels; certified_lower(ray, quick value) returns
// a certified lower bound for each (at a coarse tolerance: ~1% of the quick value is enough);
// the largest is used. Every lower bound is below the true brightest pixel, so the result is
// never looser than asked. 0 if no candidate is certifiably positive.
double anchored_tolerance(const Image& quick, const Camera& camera, double relative,
                          const std::function<double(const Ray&, double)>& certified_lower,
                          int candidates = 16);

}  // namespace echo4d::render
