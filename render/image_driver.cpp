#include "render/image_driver.h"

#include <algorithm>
#include <memory>
#include <mutex>
#include <numeric>

#include "render/util/progress.h"

namespace echo4d::render {
namespace detail {

struct RowLoop::State {
  State(std::size_t rows_, const RenderControl& control_) : control(control_), rows(rows_) {
    // Only a bar that was asked for exists: a Progress draws itself on destruction, so one made
    // for every loop would print an empty bar for each quiet helper loop on a terminal.
    if (control.progress_bar && Progress::enabled())
      bar = std::make_unique<Progress>(control.label, rows);
  }
  const RenderControl& control;
  std::size_t rows;
  std::unique_ptr<Progress> bar;
  std::atomic<bool> failed{false};
  std::mutex mutex;  // guards failure, done and the progress callback
  std::exception_ptr failure;
  std::size_t done = 0;
};

RowLoop::RowLoop(std::size_t rows, const RenderControl& control)
    : state_(std::make_unique<State>(rows, control)) {}

RowLoop::~RowLoop() = default;

bool RowLoop::stopping() const {
  return state_->failed.load(std::memory_order_relaxed) || state_->control.cancelled();
}

void RowLoop::fail(std::exception_ptr failure) {
  std::lock_guard<std::mutex> lock(state_->mutex);
  if (!state_->failure) state_->failure = failure;
  state_->failed.store(true, std::memory_order_relaxed);
}

void RowLoop::row_done() {
  State& s = *state_;
  if (s.bar) s.bar->advance();
  if (s.control.progress) {
    std::lock_guard<std::mutex> lock(s.mutex);
    ++s.done;
    s.control.progress(s.done, s.rows);
  }
}

void RowLoop::finish() {
  State& s = *state_;
  if (s.failure) std::rethrow_exception(s.failure);
  if (s.control.cancelled()) throw Cancelled();
  if (s.bar) s.bar->finish();
}

}  // namespace detail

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

Image certified_image(int width, int height, const std::vector<CertifiedRay>& results,
                      RenderStats* stats, bool quadrature_layer) {
  Image image(width, height);
  CertifiedLayers layers(image);
  std::vector<float>* quadratures = quadrature_layer ? &image.add_layer("quadratures") : nullptr;
  RenderStats s;
  for (std::size_t n = 0; n < results.size(); ++n) {
    const CertifiedRay r = honest(results[n]);
    layers.store(n, r.intensity);
    if (quadratures) (*quadratures)[n] = static_cast<float>(r.quadratures);
    s.add(r);
  }
  if (stats) *stats = s;
  return image;
}

std::vector<std::size_t> brightest_candidates(const Image& quick, int candidates) {
  const std::vector<float>& values = quick.layer("estimate");
  std::vector<std::size_t> order(values.size());
  std::iota(order.begin(), order.end(), 0);
  const std::size_t keep =
      std::min<std::size_t>(static_cast<std::size_t>(std::max(candidates, 0)), order.size());
  std::partial_sort(order.begin(), order.begin() + static_cast<std::ptrdiff_t>(keep), order.end(),
                    [&](std::size_t a, std::size_t b) { return values[a] > values[b]; });
  order.resize(keep);
  // Stop at the first non-positive value, as the loop over candidates always did.
  const auto dark =
      std::find_if(order.begin(), order.end(), [&](std::size_t n) { return !(values[n] > 0); });
  order.erase(dark, order.end());
  return order;
}

}  // namespace echo4d::render
