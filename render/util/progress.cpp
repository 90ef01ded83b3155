#include "render/util/progress.h"

#include <unistd.h>

#include <cstdio>
#include <cstdlib>

namespace echo4d {

bool Progress::enabled() {
  return ::isatty(STDERR_FILENO) && std::getenv("ECHO4D_NO_PROGRESS") == nullptr;
}

Progress::Progress(std::string label, std::size_t total)
    : label_(std::move(label)),
      total_(total),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_),
      enabled_(enabled()) {}

Progress::~Progress() {
  finish();
}

void Progress::advance(std::size_t n) {
  const std::size_t done = done_.fetch_add(n) + n;
  if (!enabled_) return;
  const auto now = std::chrono::steady_clock::now();
  std::unique_lock lock(draw_mutex_, std::try_to_lock);
  if (!lock.owns_lock() || now - last_draw_ < std::chrono::milliseconds(100)) return;
  last_draw_ = now;
  draw(done, false);
}

void Progress::finish() {
  if (finished_) return;
  finished_ = true;
  if (!enabled_) return;
  std::lock_guard lock(draw_mutex_);
  draw(done_.load(), true);
}

void Progress::draw(std::size_t done, bool final) {
  constexpr int kWidth = 30;
  const double fraction = total_ ? static_cast<double>(done) / static_cast<double>(total_) : 1.0;
  const int filled = static_cast<int>(fraction * kWidth + 0.5);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  std::fprintf(stderr, "\r%s [%.*s%*s] %zu/%zu %.1fs%s", label_.c_str(), filled,
               "##############################", kWidth - filled, "", done, total_, seconds,
               final ? "\n" : "");
  std::fflush(stderr);
}

}  // namespace echo4d
