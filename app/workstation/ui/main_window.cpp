#include "app/workstation/ui/main_window.h"

#include <QAction>
#include <QActionGroup>
#include <QApplication>
#include <QClipboard>
#include <QCloseEvent>
#include <QDockWidget>
#include <QDragEnterEvent>
#include <QDropEvent>
#include <QFileDialog>
#include <QGridLayout>
#include <QInputDialog>
#include <QMenuBar>
#include <QMessageBox>
#include <QMimeData>
#include <QPointer>
#include <QSettings>
#include <QShortcut>
#include <QStatusBar>
#include <QThreadPool>
#include <QVBoxLayout>
#include <cmath>
#include <cstdio>

#include "app/pipeline/compare.h"
#include "render/image_io.h"
#include "render/util/error.h"

namespace echo4d::workstation {

namespace {

constexpr int kRecentCount = 8;

// A mapping as `--mapping` text (EchoMapping::apply reads it back).
std::string mapping_spec(const recon::EchoMapping& m) {
  char text[400];
  std::snprintf(text, sizeof text,
                "level=%.17g;shell=%.17g;transparency=%.17g;thickness=%.17g;smoothing=%d;"
                "ambient=%.17g;diffuse=%.17g;specular=%.17g;shininess=%.17g;light=%.17g,%.17g,"
                "%.17g;lights=%s",
                m.level, m.shell_width_mm, m.transparency, m.thickness_mm, m.smoothing_passes,
                m.ambient, m.diffuse, m.specular, m.shininess, m.light.x(), m.light.y(),
                m.light.z(), m.light_frame == recon::LightFrame::object ? "object" : "viewer");
  return text;
}

// The quick stand-in while the view moves: even steps twice the final's default length.
std::string preview_spec(const StudySource& source, bool mip) {
  if (source.kind() == StudySource::Kind::vti) {
    char text[64];
    std::snprintf(text, sizeof text, "pc:step=%.17g",
                  2.0 * source.rectilinear().spacing().minCoeff());
    return text;
  }
  // Early termination at 1% transparency: the far wall hidden behind the near one is skipped.
  return mip ? "cylmip-steps:step=1" : "cylpc:step=1:cutoff=0.01";
}

}  // namespace

MainWindow::MainWindow(const WindowSetup& setup, QWidget* parent)
    : QMainWindow(parent), use_settings_(setup.use_settings) {
  setAcceptDrops(true);
  setWindowTitle("echo4d");
  auto* central = new QWidget(this);
  auto* column = new QVBoxLayout(central);
  column->setContentsMargins(0, 0, 0, 0);
  grid_ = new QGridLayout();
  grid_->setSpacing(2);
  column->addLayout(grid_, 1);
  timeline_bar_ = new TimelineBar(&timeline_, central);
  column->addWidget(timeline_bar_);
  // Under the timeline: where in the beat the phase lies; a click there selects a phase.
  ekg_strip_ = new EkgStripWidget(central);
  column->addWidget(ekg_strip_);
  connect(ekg_strip_, &EkgStripWidget::phaseClicked, &timeline_, &Timeline::setPhase);
  setCentralWidget(central);
  mapping_dock_ = new MappingDock(this);
  addDockWidget(Qt::RightDockWidgetArea, mapping_dock_);
  cut_dock_ = new CutAwayDock(this);
  addDockWidget(Qt::RightDockWidgetArea, cut_dock_);
  // Tabbed with the classification, not below it: the panels keep their room.
  tabifyDockWidget(mapping_dock_, cut_dock_);
  mapping_dock_->raise();
  // "Clip to view plane" faces the first panel's camera (all of them, when linked).
  cut_dock_->setViewDirection([this] { return cameras_[0].camera().forward(); });
  volume_dock_ = new QDockWidget("Cavity volume", this);
  volume_dock_->setObjectName("volumeDock");
  volume_plot_ = new VolumePlot(volume_dock_);
  volume_dock_->setWidget(volume_plot_);
  addDockWidget(Qt::RightDockWidgetArea, volume_dock_);
  volume_dock_->hide();  // until the user measures

  for (int i = 0; i < kMaxPanels; ++i) {
    auto* p = new ViewPanel(i, central);
    panels_[static_cast<std::size_t>(i)] = p;
    ViewCanvas* c = p->canvas();
    connect(c, &ViewCanvas::orbitDragged, this,
            [this, i](double dx, double dy) { orbitCamera(i, dx, dy); });
    connect(c, &ViewCanvas::panDragged, this, [this, i](double dx, double dy) {
      const double h = std::max(1, panels_[static_cast<std::size_t>(i)]->canvas()->height());
      changeCamera(i, [&](OrbitCamera& cam) { cam.pan(-dx / h, dy / h); });
    });
    connect(c, &ViewCanvas::wheelZoomed, this, [this, i](double notches) {
      changeCamera(i, [&](OrbitCamera& cam) { cam.zoom(std::pow(0.9, notches)); });
    });
    connect(c, &ViewCanvas::gestureFinished, this, [this] {
      settle_.stop();
      refresh(Change::settled);
    });
    connect(c, &ViewCanvas::hovered, this, [this, i](int x, int y) { showHover(i, x, y); });
    connect(c, &ViewCanvas::resized, this, [this] {
      if (!fixed_size_) resize_.start();
    });
    p->setValidator([this](const std::string& spec) -> std::string {
      if (!service_.source()) return {};
      try {
        (void)parse_view_method(spec, service_.source()->grid_kind(), mapping_dock_->mip());
        return {};
      } catch (const InputError& e) {
        return e.what();
      }
    });
    connect(p, &ViewPanel::viewChanged, this, [this] { updateErrorViews(); });
    connect(p, &ViewPanel::referenceToggled, this,
            [this](int index, bool marked) { setReferencePanel(marked ? index : -1); });
    connect(p, &ViewPanel::specChanged, this, [this](int index, const std::string& spec) {
      (mapping_dock_->mip() ? mip_specs_ : composite_specs_)[static_cast<std::size_t>(index)] =
          spec;
      refresh(Change::settled);
    });
  }

  status_ = new QLabel(this);
  hover_ = new QLabel(this);
  hover_->setObjectName("hoverValue");
  playback_ = new QLabel(this);
  // A fixed width: the rate changing every second must not re-lay out the window mid-playback.
  playback_->setFixedWidth(playback_->fontMetrics().horizontalAdvance(
      "playback slower than asked: 000.0 of 000.0 fps  "));
  statusBar()->addWidget(status_, 1);
  statusBar()->addWidget(hover_);
  statusBar()->addPermanentWidget(playback_);

  settle_.setSingleShot(true);
  settle_.setInterval(150);
  connect(&settle_, &QTimer::timeout, this, [this] { refresh(Change::settled); });
  resize_.setSingleShot(true);
  resize_.setInterval(200);
  connect(&resize_, &QTimer::timeout, this, [this] { refresh(Change::settled); });
  status_timer_.setInterval(1000);
  connect(&status_timer_, &QTimer::timeout, this, [this] { updateStatus(); });
  status_timer_.start();

  connect(&service_, &RenderService::imageReady, this, &MainWindow::onImage);
  connect(&service_, &RenderService::renderFailed, this,
          [this](int slot, quint64, const QString& message) {
            if (slot >= 0 && slot < kMaxPanels)
              panels_[static_cast<std::size_t>(slot)]->canvas()->setError(message);
          });
  connect(&service_, &RenderService::progress, this, [this](int slot, quint64, double f) {
    if (slot >= 0 && slot < kMaxPanels && !shown_final_[static_cast<std::size_t>(slot)])
      panels_[static_cast<std::size_t>(slot)]->canvas()->setProgress(f);
  });
  connect(&timeline_, &Timeline::phaseChanged, this, &MainWindow::onPhaseChanged);
  connect(&timeline_, &Timeline::phaseWanted, this, &MainWindow::onPhaseWanted);
  connect(&timeline_, &Timeline::rateMeasured, this, [this](double achieved, double asked) {
    playback_->setText(achieved < 0.9 * asked ? QString("playback slower than asked: %1 of %2 fps")
                                                    .arg(achieved, 0, 'f', 1)
                                                    .arg(asked, 0, 'f', 1)
                                              : QString("%1 fps").arg(achieved, 0, 'f', 1));
  });
  connect(&timeline_, &Timeline::playingChanged, this, [this](bool playing) {
    if (!playing) {
      playback_->clear();
      refresh(Change::settled);
    }
  });
  timeline_.setReadiness([this](int phase) {
    for (int i = 0; i < panelCount(); ++i) {
      const ViewSpec view = viewFor(i, phase);
      if (refusal(view).empty() && !service_.cache().contains(view.key())) return false;
    }
    return true;
  });
  connect(mapping_dock_, &MappingDock::mappingChanged, this, [this] { applyMode(); });
  // One cut-away for every panel: a slider held down gets previews, anything else finals.
  connect(cut_dock_, &CutAwayDock::cutAwayChanged, this,
          [this](bool dragging) { refresh(dragging ? Change::interactive : Change::settled); });

  buildMenus();
  buildShortcuts();
  loadSettings(setup);
  fixed_size_ = setup.render_size;
  initial_camera_ = setup.camera;
  initial_phase_ = setup.phase;
  initial_clip_ = setup.clip;
  initial_views_ = setup.error_views;
  if (setup.reference) reference_ = *setup.reference;
  if (setup.mapping)
    mapping_dock_->setMapping(*setup.mapping, setup.mip);
  else if (setup.mip)
    mapping_dock_->setMapping(mapping_dock_->mapping(), true);
  for (std::size_t i = 0; i < setup.methods.size() && i < kMaxPanels; ++i)
    (setup.mip ? mip_specs_ : composite_specs_)[i] = setup.methods[i];
  if (setup.layout) {
    const std::string& l = *setup.layout;
    setLayoutGrid(l[0] - '0', l[2] - '0');
  } else {
    setLayoutGrid(rows_, columns_);
  }
  updateTitle();
}

MainWindow::~MainWindow() = default;

void MainWindow::buildMenus() {
  QMenu* file = menuBar()->addMenu("&File");
  QAction* open = file->addAction("&Open...", this, [this] {
    const QString path = QFileDialog::getExistingDirectory(this, "Open a study folder");
    if (!path.isEmpty()) openPath(path);
  });
  open->setToolTip("a sorted study or a raw acquisition folder");
  file->addAction("Open &volume (.vti, .nrrd)...", this, [this] {
    const QString path = QFileDialog::getOpenFileName(this, "Open a volume", {},
                                                      "Volumes (*.vti *.nrrd);;All files (*)");
    if (!path.isEmpty()) openPath(path);
  });
  recent_menu_ = file->addMenu("&Recent");
  file->addSeparator();
  file->addAction("&Quit", this, [this] { close(); });

  QMenu* view = menuBar()->addMenu("&View");
  QMenu* layout = view->addMenu("&Layout");
  auto* layouts = new QActionGroup(this);
  for (auto [r, c] : {std::pair{1, 1}, std::pair{1, 2}, std::pair{2, 2}}) {
    QAction* a = layout->addAction(QString("%1 x %2").arg(r).arg(c), this,
                                   [this, r = r, c = c] { setLayoutGrid(r, c); });
    a->setCheckable(true);
    a->setObjectName(QString("layout%1x%2").arg(r).arg(c));
    layouts->addAction(a);
  }
  ortho_action_ = view->addAction("&Orthographic", this, [this](bool on) {
    for (int i = 0; i < kMaxPanels; ++i) cameras_[static_cast<std::size_t>(i)].set_orthographic(on);
    refresh(Change::settled);
  });
  ortho_action_->setCheckable(true);
  link_action_ = view->addAction("&Link cameras", this, [this](bool on) { setCameraLinked(on); });
  link_action_->setCheckable(true);
  link_action_->setChecked(linked_);
  QAction* copy = view->addAction("&Copy camera", this, [this] {
    const QString text = QString::fromStdString(viewFor(0, timeline_.phase()).camera);
    QGuiApplication::clipboard()->setText(text);
    statusBar()->showMessage("camera copied: echo4d compare --camera \"" + text + "\"", 8000);
  });
  copy->setObjectName("copyCamera");
  QAction* cache = view->addAction("Image cache &size...", this, [this] {
    bool ok = false;
    const int mib = QInputDialog::getInt(
        this, "Image cache size",
        "Final images kept for playback (MiB; least recently used out first):",
        static_cast<int>(service_.cache().capacity() >> 20), 16, 1 << 20, 64, &ok);
    if (!ok) return;
    service_.setCacheCapacity(static_cast<std::size_t>(mib) << 20);
    saveSettings();
    updateStatus();
  });
  cache->setObjectName("cacheSize");
  view->addSeparator();
  QAction* to_view =
      view->addAction("Clip to &view plane", this, [this] { cut_dock_->clipToViewPlane(); });
  to_view->setObjectName("clipToViewPlane");
  QAction* reset_cut = view->addAction("Reset c&ut-away", this, [this] { cut_dock_->reset(); });
  reset_cut->setObjectName("resetCutAway");
  view->addSeparator();
  view->addAction("&Reset camera\tR", this,
                  [this] { resetCamera(OrbitCamera::StandardView::side); });
  view->addAction("Along the probe axis\t1", this,
                  [this] { resetCamera(OrbitCamera::StandardView::probe_axis); });
  view->addAction("Side view\t2", this, [this] { resetCamera(OrbitCamera::StandardView::side); });
  view->addAction("Side view at right angles\t3", this,
                  [this] { resetCamera(OrbitCamera::StandardView::side_right); });

  QMenu* play = menuBar()->addMenu("&Playback");
  play->addAction("Play / pause\tSpace", &timeline_, &Timeline::togglePlay);
  play->addAction("Previous phase\tLeft", this, [this] { timeline_.step(-1); });
  play->addAction("Next phase\tRight", this, [this] { timeline_.step(1); });

  QMenu* measure = menuBar()->addMenu("&Measure");
  measure->addAction("&Cavity volumes and EF", this, [this] { measureVolumes(); });

  QMenu* help = menuBar()->addMenu("&Help");
  help->addAction("&Keys\tF1", this, [this] {
    help_ = !help_;
    for (ViewPanel* p : panels_) p->canvas()->setHelpVisible(help_ && p == panels_[0]);
  });
}

void MainWindow::buildShortcuts() {
  auto key = [this](const QKeySequence& seq, auto slot) {
    auto* s = new QShortcut(seq, this);
    s->setContext(Qt::WindowShortcut);
    connect(s, &QShortcut::activated, this, slot);
  };
  key(Qt::Key_Space, [this] { timeline_.togglePlay(); });
  key(Qt::Key_Left, [this] { timeline_.step(-1); });
  key(Qt::Key_Right, [this] { timeline_.step(1); });
  key(Qt::Key_R, [this] { resetCamera(OrbitCamera::StandardView::side); });
  key(Qt::Key_1, [this] { resetCamera(OrbitCamera::StandardView::probe_axis); });
  key(Qt::Key_2, [this] { resetCamera(OrbitCamera::StandardView::side); });
  key(Qt::Key_3, [this] { resetCamera(OrbitCamera::StandardView::side_right); });
  key(QKeySequence::Open, [this] {
    const QString path = QFileDialog::getExistingDirectory(this, "Open a study folder");
    if (!path.isEmpty()) openPath(path);
  });
  key(QKeySequence(Qt::CTRL | Qt::Key_Q), [this] { close(); });
  key(Qt::Key_F1, [this] {
    help_ = !help_;
    for (ViewPanel* p : panels_) p->canvas()->setHelpVisible(help_ && p == panels_[0]);
  });
}

void MainWindow::setSource(std::shared_ptr<const StudySource> source) {
  service_.setSource(source);
  const bool rect = source->kind() == StudySource::Kind::vti;
  if (rect && mapping_dock_->mip()) mapping_dock_->setMapping(mapping_dock_->mapping(), false);
  mapping_dock_->setEnabled(!rect);
  // The methods this study offers; specs that do not belong to it fall back to the defaults.
  for (int i = 0; i < kMaxPanels; ++i) {
    for (bool mip : {false, true}) {
      std::string& spec = (mip ? mip_specs_ : composite_specs_)[static_cast<std::size_t>(i)];
      try {
        if (spec.empty()) throw InputError("none");
        (void)parse_view_method(spec, source->grid_kind(), mip);
      } catch (const InputError&) {
        const std::vector<std::string> names = view_method_names(source->grid_kind(), mip);
        if (names.empty()) continue;
        static const std::array<const char*, kMaxPanels> composite = {"cylcp", "splat", "cylpc",
                                                                      "cylaeb"};
        static const std::array<const char*, kMaxPanels> rectilinear = {"cp", "pc", "aeb", "ftb"};
        spec = mip    ? names[static_cast<std::size_t>(i) % names.size()]
               : rect ? rectilinear[static_cast<std::size_t>(i)]
                      : composite[static_cast<std::size_t>(i)];
      }
    }
  }
  const QSize size = renderSize(0);
  const double aspect = static_cast<double>(size.width()) / size.height();
  OrbitCamera start =
      OrbitCamera::standard(OrbitCamera::StandardView::side, source->bounds(), aspect);
  if (!initial_camera_.empty()) {
    start = OrbitCamera::from(app::comparison_camera(initial_camera_, source->bounds(), aspect));
    initial_camera_.clear();
  }
  cameras_.fill(start);
  // The cut-away is the study's: a new one starts whole (or with --crop/--clip, the first).
  cut_dock_->setCutAway(CutAway::from_region(source->bounds(), initial_clip_));
  if (initial_clip_.active()) cut_dock_->raise();  // started with one: show it
  initial_clip_ = {};
  if (ortho_action_->isChecked())
    for (OrbitCamera& c : cameras_) c.set_orthographic(true);
  for (ViewPanel* p : panels_) {
    p->canvas()->clearImage();
  }
  shown_final_.fill(false);
  timeline_.setPhaseCount(source->phase_count());
  // The acquisition's rate, unless the user's saved rate says otherwise.
  if (source->frame_rate() && !saved_fps_) timeline_.setFps(*source->frame_rate());
  if (initial_phase_) {
    timeline_.setPhase(*initial_phase_);
    initial_phase_.reset();
  }
  timeline_bar_->setPhaseTimes([source](int k) { return source->phase_time_s(k); });
  ekg_strip_->setStrip(source->ekg());
  ekg_strip_->setPhase(timeline_.phase());
  ++measuring_;  // a measurement of the previous study is not this one's
  volume_plot_->setMessage("Measure ▸ Cavity volumes and EF");
  // --error-view: the views the first study opens with (the kind left out: the width for a
  // certified method, else the difference to the reference).
  for (const auto& [i, kind] : initial_views_) {
    if (i < 0 || i >= kMaxPanels) continue;
    PanelView view = PanelView::difference;
    if (kind) {
      view = *kind;
    } else {
      try {
        const std::string& spec =
            (mapping_dock_->mip() ? mip_specs_ : composite_specs_)[static_cast<std::size_t>(i)];
        if (parse_view_method(spec, source->grid_kind(), mapping_dock_->mip())
                .first->info()
                .certified)
          view = PanelView::width;
      } catch (const InputError&) {
      }
    }
    panels_[static_cast<std::size_t>(i)]->setView(view);
  }
  initial_views_.clear();
  hover_readout_.reset();
  applyMode();
  updateTitle();
  updateStatus();
  panels_[0]->canvas()->setFocus();
  emit sourceChanged();
}

void MainWindow::openPath(const QString& path) {
  const std::uint64_t request = ++opening_;
  statusBar()->showMessage("opening " + path + " ...");
  QPointer<MainWindow> self(this);
  QThreadPool::globalInstance()->start([self, path, request] {
    std::shared_ptr<const StudySource> source;
    QString problem;
    try {
      source = StudySource::open(path.toStdString());
    } catch (const std::exception& e) {
      problem = QString::fromStdString(e.what());
    }
    QMetaObject::invokeMethod(
        qApp,
        [self, source, problem, path, request] {
          if (!self || request != self->opening_) return;  // closed, or a newer open asked
          self->statusBar()->clearMessage();
          if (!source) {
            auto* box =
                new QMessageBox(QMessageBox::Warning, "echo4d: cannot open",
                                "Cannot open " + path + "\n\n" + problem, QMessageBox::Ok, self);
            box->setObjectName("openError");
            box->setAttribute(Qt::WA_DeleteOnClose);
            box->open();
            emit self->openFailed(problem);
            return;
          }
          self->setSource(source);
          self->addRecent(path);
        },
        Qt::QueuedConnection);
  });
}

void MainWindow::measureVolumes() {
  const std::shared_ptr<const StudySource> source = service_.source();
  volume_dock_->show();
  if (!source) {
    volume_plot_->setMessage("Open a study first");
    return;
  }
  if (source->grid_kind() != methods::GridKind::cylindrical) {
    volume_plot_->setMessage("Cavity volumes need a cylindrical study (a .vti has none)");
    return;
  }
  volume_plot_->setMessage("measuring " + QString::number(source->phase_count()) + " phases ...");
  const std::uint64_t request = ++measuring_;
  QPointer<MainWindow> self(this);
  // The volumes are independent of the view: one background task, never the GUI thread.
  QThreadPool::globalInstance()->start([self, source, request] {
    std::vector<double> volumes;
    std::optional<measure::EjectionFraction> ef;
    QString problem;
    try {
      for (int k = 0; k < source->phase_count(); ++k) {
        const grid::CylindricalVolume& v = source->echo(k);
        volumes.push_back(measure::measure_cavity(v, 0, measure::kDefaultCavityLevel,
                                                  measure::default_seed_mm(v.grid()))
                              .volume_ml);
      }
      ef = measure::ejection_fraction(volumes);
    } catch (const std::exception& e) {
      problem = QString::fromStdString(e.what());
    }
    QMetaObject::invokeMethod(
        qApp,
        [self, volumes, ef, problem, request] {
          if (!self || request != self->measuring_) return;  // closed, or a newer request
          if (ef)
            self->volume_plot_->setVolumes(volumes, *ef);
          else
            self->volume_plot_->setMessage("No cavity volume: " + problem);
          self->volume_plot_->setCurrentPhase(self->timeline_.phase());
          emit self->volumesMeasured();
        },
        Qt::QueuedConnection);
  });
}

void MainWindow::setLayoutGrid(int rows, int columns) {
  rows_ = std::clamp(rows, 1, 2);
  columns_ = std::clamp(columns, 1, 2);
  if (rows_ == 2) columns_ = 2;  // 1x1, 1x2, 2x2
  for (int i = 0; i < kMaxPanels; ++i) {
    ViewPanel* p = panels_[static_cast<std::size_t>(i)];
    grid_->removeWidget(p);
    const bool visible = i < rows_ * columns_;
    p->setVisible(visible);
    if (visible) grid_->addWidget(p, i / columns_, i % columns_);
  }
  if (QAction* a = findChild<QAction*>(QString("layout%1x%2").arg(rows_).arg(columns_)))
    a->setChecked(true);
  for (int i = panelCount(); i < kMaxPanels; ++i) service_.cancel(i);
  if (service_.source()) refresh(Change::settled);
}

void MainWindow::setCameraLinked(bool linked) {
  linked_ = linked;
  if (link_action_) link_action_->setChecked(linked);
  if (linked) {
    cameras_.fill(cameras_[0]);
    refresh(Change::settled);
  }
}

QSize MainWindow::renderSize(int i) const {
  if (fixed_size_) return *fixed_size_;
  const QSize s = panels_[static_cast<std::size_t>(i)]->canvas()->size();
  return QSize(std::max(16, s.width()), std::max(16, s.height()));
}

ViewSpec MainWindow::viewFor(int i, int phase) const {
  ViewSpec v;
  v.phase = phase;
  v.mip = mapping_dock_->mip();
  v.method = (v.mip ? mip_specs_ : composite_specs_)[static_cast<std::size_t>(i)];
  v.mapping = mapping_dock_->mapping();
  const QSize size = renderSize(i);
  v.width = size.width();
  v.height = size.height();
  v.camera = cameras_[static_cast<std::size_t>(i)].text();
  v.clip = cut_dock_->cutAway().region();
  return v;
}

std::string MainWindow::refusal(const ViewSpec& view) const {
  return service_.source() ? cut_away_refusal(view, service_.source()->grid_kind()) : std::string();
}

void MainWindow::applyMode() {
  if (!service_.source()) return;
  const bool mip = mapping_dock_->mip();
  const std::vector<std::string> names = view_method_names(service_.source()->grid_kind(), mip);
  for (int i = 0; i < kMaxPanels; ++i) {
    ViewPanel* p = panels_[static_cast<std::size_t>(i)];
    p->setMethods(names);
    p->setSpec((mip ? mip_specs_ : composite_specs_)[static_cast<std::size_t>(i)]);
  }
  refresh(Change::settled);
}

void MainWindow::refresh(Change change) {
  if (!service_.source()) return;
  const int phase = timeline_.phase();
  bool noticed = false;
  for (int i = 0; i < panelCount(); ++i) {
    const auto slot = static_cast<std::size_t>(i);
    const ViewSpec view = viewFor(i, phase);
    ViewCanvas* canvas = panels_[slot]->canvas();
    if (const std::string why = refusal(view); !why.empty()) {
      // Its method would render the whole volume: the reason instead of a misleading image.
      service_.cancel(i);
      shown_final_[slot] = false;
      if (canvas->notice().toStdString() != why) canvas->setNotice(QString::fromStdString(why));
      noticed = true;
      continue;
    }
    const std::shared_ptr<const ViewImage>& shown = canvas->image();
    if (shown_final_[slot] && shown && shown->view.key() == view.key()) continue;
    shown_final_[slot] = false;
    // A quick preview at reduced size first, unless the final is in the cache: while the view
    // moves it is all the panel gets (the final follows once the view settles); otherwise the
    // final is queued right behind it.
    const bool cached = service_.cache().contains(view.key());
    if (!cached) {
      ViewSpec preview = view;
      preview.method = preview_spec(*service_.source(), view.mip);
      // A quick method that ignores the cut-away would preview the whole volume: the panel's
      // own method then, at the preview's size.
      if (!refusal(preview).empty()) preview.method = view.method;
      preview.width = std::max(8, view.width / kPreviewDivisor);
      preview.height = std::max(8, view.height / kPreviewDivisor);
      service_.submit(i, preview, Stage::preview, RenderService::Priority::preview);
    }
    if (change == Change::interactive)
      service_.cancel(i, RenderService::Priority::visible);
    else
      requestFinal(i);
  }
  if (change == Change::interactive) settle_.start();
  updateStatus();
  // A notice is final too: the last panel to settle may be one that shows no image.
  if (noticed && allFinal()) emit allPanelsFinal();
}

void MainWindow::requestFinal(int i) {
  service_.submit(i, viewFor(i, timeline_.phase()), Stage::final, RenderService::Priority::visible);
}

void MainWindow::onImage(int slot, quint64 ticket, const std::shared_ptr<const ViewImage>& image,
                         Stage stage) {
  if (slot < 0 || slot >= panelCount()) return;
  const auto s = static_cast<std::size_t>(slot);
  const ViewSpec current = viewFor(slot, timeline_.phase());
  ViewCanvas* canvas = panels_[s]->canvas();
  if (!refusal(current).empty()) return;  // it shows why it has no image
  if (stage == Stage::preview) {
    // A preview stands in only until the panel's final image for the current view lands. One
    // of a camera the view has just left is still shown (it is newer than the last shown, and a
    // moving view is better served by a slightly stale frame than by none).
    if (shown_final_[s] || ticket <= last_preview_[s] || image->view.phase != current.phase ||
        image->view.mip != current.mip ||
        image->view.width != std::max(8, current.width / kPreviewDivisor) ||
        image->view.height != std::max(8, current.height / kPreviewDivisor))
      return;
    last_preview_[s] = ticket;
    canvas->setImage(image, stage, 0);
  } else {
    if (image->view.key() != current.key()) {
      timeline_.readinessChanged();  // a prefetched phase landed in the cache
      return;
    }
    canvas->setImage(image, stage, 0);
    shown_final_[s] = stage == Stage::final;
  }
  updateWhite();
  updateStatus();
  timeline_.readinessChanged();
  if (allFinal()) emit allPanelsFinal();
}

int MainWindow::referencePanel() const {
  if (reference_ >= 0 && reference_ < panelCount()) return reference_;
  for (int i = 0; i < panelCount(); ++i) {
    const auto& img = panels_[static_cast<std::size_t>(i)]->canvas()->image();
    if (img && img->certified) return i;
  }
  return 0;
}

void MainWindow::setReferencePanel(int i) {
  reference_ = i >= 0 && i < kMaxPanels ? i : -1;
  updateWhite();
}

void MainWindow::setPanelView(int i, PanelView view) {
  panels_[static_cast<std::size_t>(i)]->setView(view);
  updateErrorViews();
}

// One white for every panel: the brightest pixel of the reference panel's image (the one
// marked, else the first certified panel's: the comparison's reference rule), so equal greys are
// equal intensities and the panels' pixels are the comparison's PNG pixels.
void MainWindow::updateWhite() {
  const int reference = referencePanel();
  for (int i = 0; i < kMaxPanels; ++i)
    panels_[static_cast<std::size_t>(i)]->setReferenceShown(i == reference);
  const auto& ref = panels_[static_cast<std::size_t>(reference)]->canvas()->image();
  for (int i = 0; i < panelCount(); ++i) {
    ViewCanvas* c = panels_[static_cast<std::size_t>(i)]->canvas();
    if (!c->image()) continue;
    // A preview, or a panel whose reference is not there yet, shows against its own brightest.
    const bool same_view =
        ref && ref->view.phase == c->image()->view.phase &&
        ref->view.camera == c->image()->view.camera && c->stage() != Stage::preview &&
        panels_[static_cast<std::size_t>(reference)]->canvas()->stage() != Stage::preview;
    c->setWhite(same_view ? ref->brightest : c->image()->brightest);
  }
  updateErrorViews();
}

namespace {

// Whether two images show the same view but for the method (the same pixels of the same rays).
bool same_view_but_method(const ViewSpec& a, const ViewSpec& b) {
  ViewSpec v = a;
  v.method = b.method;
  v.rel_tol = b.rel_tol;
  return v.key() == b.key();
}

}  // namespace

// Each panel's error view from the images on screen. On the GUI thread on purpose: the inputs
// are two finished images at panel size and the work is one pass over their pixels plus an
// nth_element (a millisecond or two at 512 × 512, about what converting the image to grey
// costs), done once per new image, reference or grey scale — not a render.
void MainWindow::updateErrorViews() {
  const int reference = referencePanel();
  const ViewCanvas* ref_canvas = panels_[static_cast<std::size_t>(reference)]->canvas();
  const std::shared_ptr<const ViewImage>& ref = ref_canvas->image();
  for (int i = 0; i < kMaxPanels; ++i) {
    const auto slot = static_cast<std::size_t>(i);
    ViewCanvas* c = panels_[slot]->canvas();
    const PanelView kind = panels_[slot]->view();
    const std::shared_ptr<const ViewImage>& img = c->image();
    ErrorState& state = errors_[slot];
    if (kind == PanelView::image || i >= panelCount()) {
      state = {};
      c->setErrorField(nullptr, {});
      continue;
    }
    const QString name = kind == PanelView::width ? "width" : "|this - ref|";
    QString why;
    if (!img)
      why = "no image";
    else if (c->stage() == Stage::preview)
      why = "waiting for the final image";
    else if (kind == PanelView::width &&
             !(img->certified && img->image.has_layer("lower") && img->image.has_layer("upper")))
      why = "uncertified, no interval";
    else if (kind == PanelView::difference && (!ref || ref_canvas->stage() == Stage::preview ||
                                               !same_view_but_method(img->view, ref->view)))
      why = QString("waiting for the reference's image (panel %1)").arg(reference + 1);
    if (!why.isEmpty()) {
      state = {};
      c->setErrorField(nullptr, name + ": " + why);
      continue;
    }
    const double grey = grey_level(c->white());
    const bool current = state.field && state.kind == kind && state.image.lock() == img &&
                         state.grey == grey &&
                         (kind == PanelView::width || state.reference.lock() == ref);
    if (!current) {
      state.image = img;
      state.reference = ref;
      state.kind = kind;
      state.grey = grey;
      state.field = std::make_shared<const ErrorField>(
          kind == PanelView::width ? width_field(img->image, grey)
                                   : difference_field(img->image, ref->image, grey));
    }
    const QString of = kind == PanelView::difference && i == reference
                           ? QString(" (the reference itself)")
                           : QString(" (reference: panel %1)").arg(reference + 1);
    c->setErrorField(state.field, QString("%1: max %2 grey, p99 %3 grey%4")
                                      .arg(name)
                                      .arg(state.field->max, 0, 'g', 4)
                                      .arg(state.field->p99, 0, 'g', 4)
                                      .arg(of));
  }
}

bool MainWindow::allFinal() const {
  if (!service_.source()) return false;
  for (int i = 0; i < panelCount(); ++i) {
    const auto s = static_cast<std::size_t>(i);
    const auto& img = panels_[s]->canvas()->image();
    const ViewSpec view = viewFor(i, timeline_.phase());
    if (!refusal(view).empty()) continue;  // shows its notice: nothing more will come
    if (!shown_final_[s] || !img || img->view.key() != view.key()) return false;
  }
  return true;
}

void MainWindow::onPhaseChanged(int) {
  volume_plot_->setCurrentPhase(timeline_.phase());
  ekg_strip_->setPhase(timeline_.phase());
  if (timeline_.playing() && timeline_.mode() == Timeline::Mode::real_time) {
    // Real time: show what the cache has and keep the last image otherwise (a visible render
    // would be cancelled by the next tick before it finished; the prefetch fills the cache).
    for (int i = 0; i < panelCount(); ++i) {
      const ViewSpec view = viewFor(i, timeline_.phase());
      if (std::shared_ptr<const ViewImage> hit = service_.cache().find(view.key())) {
        panels_[static_cast<std::size_t>(i)]->canvas()->setImage(hit, Stage::final, 0);
        shown_final_[static_cast<std::size_t>(i)] = true;
      }
    }
    updateWhite();
  } else {
    refresh(Change::settled);
  }
  timeline_bar_->refresh();
}

void MainWindow::onPhaseWanted(int phase) {
  for (int i = 0; i < panelCount(); ++i) {
    const ViewSpec view = viewFor(i, phase);
    if (service_.cache().contains(view.key()) || !refusal(view).empty()) continue;
    // One prefetch per panel at a time, so the clock's next wish never cancels the last.
    if (service_.pending(i, RenderService::Priority::prefetch) > 0) continue;
    service_.submit(i, view, Stage::final, RenderService::Priority::prefetch);
  }
}

void MainWindow::changeCamera(int i, const std::function<void(OrbitCamera&)>& change) {
  if (!service_.source()) return;
  if (linked_) {
    change(cameras_[0]);
    cameras_.fill(cameras_[0]);
  } else {
    change(cameras_[static_cast<std::size_t>(i)]);
  }
  refresh(Change::interactive);
}

void MainWindow::orbitCamera(int i, double dx, double dy) {
  // Half a degree per pixel: a drag across a 512-pixel panel turns the heart about 250°.
  changeCamera(i, [&](OrbitCamera& cam) { cam.orbit(0.5 * dx, 0.5 * dy); });
}

void MainWindow::resetCamera(OrbitCamera::StandardView view) {
  if (!service_.source()) return;
  const QSize size = renderSize(0);
  OrbitCamera c = OrbitCamera::standard(view, service_.source()->bounds(),
                                        static_cast<double>(size.width()) / size.height());
  c.set_orthographic(ortho_action_->isChecked());
  cameras_.fill(c);
  refresh(Change::settled);
}

void MainWindow::showHover(int i, int x, int y) {
  const ViewCanvas* c = panels_[static_cast<std::size_t>(i)]->canvas();
  const auto& img = c->image();
  if (x < 0 || !img || x >= img->image.width() || y >= img->image.height()) {
    hover_->clear();
    hover_readout_.reset();
    return;
  }
  // In grey levels of the scale the panel is shown at (the reference's brightest / 255, or its
  // own while the reference is not there), and raw; the error where the error view shows one.
  const ErrorField* field = c->errorField().get();
  if (field && (field->width != img->image.width() || field->height != img->image.height()))
    field = nullptr;
  hover_readout_ = read_pixel(img->image, x, y, grey_level(c->white()), field);
  hover_->setText(QString("panel %1 ").arg(i + 1) +
                  QString::fromStdString(readout_text(*hover_readout_)));
}

QString MainWindow::statusText() const {
  const auto& source = service_.source();
  if (!source) return "no study open";
  const double megabytes =
      static_cast<double>(service_.cache().bytes() + service_.sceneBytes() + source->bytes()) /
      (1024.0 * 1024.0);
  return QString("%1   %2 phases   %3   memory %4 MiB (images %5 MiB of %6)")
      .arg(QString::fromStdString(source->name()))
      .arg(source->phase_count())
      .arg(QString::fromStdString(source->grid_text()))
      .arg(megabytes, 0, 'f', 1)
      .arg(static_cast<double>(service_.cache().bytes()) / (1024.0 * 1024.0), 0, 'f', 1)
      .arg(static_cast<double>(service_.cache().capacity()) / (1024.0 * 1024.0), 0, 'f', 0);
}

void MainWindow::updateStatus() {
  status_->setText(statusText());
}

void MainWindow::updateTitle() {
  const auto& source = service_.source();
  setWindowTitle(source
                     ? QString::fromUtf8("echo4d \u2014 ") + QString::fromStdString(source->name())
                     : QString("echo4d"));
}

void MainWindow::addRecent(const QString& path) {
  recent_.removeAll(path);
  recent_.prepend(path);
  while (recent_.size() > kRecentCount) recent_.removeLast();
  rebuildRecentMenu();
  saveSettings();
}

void MainWindow::rebuildRecentMenu() {
  recent_menu_->clear();
  for (const QString& path : recent_)
    recent_menu_->addAction(path, this, [this, path] { openPath(path); });
  recent_menu_->setEnabled(!recent_.isEmpty());
}

void MainWindow::loadSettings(const WindowSetup& setup) {
  if (!use_settings_) {
    rebuildRecentMenu();
    return;
  }
  QSettings s;
  restoreGeometry(s.value("window/geometry").toByteArray());
  restoreState(s.value("window/state").toByteArray());
  const QString layout = s.value("view/layout", "1x2").toString();
  if (layout.size() == 3) {
    rows_ = layout[0].digitValue();
    columns_ = layout[2].digitValue();
  }
  const QStringList methods = s.value("view/methods").toStringList();
  for (int i = 0; i < methods.size() && i < kMaxPanels; ++i)
    composite_specs_[static_cast<std::size_t>(i)] = methods[i].toStdString();
  const QStringList mip_methods = s.value("view/mip_methods").toStringList();
  for (int i = 0; i < mip_methods.size() && i < kMaxPanels; ++i)
    mip_specs_[static_cast<std::size_t>(i)] = mip_methods[i].toStdString();
  if (s.contains("playback/fps")) {
    saved_fps_ = true;
    timeline_.setFps(s.value("playback/fps").toDouble());
  }
  if (!setup.mapping && s.contains("classification/mapping")) {
    try {
      recon::EchoMapping m = recon::EchoMapping::preset("myocardium");
      m.apply(s.value("classification/mapping").toString().toStdString());
      mapping_dock_->setMapping(m, s.value("classification/mip", false).toBool());
    } catch (const InputError&) {
      // A settings file from another version: keep the defaults.
    }
  }
  service_.setCacheCapacity(
      static_cast<std::size_t>(s.value("cache/bytes", 1024.0 * 1024 * 1024).toDouble()));
  recent_ = s.value("file/recent").toStringList();
  rebuildRecentMenu();
}

void MainWindow::saveSettings() const {
  if (!use_settings_) return;
  QSettings s;
  s.setValue("window/geometry", saveGeometry());
  s.setValue("window/state", saveState());
  s.setValue("view/layout", QString("%1x%2").arg(rows_).arg(columns_));
  QStringList methods, mip_methods;
  for (const std::string& m : composite_specs_) methods << QString::fromStdString(m);
  for (const std::string& m : mip_specs_) mip_methods << QString::fromStdString(m);
  s.setValue("view/methods", methods);
  s.setValue("view/mip_methods", mip_methods);
  s.setValue("playback/fps", timeline_.fps());
  s.setValue("classification/mapping",
             QString::fromStdString(mapping_spec(mapping_dock_->mapping())));
  s.setValue("classification/mip", mapping_dock_->mip());
  s.setValue("cache/bytes", static_cast<double>(service_.cache().capacity()));
  s.setValue("file/recent", recent_);
}

void MainWindow::closeEvent(QCloseEvent* event) {
  saveSettings();
  service_.cancelAll();
  event->accept();
}

void MainWindow::dragEnterEvent(QDragEnterEvent* event) {
  if (event->mimeData()->hasUrls()) event->acceptProposedAction();
}

void MainWindow::dropEvent(QDropEvent* event) {
  const QList<QUrl> urls = event->mimeData()->urls();
  if (!urls.isEmpty() && urls.first().isLocalFile()) openPath(urls.first().toLocalFile());
}

}  // namespace echo4d::workstation
