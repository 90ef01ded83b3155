#include "app/workstation/ui/benchmark.h"

#include <sys/resource.h>

#include <QCoreApplication>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <memory>
#include <sstream>

#include "app/workstation/ui/main_window.h"

namespace echo4d::workstation {

namespace {

constexpr int kWatchdogMs = 2;

double percentile(std::vector<double> v, double p) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const auto k = static_cast<std::size_t>(std::min<double>(
      static_cast<double>(v.size() - 1), std::ceil(p * static_cast<double>(v.size())) - 1));
  return v[k];
}

std::string stats_json(const std::vector<double>& v) {
  char text[160];
  std::snprintf(text, sizeof text, "{\"count\": %zu, \"p50\": %.3f, \"p99\": %.3f, \"max\": %.3f}",
                v.size(), percentile(v, 0.5), percentile(v, 0.99),
                v.empty() ? 0.0 : *std::max_element(v.begin(), v.end()));
  return text;
}

double peak_rss_mib() {
  rusage usage{};
  getrusage(RUSAGE_SELF, &usage);
  return static_cast<double>(usage.ru_maxrss) / 1024.0;  // ru_maxrss is in KiB on Linux
}

}  // namespace

WindowBenchmark::WindowBenchmark(MainWindow& window, std::string kind)
    : QObject(&window), window_(window), kind_(std::move(kind)) {
  watchdog_.setTimerType(Qt::PreciseTimer);
  watchdog_.setInterval(kWatchdogMs);
  connect(&watchdog_, &QTimer::timeout, this, [this] {
    // How late this tick is: the time the event loop could not run.
    lateness_ms_.push_back(
        std::max(0.0, static_cast<double>(watchdog_clock_.nsecsElapsed()) / 1e6 - kWatchdogMs));
    watchdog_clock_.start();
  });
}

void WindowBenchmark::start() {
  watchdog_clock_.start();
  watchdog_.start();
  clock_.start();
  if (kind_ == "playback")
    startPlayback();
  else if (kind_ == "orbit")
    startOrbit();
  else
    startCycle();
}

void WindowBenchmark::report(const std::string& body) {
  watchdog_.stop();
  std::string methods;
  for (int i = 0; i < window_.panelCount(); ++i)
    methods += std::string(i ? ", " : "") + "\"" + window_.panel(i)->spec() + "\"";
  const ViewSpec view = window_.viewFor(0, 0);
  std::printf(
      "{\"benchmark\": \"%s\", \"panels\": %d, \"methods\": [%s], \"size\": [%d, %d],\n"
      " %s,\n \"gui_blocked_ms\": %s, \"worst_block_at_s\": %.3f,\n \"peak_rss_mib\": %.1f, "
      "\"seconds\": %.3f}\n",
      kind_.c_str(), window_.panelCount(), methods.c_str(), view.width, view.height, body.c_str(),
      stats_json(lateness_ms_).c_str(), worst_at_s_, peak_rss_mib(),
      static_cast<double>(clock_.elapsed()) / 1000.0);
  std::fflush(stdout);
  emit finished(0);
}

void WindowBenchmark::startPlayback() {
  // Fill the cache: one cycle as fast as the renders go (every-phase mode holds the clock).
  Timeline& t = window_.timeline();
  t.setLoop(true);
  t.setMode(Timeline::Mode::every_phase);
  t.setFps(120);
  const int phases = t.phaseCount();
  auto fill_clock = std::make_shared<QElapsedTimer>();
  fill_clock->start();
  auto state = std::make_shared<int>(0);  // 0 filling, 1 measuring
  auto frames = std::make_shared<std::vector<double>>();
  auto painted_phases = std::make_shared<std::vector<int>>();
  auto changes = std::make_shared<int>(0);
  auto frame_clock = std::make_shared<QElapsedTimer>();
  auto last_painted = std::make_shared<int>(-1);
  auto fill_seconds = std::make_shared<double>(0);
  // Frame i is on screen when the last panel painted phase i.
  const int last_panel = window_.panelCount() - 1;
  connect(window_.panel(last_panel)->canvas(), &ViewCanvas::painted, this,
          [=, this](const ViewImage* image, Stage stage) {
            if (*state != 1 || !image || stage != Stage::final) return;
            if (image->view.phase == *last_painted) return;  // a repaint, not a new frame
            if (*last_painted >= 0)
              frames->push_back(static_cast<double>(frame_clock->nsecsElapsed()) / 1e6);
            frame_clock->start();
            *last_painted = image->view.phase;
            painted_phases->push_back(image->view.phase);
          });
  connect(&t, &Timeline::phaseChanged, this, [=, this](int phase) {
    if (*state == 0) {
      if (phase != 0) return;
      // Back at phase 0: every phase has been shown once, so all are cached. Measure.
      *fill_seconds = static_cast<double>(fill_clock->elapsed()) / 1000.0;
      *state = 1;
      window_.timeline().setFps(30);
      *last_painted = -1;
      return;
    }
    ++*changes;
    if (*changes >= 10 * phases) {
      window_.timeline().pause();
      QTimer::singleShot(100, this, [=, this] {  // let the last frame paint
        int dropped = 0;
        for (std::size_t n = 1; n < painted_phases->size(); ++n)
          if ((*painted_phases)[n] != ((*painted_phases)[n - 1] + 1) % phases) ++dropped;
        dropped += std::max(0, *changes - static_cast<int>(painted_phases->size()));
        std::ostringstream body;
        char text[160];
        std::snprintf(text, sizeof text,
                      "\"fps_asked\": 30, \"cycles\": 10, \"phases\": %d, \"fill_seconds\": %.3f, "
                      "\"dropped_frames\": %d",
                      phases, *fill_seconds, dropped);
        body << text << ",\n \"frame_interval_ms\": " << stats_json(*frames);
        report(body.str());
      });
    }
  });
  t.play();
}

