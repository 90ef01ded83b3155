// A progress bar on stderr for long work, drawn only when stderr is a terminal (never in logs,
// pipes or CI). Thread-safe: worker threads may call advance().
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace echo4d {

class Progress {
 public:
  Progress(std::string label, std::size_t total);
  ~Progress();
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void advance(std::size_t n = 1);
  void finish();

  // Whether bars are drawn at all (stderr is a tty and ECHO4D_NO_PROGRESS is unset).
  static bool enabled();

 private:
  void draw(std::size_t done, bool final);

  std::string label_;
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::mutex draw_mutex_;
  std::chrono::steady_clock::time_point start_, last_draw_;
  bool enabled_ = false;
  bool finished_ = false;
};

}  // namespace echo4d
