#include "app/workstation/ui/controls.h"

#include <QFormLayout>
#include <QHBoxLayout>

#include "render/util/error.h"

namespace echo4d::workstation {

namespace {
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

}  // namespace echo4d::workstation
