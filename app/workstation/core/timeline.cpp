#include "app/workstation/core/timeline.h"

#include <algorithm>
#include <cmath>

namespace echo4d::workstation {

Timeline::Timeline(QObject* parent) : QObject(parent) {
  timer_.setTimerType(Qt::PreciseTimer);
  connect(&timer_, &QTimer::timeout, this, &Timeline::tick);
  setFps(fps_);
}

void Timeline::setPhaseCount(int count) {
  pause();
  count_ = std::max(1, count);
  held_ = false;
  show(0);
}

void Timeline::setPhase(int phase) {
  show(std::clamp(phase, 0, count_ - 1));
}

void Timeline::show(int phase) {
  const bool changed = phase != phase_;
  phase_ = phase;
  if (!changed) return;
  ++shown_since_rate_;
  emit phaseChanged(phase_);
}

void Timeline::play() {
  if (timer_.isActive()) return;
  held_ = false;
  if (!loop_ && phase_ == count_ - 1) show(0);  // play again from the start
  clock_.start();
  rate_clock_.start();
  shown_since_rate_ = 0;
  achieved_fps_ = 0;
  real_time_start_phase_ = phase_;
  timer_.start();
  emit playingChanged(true);
}

void Timeline::pause() {
  held_ = false;
  if (!timer_.isActive()) return;
  timer_.stop();
  emit playingChanged(false);
}

void Timeline::togglePlay() {
  playing() ? pause() : play();
}

void Timeline::step(int delta) {
  pause();
  show(next(phase_, delta));
}

void Timeline::setLoop(bool loop) {
  loop_ = loop;
}

void Timeline::setFps(double fps) {
  fps_ = std::clamp(std::isfinite(fps) ? fps : 15.0, 0.1, 120.0);
  timer_.setInterval(std::max(1, static_cast<int>(std::lround(1000.0 / fps_))));
  if (timer_.isActive()) {
    clock_.start();
    real_time_start_phase_ = phase_;
  }
}

void Timeline::setMode(Mode mode) {
  mode_ = mode;
  held_ = false;
  clock_.start();
  real_time_start_phase_ = phase_;
}

int Timeline::next(int from, int delta) const {
  const int to = from + delta;
  if (loop_) return ((to % count_) + count_) % count_;
  return std::clamp(to, 0, count_ - 1);
}

void Timeline::readinessChanged() {
  if (held_ && timer_.isActive()) tick();
}

void Timeline::tick() {
  if (rate_clock_.elapsed() >= 1000) {
    achieved_fps_ = 1000.0 * shown_since_rate_ / static_cast<double>(rate_clock_.elapsed());
    shown_since_rate_ = 0;
    rate_clock_.start();
    emit rateMeasured(achieved_fps_, fps_);
  }
  if (!loop_ && phase_ == count_ - 1) {
    pause();
    return;
  }
  if (mode_ == Mode::every_phase) {
    const int wanted = next(phase_, 1);
    if (ready_ && !ready_(wanted)) {
      held_ = true;  // hold the clock: the phase is shown when its images land
      emit phaseWanted(wanted);
      return;
    }
    held_ = false;
    show(wanted);
    // Ask ahead so the next phase renders while this one is shown.
    const int after = next(phase_, 1);
    if (ready_ && !ready_(after)) emit phaseWanted(after);
    return;
  }
  // Real time: the phase the wall clock says, whether or not its images are ready.
  const qint64 ticks =
      static_cast<qint64>(std::floor(static_cast<double>(clock_.elapsed()) * fps_ / 1000.0));
  const qint64 at = real_time_start_phase_ + ticks;
  int wanted =
      loop_ ? static_cast<int>(at % count_) : static_cast<int>(std::min<qint64>(at, count_ - 1));
  if (ready_ && !ready_(wanted)) emit phaseWanted(wanted);
  show(wanted);
}

}  // namespace echo4d::workstation
