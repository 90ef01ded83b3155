// The window's two control strips: the timeline bar (phase slider labelled with the phase and
// its time in the cycle, play / pause, loop, rate, playback mode) bound to a Timeline, and the
// classification dock (the echo-mapping presets and the controls of `--mapping`, MIP mode).
#pragma once

#include <QCheckBox>
#include <QComboBox>
#include <QDockWidget>
#include <QDoubleSpinBox>
#include <QLabel>
#include <QLineEdit>
#include <QPushButton>
#include <QSlider>
#include <QSpinBox>
#include <QWidget>
#include <functional>

#include "app/workstation/core/timeline.h"
#include "recon/mapping/echo_mapping.h"

namespace echo4d::workstation {

class TimelineBar : public QWidget {
  Q_OBJECT

 public:
  TimelineBar(Timeline* timeline, QWidget* parent = nullptr);
  // Phase k's time after the R wave, if known (for the label).
  void setPhaseTimes(std::function<std::optional<double>(int)> time_of) {
    time_of_ = std::move(time_of);
    refresh();
  }
  void refresh();
  QSlider* slider() const { return slider_; }

 private:
  Timeline* timeline_;
  QSlider* slider_;
  QLabel* label_;
  QPushButton* play_;
  QCheckBox* loop_;
  QDoubleSpinBox* fps_;
  QComboBox* mode_;
  std::function<std::optional<double>(int)> time_of_;
};

class MappingDock : public QDockWidget {
  Q_OBJECT

 public:
  explicit MappingDock(QWidget* parent = nullptr);
  void setMapping(const recon::EchoMapping& mapping, bool mip);
  const recon::EchoMapping& mapping() const { return mapping_; }
  bool mip() const { return mip_->isChecked(); }
  QComboBox* presetBox() const { return preset_; }
  QCheckBox* mipBox() const { return mip_; }

 signals:
  void mappingChanged();  // mapping or MIP mode (every control change, validated)

 private:
  void readControls();
  recon::EchoMapping mapping_;
  QComboBox* preset_;
  QDoubleSpinBox* level_;
  QDoubleSpinBox* shell_;
  QDoubleSpinBox* transparency_;
  QDoubleSpinBox* thickness_;
  QSpinBox* smoothing_;
  QDoubleSpinBox* ambient_;
  QDoubleSpinBox* diffuse_;
  QDoubleSpinBox* specular_;
  QDoubleSpinBox* shininess_;
  QLineEdit* light_;
  QComboBox* lights_;
  QCheckBox* mip_;
  bool updating_ = false;
};

}  // namespace echo4d::workstation
