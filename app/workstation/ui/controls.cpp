#include "app/workstation/ui/controls.h"

#include <QFormLayout>
#include <QGridLayout>
#include <QGroupBox>
#include <QHBoxLayout>
#include <QVBoxLayout>
#include <algorithm>
#include <cmath>

#include "render/util/error.h"

namespace echo4d::workstation {

namespace {
const char* const kNormalHelp =
    "the clip plane's normal n, x,y,z in the world frame (need not be unit length); the plane "
    "keeps n.x <= d";
const char* const kLightHelp =
    "towards the light, x,y,z (object: world coordinates; viewer: x right, y up, z towards you, "
    "so 0,0,1 is a headlight)";
}  // namespace

TimelineBar::TimelineBar(Timeline* timeline, QWidget* parent)
    : QWidget(parent), timeline_(timeline) {
  auto* row = new QHBoxLayout(this);
  row->setContentsMargins(6, 2, 6, 2);
  play_ = new QPushButton("Play", this);
  play_->setObjectName("play");
  play_->setFocusPolicy(Qt::NoFocus);  // Space belongs to the window's shortcut
  slider_ = new QSlider(Qt::Horizontal, this);
  slider_->setObjectName("phaseSlider");
  slider_->setFocusPolicy(Qt::NoFocus);  // Left/Right belong to the window's shortcuts
  slider_->setTickPosition(QSlider::TicksBelow);
  label_ = new QLabel(this);
  label_->setMinimumWidth(180);
  loop_ = new QCheckBox("loop", this);
  loop_->setFocusPolicy(Qt::NoFocus);
  fps_ = new QDoubleSpinBox(this);
  fps_->setObjectName("fps");
  fps_->setRange(0.1, 120);
  fps_->setDecimals(1);
  fps_->setSuffix(" fps");
  fps_->setFocusPolicy(Qt::ClickFocus);  // digits typed elsewhere are the views' keys 1-3
  mode_ = new QComboBox(this);
  mode_->setFocusPolicy(Qt::NoFocus);
  mode_->addItem("every phase");
  mode_->addItem("real time");
  mode_->setToolTip(
      "every phase: each phase is shown in order, waiting for its images; real time: the "
      "wall-clock rate is kept and phases whose images are not ready are skipped");
  row->addWidget(play_);
  row->addWidget(slider_, 1);
  row->addWidget(label_);
  row->addWidget(loop_);
  row->addWidget(fps_);
  row->addWidget(mode_);

  connect(play_, &QPushButton::clicked, timeline_, &Timeline::togglePlay);
  connect(slider_, &QSlider::valueChanged, timeline_, [this](int v) {
    if (v != timeline_->phase()) timeline_->setPhase(v);
  });
  connect(loop_, &QCheckBox::toggled, timeline_, &Timeline::setLoop);
  connect(fps_, &QDoubleSpinBox::valueChanged, timeline_, &Timeline::setFps);
  connect(mode_, &QComboBox::currentIndexChanged, timeline_, [this](int i) {
    timeline_->setMode(i == 0 ? Timeline::Mode::every_phase : Timeline::Mode::real_time);
  });
  connect(timeline_, &Timeline::phaseChanged, this, [this] { refresh(); });
  connect(timeline_, &Timeline::playingChanged, this, [this] { refresh(); });
  refresh();
}

void TimelineBar::refresh() {
  const QSignalBlocker b1(slider_), b2(loop_), b3(fps_), b4(mode_);
  slider_->setRange(0, timeline_->phaseCount() - 1);
  slider_->setValue(timeline_->phase());
  loop_->setChecked(timeline_->loop());
  fps_->setValue(timeline_->fps());
  mode_->setCurrentIndex(timeline_->mode() == Timeline::Mode::every_phase ? 0 : 1);
  play_->setText(timeline_->playing() ? "Pause" : "Play");
  QString text =
      QString("phase %1 (0-%2)").arg(timeline_->phase()).arg(timeline_->phaseCount() - 1);
  if (time_of_)
    if (const std::optional<double> t = time_of_(timeline_->phase()))
      text += QString("   %1 ms after R").arg(qRound(*t * 1000.0));
  label_->setText(text);
}

MappingDock::MappingDock(QWidget* parent) : QDockWidget("Classification", parent) {
  setObjectName("classificationDock");
  auto* body = new QWidget(this);
  auto* form = new QFormLayout(body);
  preset_ = new QComboBox(body);
  preset_->setObjectName("preset");
  for (const std::string& name : recon::EchoMapping::preset_names())
    preset_->addItem(QString::fromStdString(name));
  preset_->addItem("custom");
  auto spin = [&](double lo, double hi, double step, int decimals, const char* tip) {
    auto* s = new QDoubleSpinBox(body);
    s->setRange(lo, hi);
    s->setSingleStep(step);
    s->setDecimals(decimals);
    s->setKeyboardTracking(false);  // one re-map per finished value, not per keystroke
    s->setToolTip(tip);
    return s;
  };
  level_ = spin(0, 1, 0.01, 3, "echo level of the surface (intensity 0..1)");
  level_->setObjectName("level");
  shell_ = spin(0.05, 50, 0.25, 2, "Levoy's shell half-width around the level, mm");
  transparency_ = spin(0.001, 0.999, 0.05, 3, "transparency wanted through the thickness");
  thickness_ = spin(0.05, 50, 0.25, 2, "mm");
  smoothing_ = new QSpinBox(body);
  smoothing_->setRange(0, 20);
  smoothing_->setKeyboardTracking(false);
  smoothing_->setToolTip("speckle reduction passes at 0.9 mm (0: off)");
  ambient_ = spin(0, 1, 0.05, 2, "Phong ambient");
  diffuse_ = spin(0, 1, 0.05, 2, "Phong diffuse");
  specular_ = spin(0, 1, 0.05, 2, "Phong specular (a specular term re-maps for every view)");
  shininess_ = spin(1, 256, 1, 0, "Phong shininess exponent of the specular term");
  light_ = new QLineEdit(body);
  light_->setObjectName("light");
  light_->setToolTip(kLightHelp);
  lights_ = new QComboBox(body);
  lights_->addItem("object");
  lights_->addItem("viewer");
  lights_->setToolTip(
      "object: the light is fixed to the heart (one mapping serves every view); viewer: it turns "
      "with the camera (re-mapped for every view)");
  mip_ = new QCheckBox("maximum-intensity projection", body);
  mip_->setObjectName("mip");
  form->addRow("preset", preset_);
  form->addRow("level", level_);
  form->addRow("shell (mm)", shell_);
  form->addRow("transparency", transparency_);
  form->addRow("thickness (mm)", thickness_);
  form->addRow("smoothing", smoothing_);
  form->addRow("ambient", ambient_);
  form->addRow("diffuse", diffuse_);
  form->addRow("specular", specular_);
  form->addRow("shininess", shininess_);
  form->addRow("light x,y,z", light_);
  form->addRow("light fixed to", lights_);
  form->addRow(mip_);
  setWidget(body);
  // Clicked into, not tabbed into: the keyboard belongs to the views' shortcuts.
  for (QWidget* w : body->findChildren<QWidget*>()) w->setFocusPolicy(Qt::ClickFocus);

  connect(preset_, &QComboBox::activated, this, [this](int i) {
    if (preset_->itemText(i) == "custom") return;
    setMapping(recon::EchoMapping::preset(preset_->itemText(i).toStdString()), mip());
    emit mappingChanged();
  });
  for (QDoubleSpinBox* s :
       {level_, shell_, transparency_, thickness_, ambient_, diffuse_, specular_})
    connect(s, &QDoubleSpinBox::valueChanged, this, [this] { readControls(); });
  connect(smoothing_, &QSpinBox::valueChanged, this, [this] { readControls(); });
  connect(lights_, &QComboBox::currentIndexChanged, this, [this] { readControls(); });
  connect(light_, &QLineEdit::editingFinished, this, [this] { readControls(); });
  connect(mip_, &QCheckBox::toggled, this, [this] {
    if (!updating_) emit mappingChanged();
  });
  setMapping(recon::EchoMapping::preset("myocardium"), false);
}

void MappingDock::setMapping(const recon::EchoMapping& mapping, bool mip) {
  updating_ = true;
  mapping_ = mapping;
  level_->setValue(mapping.level);
  shell_->setValue(mapping.shell_width_mm);
  transparency_->setValue(mapping.transparency);
  thickness_->setValue(mapping.thickness_mm);
  smoothing_->setValue(mapping.smoothing_passes);
  ambient_->setValue(mapping.ambient);
  diffuse_->setValue(mapping.diffuse);
  specular_->setValue(mapping.specular);
  shininess_->setValue(mapping.shininess);
  light_->setText(QString("%1,%2,%3")
                      .arg(mapping.light.x(), 0, 'g', 6)
                      .arg(mapping.light.y(), 0, 'g', 6)
                      .arg(mapping.light.z(), 0, 'g', 6));
  light_->setStyleSheet({});
  light_->setToolTip(kLightHelp);
  lights_->setCurrentIndex(mapping.light_frame == recon::LightFrame::object ? 0 : 1);
  mip_->setChecked(mip);
  // The preset whose values these are, else "custom".
  int match = preset_->count() - 1;
  for (int i = 0; i + 1 < preset_->count(); ++i)
    if (recon::EchoMapping::preset(preset_->itemText(i).toStdString()).to_string() ==
        mapping.to_string())
      match = i;
  preset_->setCurrentIndex(match);
  updating_ = false;
}

void MappingDock::readControls() {
  if (updating_) return;
  recon::EchoMapping m = mapping_;
  m.level = level_->value();
  m.shell_width_mm = shell_->value();
  m.transparency = transparency_->value();
  m.thickness_mm = thickness_->value();
  m.smoothing_passes = smoothing_->value();
  m.ambient = ambient_->value();
  m.diffuse = diffuse_->value();
  m.specular = specular_->value();
  m.shininess = shininess_->value();
  m.light_frame =
      lights_->currentIndex() == 0 ? recon::LightFrame::object : recon::LightFrame::viewer;
  try {
    // The light as --mapping reads it (three finite numbers, not all zero).
    m.apply("light=" + light_->text().trimmed().toStdString());
    m.validate();
  } catch (const InputError& e) {
    light_->setStyleSheet("QLineEdit { background: #5a1e1e; }");
    light_->setToolTip(QString::fromStdString(e.what()));
    return;  // the last good mapping stays
  }
  setMapping(m, mip());
  emit mappingChanged();
}

CutAwayDock::CutAwayDock(QWidget* parent) : QDockWidget("Cut-away", parent) {
  setObjectName("cutAwayDock");
  auto* body = new QWidget(this);
  auto* column = new QVBoxLayout(body);
  state_ = new QLabel(body);
  state_->setObjectName("cutAwayState");
  state_->setWordWrap(true);
  column->addWidget(state_);

  auto* crop = new QGroupBox("crop box (mm, world frame)", body);
  auto* grid = new QGridLayout(crop);
  grid->setColumnStretch(1, 1);
  const char* const axes[] = {"x", "y", "z"};
  for (int a = 0; a < 3; ++a) {
    for (bool max : {false, true}) {
      const auto k = static_cast<std::size_t>(2 * a + max);
      auto* slider = new QSlider(Qt::Horizontal, crop);
      slider->setObjectName(QString("crop%1%2").arg(axes[a]).arg(max ? "max" : "min"));
      slider->setRange(0, kCropSteps);
      slider->setFocusPolicy(Qt::NoFocus);  // the arrow keys belong to the timeline
      slider->setToolTip(max ? "the crop box's upper face on this axis (right end: the volume's)"
                             : "the crop box's lower face on this axis (left end: the volume's)");
      crop_[k] = slider;
      crop_text_[k] = new QLabel(crop);
      crop_text_[k]->setMinimumWidth(crop_text_[k]->fontMetrics().horizontalAdvance("-0000.0"));
      crop_text_[k]->setAlignment(Qt::AlignRight | Qt::AlignVCenter);
      const int row = 2 * a + max;
      grid->addWidget(new QLabel(QString("%1 %2").arg(axes[a]).arg(max ? "max" : "min"), crop), row,
                      0);
      grid->addWidget(slider, row, 1);
      grid->addWidget(crop_text_[k], row, 2);
      connect(slider, &QSlider::valueChanged, this, [this, a, max] {
        if (!updating_) readCrop(a, max);
      });
      // Let go: the finals now, not after the settle delay.
      connect(slider, &QSlider::sliderReleased, this, [this] { emit cutAwayChanged(false); });
    }
  }
  column->addWidget(crop);

  auto* plane = new QGroupBox("clip plane", body);
  auto* form = new QFormLayout(plane);
  plane_on_ = new QCheckBox(QString::fromUtf8("keep n\u00b7x \u2264 d"), plane);
  plane_on_->setObjectName("clipPlane");
  plane_on_->setToolTip(
      QString::fromUtf8("cut away the half-space n\u00b7x > d (world frame, mm)"));
  form->addRow(plane_on_);
  // One field, as the classification dock's light: compact, and the normal is one quantity.
  normal_ = new QLineEdit(plane);
  normal_->setObjectName("clipNormal");
  normal_->setToolTip(kNormalHelp);
  form->addRow("normal x,y,z", normal_);
  offset_ = new QDoubleSpinBox(plane);
  offset_->setObjectName("clipOffset");
  offset_->setRange(-1e6, 1e6);
  offset_->setDecimals(3);
  offset_->setSingleStep(1);
  offset_->setKeyboardTracking(false);
  offset_->setToolTip("d, mm (times |n|)");
  form->addRow("offset d", offset_);
  auto* depth_row = new QHBoxLayout();
  depth_ = new QSlider(Qt::Horizontal, plane);
  depth_->setObjectName("clipDepth");
  depth_->setFocusPolicy(Qt::NoFocus);
  depth_->setToolTip(
      "where the plane passes: this far (mm) past the volume's centre, against the normal; with "
      "the normal towards the viewer, how deep the cut goes");
  depth_text_ = new QLabel(plane);
  depth_text_->setMinimumWidth(depth_text_->fontMetrics().horizontalAdvance("-000.0 mm"));
  depth_text_->setAlignment(Qt::AlignRight | Qt::AlignVCenter);
  depth_row->addWidget(depth_, 1);
  depth_row->addWidget(depth_text_);
  form->addRow("depth", depth_row);
  auto* to_view = new QPushButton("Clip to view plane", plane);
  to_view->setObjectName("clipToView");
  to_view->setToolTip(
      "the plane facing the first panel's camera at the depth above: what lies in front of it "
      "is cut away");
  form->addRow(to_view);
  column->addWidget(plane);
  auto* reset_button = new QPushButton("Reset cut-away", body);
  reset_button->setObjectName("resetCutAway");
  reset_button->setToolTip("the whole volume, no plane");
  column->addWidget(reset_button);
  column->addStretch(1);
  setWidget(body);
  for (QWidget* w : body->findChildren<QWidget*>())
    if (w->focusPolicy() != Qt::NoFocus) w->setFocusPolicy(Qt::ClickFocus);

  connect(plane_on_, &QCheckBox::toggled, this, [this](bool on) {
    if (updating_) return;
    cut_.plane_on = on;
    changed();
  });
  connect(normal_, &QLineEdit::editingFinished, this, [this] { readNormal(); });
  connect(offset_, &QDoubleSpinBox::valueChanged, this, [this](double d) {
    if (updating_) return;
    cut_.plane.offset = d;
    changed();
  });
  connect(depth_, &QSlider::valueChanged, this, [this](int position) {
    if (updating_) return;
    cut_.set_plane_depth(position * kDepthStep);
    changed();
  });
  connect(depth_, &QSlider::sliderReleased, this, [this] { emit cutAwayChanged(false); });
  connect(to_view, &QPushButton::clicked, this, [this] { clipToViewPlane(); });
  connect(reset_button, &QPushButton::clicked, this, [this] { reset(); });
  showState();
}

void CutAwayDock::readNormal() {
  // Three finite numbers, not all zero, as --clip takes them; else the last good normal stays.
  const QStringList parts = normal_->text().split(',');
  Eigen::Vector3d n = Eigen::Vector3d::Zero();
  bool good = parts.size() == 3;
  for (int a = 0; good && a < 3; ++a) {
    n[a] = parts[a].trimmed().toDouble(&good);
    good = good && std::isfinite(n[a]) && std::fabs(n[a]) <= 1e100;
  }
  if (!good || n == Eigen::Vector3d::Zero()) {
    normal_->setStyleSheet("QLineEdit { background: #5a1e1e; }");
    normal_->setToolTip(QString("not a normal: three numbers x,y,z, not all zero (") + kNormalHelp +
                        ")");
    return;
  }
  if (n == cut_.plane.normal) {
    showState();
    return;
  }
  cut_.plane.normal = n;
  changed();
}

void CutAwayDock::setCutAway(const CutAway& cut) {
  cut_ = cut;
  showState();
}

void CutAwayDock::clipToViewPlane() {
  const Eigen::Vector3d direction =
      view_direction_ ? view_direction_() : Eigen::Vector3d(-Eigen::Vector3d::UnitZ());
  if (!direction.allFinite() || direction == Eigen::Vector3d::Zero()) return;
  cut_.clip_to_view(direction, depth_->value() * kDepthStep);
  changed();
}

void CutAwayDock::reset() {
  cut_ = CutAway::whole(cut_.bounds);
  changed();
}

double CutAwayDock::cropValue(int axis, int position) const {
  const double lo = cut_.bounds.min()[axis], hi = cut_.bounds.max()[axis];
  // The ends are the bounds exactly, so a slider at its end crops nothing.
  if (position <= 0) return lo;
  if (position >= kCropSteps) return hi;
  return lo + (hi - lo) * position / kCropSteps;
}

void CutAwayDock::readCrop(int axis, bool max) {
  const double v = cropValue(axis, crop_[static_cast<std::size_t>(2 * axis + max)]->value());
  Eigen::Vector3d lo = cut_.crop.min(), hi = cut_.crop.max();
  // The face moved wins: pushed past the other, it takes the other along.
  if (max) {
    hi[axis] = v;
    lo[axis] = std::min(lo[axis], v);
  } else {
    lo[axis] = v;
    hi[axis] = std::max(hi[axis], v);
  }
  cut_.set_crop(Eigen::AlignedBox3d(lo, hi));
  changed();
}

void CutAwayDock::changed() {
  showState();
  bool dragging = depth_->isSliderDown();
  for (QSlider* s : crop_) dragging = dragging || s->isSliderDown();
  emit cutAwayChanged(dragging);
}

void CutAwayDock::showState() {
  updating_ = true;
  const char* const axes[] = {"x", "y", "z"};
  QStringList cropped;
  for (int a = 0; a < 3; ++a) {
    const double lo = cut_.bounds.min()[a], hi = cut_.bounds.max()[a];
    for (bool max : {false, true}) {
      const auto k = static_cast<std::size_t>(2 * a + max);
      const double v = max ? cut_.crop.max()[a] : cut_.crop.min()[a];
      const QSignalBlocker block(crop_[k]);
      crop_[k]->setValue(hi > lo ? static_cast<int>(std::lround((v - lo) / (hi - lo) * kCropSteps))
                                 : (max ? kCropSteps : 0));
      crop_text_[k]->setText(QString::number(v, 'f', 1));
    }
    if (cut_.crop.min()[a] != lo || cut_.crop.max()[a] != hi) cropped << axes[a];
  }
  const QSignalBlocker b1(plane_on_), b2(offset_), b3(depth_);
  plane_on_->setChecked(cut_.plane_on);
  const Eigen::Vector3d& n = cut_.plane.normal;
  normal_->setText(
      QString("%1,%2,%3").arg(n.x(), 0, 'g', 6).arg(n.y(), 0, 'g', 6).arg(n.z(), 0, 'g', 6));
  normal_->setStyleSheet({});
  normal_->setToolTip(kNormalHelp);
  offset_->setValue(cut_.plane.offset);
  const double reach = 0.5 * cut_.bounds.diagonal().norm();
  const int steps = std::max(1, static_cast<int>(std::ceil(reach / kDepthStep)));
  depth_->setRange(-steps, steps);
  const double depth = cut_.plane_depth();
  depth_->setValue(
      static_cast<int>(std::lround(std::clamp(depth / kDepthStep, -1.0 * steps, 1.0 * steps))));
  depth_text_->setText(QString("%1 mm").arg(depth, 0, 'f', 1));
  QStringList parts;
  if (!cropped.isEmpty()) parts << "crop (" + cropped.join(", ") + ")";
  if (cut_.plane_on) parts << "plane";
  state_->setText(parts.isEmpty() ? QString("none: the whole volume")
                                  : "active: " + parts.join(" + ") +
                                        "; methods without cut-away support show none");
  updating_ = false;
}

}  // namespace echo4d::workstation
