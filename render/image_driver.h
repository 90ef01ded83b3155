// The one image driver under every renderer: a parallel loop over rows that
// - is exception-safe: an exception in any worker stops the other rows and is rethrown on the
//   calling thread after the loop (never std::terminate from inside an OpenMP region);
// - is cancellable: a CancelToken is checked before every row; a cancelled loop skips the rows
//   left and throws render::Cancelled, so the caller writes nothing;
// - reports progress: rows done, to a callback and/or a terminal bar;
// - passes per-thread scratch explicitly: each worker thread owns one default-constructed
//   Scratch for the whole loop and hands it to every row it computes (no hidden per-thread
//   state in library code).
// Every pixel is computed from its own ray, and a row's pixels in order by one thread, so images
// never depend on the thread count.
//
// The driver is a template over the row function (no std::function into the casters): render/
// stays below recon/ in the module order and is only ever called, never calls back up.
#pragma once

#include <atomic>
#include <cmath>
#include <cstddef>
#include <exception>
#include <functional>
#include <memory>
#include <stdexcept>
#include <vector>

#include "render/amended.h"
#include "render/camera.h"
#include "render/image.h"
#include "render/ray_result.h"
#include "render/util/error.h"

namespace echo4d::render {

// Set by a front end (the workstation, a signal handler) to stop work for a stale view.
class CancelToken {
 public:
  void cancel() { flag_.store(true, std::memory_order_relaxed); }
  bool cancelled() const { return flag_.load(std::memory_order_relaxed); }

 private:
  std::atomic<bool> flag_{false};
};

// Thrown when a render's CancelToken was set: nothing of the cancelled work is returned.
class Cancelled : public std::runtime_error {
 public:
  Cancelled() : std::runtime_error("render cancelled") {}
};

// How a front end drives a render: cancellation, progress, a terminal bar.
struct RenderControl {
  const CancelToken* cancel = nullptr;
  // Called after each finished row with (rows done, rows in all), from worker threads but never
  // concurrently; must be cheap. An exception it throws fails the render like a worker's.
  std::function<void(std::size_t done, std::size_t total)> progress;
  bool progress_bar = false;  // a bar on stderr (only when it is a terminal)
  const char* label = "render";

  // This control with another bar label.
  RenderControl labelled(const char* bar_label) const {
    RenderControl c = *this;
    c.label = bar_label;
    return c;
  }

  // This control's cancellation alone (no progress): for the helper loops of a render.
  RenderControl quiet() const {
    RenderControl c;
    c.cancel = cancel;
    return c;
  }

  bool cancelled() const { return cancel != nullptr && cancel->cancelled(); }
  // Throws Cancelled if cancelled: for long loops outside the driver (splatting, resampling).
  void check() const {
    if (cancelled()) throw Cancelled();
  }
};

namespace detail {

// The non-template half of the driver: failure, cancellation and progress bookkeeping.
class RowLoop {
 public:
  RowLoop(std::size_t rows, const RenderControl& control);
  ~RowLoop();
  RowLoop(const RowLoop&) = delete;
  RowLoop& operator=(const RowLoop&) = delete;
  // Whether the next row should be skipped (a failure or a cancellation happened).
  bool stopping() const;
  void fail(std::exception_ptr failure);
  void row_done();
  // Rethrows the first failure, else throws Cancelled if cancelled; otherwise finishes the bar.
  void finish();

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace detail

// row(y, scratch) for y in [0, height): rows in parallel (OpenMP, dynamic schedule), each worker
// thread with its own Scratch.
template <class Scratch, class Row>
void for_each_row(int height, const RenderControl& control, Row&& row) {
  detail::RowLoop loop(static_cast<std::size_t>(height > 0 ? height : 0), control);
#pragma omp parallel
  {
    Scratch scratch{};
#pragma omp for schedule(dynamic, 1)
    for (int y = 0; y < height; ++y) {
      if (loop.stopping()) continue;
      try {
        row(y, scratch);
        loop.row_done();  // inside the try: a failing progress callback fails the render
      } catch (...) {
        loop.fail(std::current_exception());
      }
    }
  }
  loop.finish();
}

// No scratch.
struct NoScratch {};

// pixel(x, y) for every pixel, rows in parallel as for_each_row.
template <class Pixel>
void for_each_pixel(int width, int height, const RenderControl& control, Pixel&& pixel) {
  for_each_row<NoScratch>(height, control, [&](int y, NoScratch&) {
    for (int x = 0; x < width; ++x) pixel(x, y);
  });
}

// pixel(x, y, scratch) for every pixel, with the worker's Scratch.
template <class Scratch, class Pixel>
void for_each_pixel_with(int width, int height, const RenderControl& control, Pixel&& pixel) {
  for_each_row<Scratch>(height, control, [&](int y, Scratch& scratch) {
    for (int x = 0; x < width; ++x) pixel(x, y, scratch);
  });
}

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

// The certified image of per-pixel results (row-major, width × height): layers estimate, lower,
// upper, error and, with quadrature_layer, `quadratures`; their statistics into `stats` (may be
// null). Every certified renderer ends here.
Image certified_image(int width, int height, const std::vector<CertifiedRay>& results,
                      RenderStats* stats, bool quadrature_layer);

// The pixels of `quick` (layer `estimate`) worth anchoring a relative tolerance on: the
// `candidates` brightest positive ones, brightest first.
std::vector<std::size_t> brightest_candidates(const Image& quick, int candidates);

// The absolute tolerance for a relative request (--rel-tol): relative × a certified lower bound
// of the brightest pixel. `quick` (an uncertified image of the same camera and size) picks the
// candidates; certified_lower(ray, quick value) returns a certified lower bound for each (at a
// coarse tolerance: ~1% of the quick value is enough); the largest is used. Every lower bound
// is below the true brightest pixel, so the result is never looser than asked. 0 if no
// candidate is certifiably positive. The one home of the anchoring rule: cp, aeb, cylcp, cylaeb
// and cylmip all anchor through it.
template <class CertifiedLower>
double anchored_tolerance(const Image& quick, const Camera& camera, double relative,
                          CertifiedLower&& certified_lower, int candidates = 16) {
  ECHO4D_CHECK(relative > 0 && std::isfinite(relative) && candidates > 0);
  const std::vector<float>& values = quick.layer("estimate");
  double best_lower = 0;
  for (const std::size_t n : brightest_candidates(quick, candidates)) {
    const int x = static_cast<int>(n % static_cast<std::size_t>(quick.width()));
    const int y = static_cast<int>(n / static_cast<std::size_t>(quick.width()));
    const double lower =
        certified_lower(camera.pixel_ray(x, y, quick.width(), quick.height()), values[n]);
    if (lower > best_lower) best_lower = lower;
  }
  return relative * best_lower;
}

}  // namespace echo4d::render
