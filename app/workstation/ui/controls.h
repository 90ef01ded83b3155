// The window's control strips: the timeline bar (phase slider labelled with the phase and its
// time in the cycle, play / pause, loop, rate, playback mode) bound to a Timeline, the
// classification dock (the echo-mapping presets and the controls of `--mapping`, MIP mode), and
// the cut-away dock (the study's crop box and clip plane, a CutAway).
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
#include <array>
#include <functional>

#include "app/workstation/core/cut_away.h"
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

// The cut-away: six crop sliders (x, y, z min and max, over the volume's bounds, in mm), the
// clip plane (on/off, normal nx, ny, nz, offset d, and its depth past the volume's centre),
// "Clip to view plane" and "Reset cut-away". The dock holds the CutAway; the window reads it
// for every panel's view.
class CutAwayDock : public QDockWidget {
  Q_OBJECT

 public:
  static constexpr int kCropSteps = 200;     // slider positions across each axis of the bounds
  static constexpr double kDepthStep = 0.1;  // mm per depth-slider position

  explicit CutAwayDock(QWidget* parent = nullptr);
  // Shows `cut` (the sliders range over its bounds). Emits nothing.
  void setCutAway(const CutAway& cut);
  const CutAway& cutAway() const { return cut_; }
  // Where "Clip to view plane" looks along (the window's first panel's view direction).
  void setViewDirection(std::function<Eigen::Vector3d()> direction) {
    view_direction_ = std::move(direction);
  }
  // The actions (the buttons, and the window's View menu): the plane normal to the view,
  // through the point the depth slider says; the whole volume, no plane.
  void clipToViewPlane();
  void reset();

  // axis 0..2 (x, y, z); max: the upper face.
  QSlider* cropSlider(int axis, bool max) const {
    return crop_[static_cast<std::size_t>(2 * axis + max)];
  }
  QCheckBox* planeBox() const { return plane_on_; }
  QSlider* depthSlider() const { return depth_; }
  QLineEdit* normalEdit() const { return normal_; }
  QDoubleSpinBox* offsetBox() const { return offset_; }

 signals:
  // The cut-away changed; `dragging` while a slider is held (previews), false once it is let
  // go or for any other control (finals).
  void cutAwayChanged(bool dragging);

 private:
  double cropValue(int axis, int position) const;
  void readCrop(int axis, bool max);
  void readNormal();
  void showState();
  void changed();
  CutAway cut_;
  std::array<QSlider*, 6> crop_{};
  std::array<QLabel*, 6> crop_text_{};
  QCheckBox* plane_on_;
  QLineEdit* normal_;
  QDoubleSpinBox* offset_;
  QSlider* depth_;
  QLabel* depth_text_;
  QLabel* state_;
  std::function<Eigen::Vector3d()> view_direction_;
  bool updating_ = false;
};

}  // namespace echo4d::workstation
