// echo4d-workstation [PATH]: the Qt6 window. Flags and PATH are checked before any window opens
// (a bad one exits 2 with the command line's message); then the study is shown, and the
// automation flags (--screenshot, --export-layout) write their file once every panel is final.
#include <QApplication>
#include <QTimer>
#include <cstdio>
#include <exception>
#include <vector>

#include "app/cli/command_line.h"
#include "app/cli/third_party_log.h"
#include "app/workstation/core/options.h"
#include "app/workstation/core/study_source.h"
#include "app/workstation/ui/automation.h"
#include "app/workstation/ui/benchmark.h"
#include "app/workstation/ui/main_window.h"
#include "render/camera.h"
#include "render/util/error.h"

int main(int argc, char** argv) {
  // The window shows echo4d's own messages; VTK's and OpenCV's must not fill the terminal.
  echo4d::cli::route_third_party_logs();
  using namespace echo4d::workstation;
  QStringList args;
  for (int i = 0; i < argc; ++i) args << QString::fromLocal8Bit(argv[i]);
  std::optional<WorkstationOptions> options;
  std::shared_ptr<const StudySource> source;
  try {
    options = parse_workstation_options(args);
    if (!options) return 0;  // --help
    source = StudySource::open(options->path);
    check_methods(*options, source->kind() == StudySource::Kind::vti);
    // A bad camera is refused now, with the command line's message, not later in a panel.
    if (!options->camera.empty())
      (void)echo4d::render::Camera::parse(options->camera, source->bounds(), 1.0);
    if (options->phase && *options->phase >= source->phase_count())
      throw echo4d::cli::UsageError("--phase " + std::to_string(*options->phase) +
                                    ": the study has " + std::to_string(source->phase_count()) +
                                    " phases");
  } catch (const echo4d::InputError& e) {
    std::fprintf(stderr, "echo4d-workstation: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "echo4d-workstation: internal error: %s\n", e.what());
    return 1;
  }

  QApplication app(argc, argv);
  QApplication::setOrganizationName("echo4d");
  QApplication::setApplicationName("echo4d-workstation");
  WindowSetup setup;
  setup.methods = options->methods;
  setup.phase = options->phase;
  if (options->size) setup.render_size = QSize((*options->size)[0], (*options->size)[1]);
  setup.camera = options->camera;
  setup.layout = options->layout;
  setup.mapping = options->mapping;
  setup.mip = options->mip;
  setup.clip = options->clip;
  setup.error_views = options->error_views;
  setup.reference = options->reference;
  setup.use_settings = options->use_settings;
  if (!setup.layout && !options->methods.empty())
    setup.layout = options->methods.size() == 1   ? "1x1"
                   : options->methods.size() == 2 ? "1x2"
                                                  : "2x2";
  MainWindow window(setup);
  // Panels named by --error-view and --reference must be in the layout.
  std::vector<int> named;
  for (const auto& view : options->error_views) named.push_back(view.first);
  if (options->reference) named.push_back(*options->reference);
  for (const int panel : named)
    if (panel >= window.panelCount()) {
      std::fprintf(stderr,
                   "echo4d-workstation: error: --error-view/--reference: panel %d, but the "
                   "layout has %d\n",
                   panel + 1, window.panelCount());
      return 2;
    }
  if (options->size && (options->screenshot || options->export_layout || options->benchmark)) {
    // Room for the panels at their render size, so the screenshot shows them 1:1.
    const int panels_wide = window.panelCount() == 1 ? 1 : 2;
    const int panels_high = window.panelCount() == 4 ? 2 : 1;
    window.resize(panels_wide * ((*options->size)[0] + 8) + 280,
                  panels_high * ((*options->size)[1] + 40) + 120);
  } else if (!options->use_settings) {
    window.resize(1280, 720);
  }
  window.setSource(source);
  window.show();

  int status = 0;
  const bool automated = options->benchmark || options->screenshot || options->export_layout;
  if (automated) {
    // Unattended: a panel that fails, or a run that does not finish, ends the process.
    QObject::connect(&window.service(), &RenderService::renderFailed, &app,
                     [&](int slot, quint64, const QString& message) {
                       std::fprintf(stderr, "echo4d-workstation: error: panel %d: %s\n", slot + 1,
                                    message.toStdString().c_str());
                       app.exit(2);
                     });
    QTimer::singleShot(static_cast<int>(options->timeout_s * 1000), &app, [&] {
      std::fprintf(stderr, "echo4d-workstation: timed out after %g s\n", options->timeout_s);
      app.exit(1);
    });
  }
  if (options->benchmark) {
    auto* benchmark = new WindowBenchmark(window, *options->benchmark);
    QObject::connect(
        benchmark, &WindowBenchmark::finished, &app, [&](int code) { app.exit(code); },
        Qt::QueuedConnection);
    QTimer::singleShot(0, benchmark, [benchmark] { benchmark->start(); });
  }
  if (options->screenshot || options->export_layout) {
    QObject::connect(
        &window, &MainWindow::allPanelsFinal, &app,
        [&] {
          try {
            if (options->screenshot) write_screenshot(window, *options->screenshot);
            if (options->export_layout) write_panel_layout(window, *options->export_layout);
            std::printf("echo4d-workstation: wrote %s\n",
                        (options->screenshot ? *options->screenshot : *options->export_layout)
                            .string()
                            .c_str());
          } catch (const std::exception& e) {
            std::fprintf(stderr, "echo4d-workstation: error: %s\n", e.what());
            status = 2;
          }
          app.exit(status);
        },
        Qt::QueuedConnection);
  }
  const int code = app.exec();
  return status != 0 ? status : code;
}
