// The cavity volume over the cardiac cycle (issue 16): one point per phase, the current phase
// marked, EDV, ESV and EF printed; the same numbers `echo4d volumes` writes (recon/measure). A
// painted plot: a dozen points and two labels need no chart library, and it paints the same under
// the offscreen platform the tests use.
#pragma once

#include <QDockWidget>
#include <QString>
#include <QWidget>
#include <optional>
#include <vector>

#include "recon/measure/cavity.h"

namespace echo4d::workstation {

class VolumePlot : public QWidget {
  Q_OBJECT

 public:
  explicit VolumePlot(QWidget* parent = nullptr);
  // The measured phases (mL, in phase order) and their EDV, ESV and EF.
  void setVolumes(std::vector<double> volumes_ml, const measure::EjectionFraction& ef);
  // Instead of a plot: why there is none ("measuring...", a seed outside the cavity, ...).
  void setMessage(const QString& message);
  void setCurrentPhase(int phase);

  const std::vector<double>& volumes() const { return volumes_; }
  const std::optional<measure::EjectionFraction>& ejectionFraction() const { return ef_; }
  const QString& message() const { return message_; }
  QSize sizeHint() const override { return {320, 180}; }

 protected:
  void paintEvent(QPaintEvent* event) override;

 private:
  std::vector<double> volumes_;
  std::optional<measure::EjectionFraction> ef_;
  QString message_;
  int current_ = 0;
};

}  // namespace echo4d::workstation
