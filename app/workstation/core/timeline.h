// The cardiac-cycle clock: which phase is shown, play / pause, step, loop, rate. Two playback
// modes: every phase in order (the default: a phase whose images are not ready holds the clock
// instead of being skipped) and real time (the clock keeps the wall-clock rate and phases whose
// images are not ready are skipped). The window answers "is phase k ready?" through a predicate
// and hears `phaseWanted` when the clock waits for one.
#pragma once

#include <QElapsedTimer>
#include <QObject>
#include <QTimer>
#include <functional>

namespace echo4d::workstation {

class Timeline : public QObject {
  Q_OBJECT

 public:
  enum class Mode { every_phase, real_time };

  explicit Timeline(QObject* parent = nullptr);

  void setPhaseCount(int count);  // resets to phase 0, paused
  int phaseCount() const { return count_; }
  int phase() const { return phase_; }
  bool playing() const { return timer_.isActive(); }
  bool loop() const { return loop_; }
  double fps() const { return fps_; }
  Mode mode() const { return mode_; }
  // Whether the clock is waiting for phase `waitingFor()` (every-phase mode).
  bool held() const { return held_; }
  // The rate playback reached over the last second of ticks (phases per second), 0 if unknown.
  double achievedFps() const { return achieved_fps_; }

  // Whether every panel has the final image of a phase; unset means always ready.
  void setReadiness(std::function<bool(int)> ready) { ready_ = std::move(ready); }

 public slots:
  void setPhase(int phase);  // clamped into range
  void play();
  void pause();
  void togglePlay();
  // Steps by `delta` phases (Left: -1, Right: +1), wrapping when looping, else stopping at the
  // ends; pauses playback (a reviewer stepping wants the frame to stay).
  void step(int delta);
  void setLoop(bool loop);
  void setFps(double fps);  // clamped to [0.1, 120]
  void setMode(Mode mode);
  // Re-checks a held clock (the window calls it when an image arrives).
  void readinessChanged();

 signals:
  void phaseChanged(int phase);
  void playingChanged(bool playing);
  // The clock waits for (every-phase mode) or is about to show (real time) this phase.
  void phaseWanted(int phase);
  // Emitted once per second of playback with the achieved rate (phases per second).
  void rateMeasured(double achieved_fps, double asked_fps);

 private:
  void tick();
  int next(int from, int delta) const;
  void show(int phase);

  QTimer timer_;
  QElapsedTimer clock_;  // real time: since play(); rate: since the last measurement
  QElapsedTimer rate_clock_;
  int count_ = 1;
  int phase_ = 0;
  bool loop_ = true;
  double fps_ = 15;
  Mode mode_ = Mode::every_phase;
  bool held_ = false;
  int shown_since_rate_ = 0;
  double achieved_fps_ = 0;
  qint64 real_time_start_phase_ = 0;
  std::function<bool(int)> ready_;
};

}  // namespace echo4d::workstation