void WindowBenchmark::startOrbit() {
  // A full turn as a steady drag: 2 pixels (1 degree) per tick, 60 ticks a second (6 s).
  const int panels = window_.panelCount();
  auto fresh = std::make_shared<std::vector<int>>(static_cast<std::size_t>(panels), 0);
  auto seen =
      std::make_shared<std::vector<const ViewImage*>>(static_cast<std::size_t>(panels), nullptr);
  auto orbiting = std::make_shared<bool>(false);
  for (int i = 0; i < panels; ++i)
    connect(window_.panel(i)->canvas(), &ViewCanvas::painted, this,
            [=](const ViewImage* image, Stage stage) {
              auto s = static_cast<std::size_t>(i);
              if (!*orbiting || !image || stage != Stage::preview || image == (*seen)[s]) return;
              (*seen)[s] = image;
              ++(*fresh)[s];
            });
  auto step = std::make_shared<int>(0);
  auto timer = new QTimer(this);
  timer->setTimerType(Qt::PreciseTimer);
  timer->setInterval(1000 / 60);
  auto orbit_clock = std::make_shared<QElapsedTimer>();
  // Start from a settled view (all final), so the previews counted are the orbit's.
  auto begin = [=, this] {
    *orbiting = true;
    orbit_clock->start();
    lateness_ms_.clear();
    worst_ms_ = 0;
    timer->start();
  };
  connect(timer, &QTimer::timeout, this, [=, this] {
    const int per_tick = 2;
    window_.orbitCamera(0, per_tick, 0);
    *step += per_tick;
    if (*step < 720) return;
    timer->stop();
    const double seconds = static_cast<double>(orbit_clock->elapsed()) / 1000.0;
    *orbiting = false;
    std::ostringstream body;
    body << "\"orbit_degrees\": 360, \"orbit_seconds\": " << seconds
         << ", \"previews_per_second\": [";
    double lowest = 1e300;
    for (int i = 0; i < panels; ++i) {
      const double rate = (*fresh)[static_cast<std::size_t>(i)] / seconds;
      lowest = std::min(lowest, rate);
      body << (i ? ", " : "") << rate;
    }
    body << "], \"lowest_previews_per_second\": " << lowest;
    report(body.str());
  });
  if (window_.allFinal())
    begin();
  else
    connect(&window_, &MainWindow::allPanelsFinal, this, [=] {
      if (!*orbiting && !timer->isActive() && *step == 0) begin();
    });
}

void WindowBenchmark::startCycle() {
  Timeline& t = window_.timeline();
  t.setLoop(true);
  t.setMode(Timeline::Mode::every_phase);
  t.setFps(120);
  auto seconds = std::make_shared<std::vector<double>>();
  const int panels = window_.panelCount();
  connect(&window_.service(), &RenderService::imageReady, this,
          [=](int, quint64 ticket, const std::shared_ptr<const ViewImage>& image, Stage stage) {
            if (ticket != 0 && stage == Stage::final) seconds->push_back(image->seconds * 1000.0);
          });
  connect(&t, &Timeline::phaseChanged, this, [=, this](int phase) {
    if (phase != 0) return;
    window_.timeline().pause();
    const double total = static_cast<double>(clock_.elapsed()) / 1000.0;
    std::ostringstream body;
    body << "\"phases\": " << window_.timeline().phaseCount() << ", \"cycle_seconds\": " << total
         << ", \"renders\": " << seconds->size() << " , \"render_ms\": " << stats_json(*seconds)
         << ", \"panels_rendered\": " << panels;
    report(body.str());
  });
  // Phase 0 first, then the clock runs through the others and back to 0.
  auto go = [this] { window_.timeline().play(); };
  if (window_.allFinal())
    go();
  else
    connect(&window_, &MainWindow::allPanelsFinal, this, [this, go] {
      if (!window_.timeline().playing() && clock_.isValid()) go();
    });
}

}  // namespace echo4d::workstation
