// The EKG strip under the timeline (issue 16): where in the beat the shown phase lies. For an
// EKG-gated study, the recording's R waves on a time axis (drawn as spikes on a baseline: the
// study keeps the R-wave times, not the ECG samples, so the strip is a schematic of the trace),
// rejected beats greyed, and the current phase's window highlighted in every accepted beat; for
// a manifest-gated study, one cycle with a tick per phase. Clicking selects the phase there. A
// painted widget, like the volume plot: a few dozen lines, the same under the offscreen platform.
#pragma once

#include <QWidget>

#include "app/workstation/core/ekg_strip.h"

namespace echo4d::workstation {

class EkgStripWidget : public QWidget {
  Q_OBJECT

 public:
  explicit EkgStripWidget(QWidget* parent = nullptr);
  void setStrip(const EkgStrip& strip);
  const EkgStrip& strip() const { return strip_; }
  int phase() const { return phase_; }

  // The strip's time axis in widget pixels (both ways), for painting, clicks and tests.
  double xAt(double t) const;
  double timeAt(double x) const;
  QSize sizeHint() const override { return {600, 48}; }

 public slots:
  void setPhase(int phase);

 signals:
  void phaseClicked(int phase);

 protected:
  void paintEvent(QPaintEvent* event) override;
  void mousePressEvent(QMouseEvent* event) override;

 private:
  EkgStrip strip_;
  int phase_ = 0;
};

}  // namespace echo4d::workstation
