// echo4d-workstation --benchmark playback|orbit|cycle: measured in the real window, printed as
// JSON on stdout (docs/results/workstation.md, scripts/results/workstation.sh).
//   playback  one cycle fills the cache, then 10 cycles play from it at 30 fps in every-phase
//             mode: the interval between frames painted (p50, p99, max) and the dropped frames
//             (a phase changed but never painted).
//   orbit     a scripted 360° orbit (the mouse's path: MainWindow::orbitCamera, 60 steps a
//             second): the fresh previews each panel painted per second.
//   cycle     every phase at final quality from an empty cache: the time and each render's.
// All three also report the longest time the GUI thread's event loop was blocked (a 2 ms
// precise timer's worst lateness) and the peak resident memory.
#pragma once

#include <QElapsedTimer>
#include <QObject>
#include <QTimer>
#include <string>
#include <vector>

namespace echo4d::workstation {

class MainWindow;

class WindowBenchmark : public QObject {
  Q_OBJECT

 public:
  WindowBenchmark(MainWindow& window, std::string kind);
  void start();  // after the window is shown and its source set

 signals:
  void finished(int status);  // the JSON has been printed

 private:
  void startPlayback();
  void startOrbit();
  void startCycle();
  void report(const std::string& json_body);

  MainWindow& window_;
  std::string kind_;
  QTimer watchdog_;
  QElapsedTimer watchdog_clock_;
  std::vector<double> lateness_ms_;
  double worst_ms_ = 0, worst_at_s_ = 0;  // the longest block, and when (s since start)
  QElapsedTimer clock_;
};

}  // namespace echo4d::workstation
