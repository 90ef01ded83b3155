#include "app/workstation/ui/ekg_strip_widget.h"

#include <QMouseEvent>
#include <QPainter>
#include <algorithm>

namespace echo4d::workstation {
namespace {
constexpr int kMargin = 8;  // px either side of the time axis
}

EkgStripWidget::EkgStripWidget(QWidget* parent) : QWidget(parent) {
  setObjectName("ekgStrip");
  setMinimumHeight(40);
  setCursor(Qt::PointingHandCursor);
}

void EkgStripWidget::setStrip(const EkgStrip& strip) {
  strip_ = strip;
  phase_ = std::clamp(phase_, 0, strip_.phases - 1);
  setToolTip(strip_.gated ? "EKG: the R waves of the recording (schematic), rejected beats grey, "
                            "the shown phase's window in every beat; click to select a phase"
                          : "No EKG (phases from the manifest): one cycle, a tick per phase; "
                            "click to select a phase");
  update();
}

void EkgStripWidget::setPhase(int phase) {
  phase_ = std::clamp(phase, 0, strip_.phases - 1);
  update();
}

double EkgStripWidget::xAt(double t) const {
  const double span = strip_.end() - strip_.start();
  return kMargin + (width() - 2 * kMargin) * (t - strip_.start()) / span;
}

double EkgStripWidget::timeAt(double x) const {
  const double span = strip_.end() - strip_.start();
  return strip_.start() + (x - kMargin) * span / std::max(1, width() - 2 * kMargin);
}

void EkgStripWidget::mousePressEvent(QMouseEvent* event) {
  const int k = strip_.phase_at(timeAt(event->position().x()));
  if (k < 0) return;  // a rejected beat, or between phase windows: nothing there to show
  setPhase(k);
  emit phaseClicked(k);
}

void EkgStripWidget::paintEvent(QPaintEvent*) {
  QPainter p(this);
  p.fillRect(rect(), QColor(20, 22, 20));
  const QFontMetrics fm = p.fontMetrics();
  const double top = fm.height() + 2, bottom = height() - 3.0, base = bottom - 6;
  // The current phase's windows first, under the trace.
  for (const auto& [lo, hi] : strip_.windows(phase_)) {
    const double x0 = xAt(lo), x1 = std::max(xAt(hi), x0 + 2);
    p.fillRect(QRectF(x0, top, x1 - x0, bottom - top), QColor(230, 190, 60, 110));
  }
  QString caption;
  if (strip_.gated) {
    int rejected = 0;
    for (std::size_t b = 0; b + 1 < strip_.r_peaks_s.size(); ++b) {
      if (!strip_.beat_rejected[b]) continue;
      ++rejected;
      const double x0 = xAt(strip_.r_peaks_s[b]), x1 = xAt(strip_.r_peaks_s[b + 1]);
      p.fillRect(QRectF(x0, top, x1 - x0, bottom - top), QColor(90, 90, 90, 160));
    }
    p.setPen(QPen(QColor(90, 220, 120), 1.2));
    p.drawLine(QPointF(xAt(strip_.start()), base), QPointF(xAt(strip_.end()), base));
    for (const double r : strip_.r_peaks_s) {
      const double x = xAt(r);
      p.drawLine(QPointF(x - 2, base), QPointF(x, top + 2));
      p.drawLine(QPointF(x, top + 2), QPointF(x + 2, base + 3));
      p.drawLine(QPointF(x + 2, base + 3), QPointF(x + 3, base));
    }
    caption = QString("EKG: %1 beats, %2 rejected   phase %3 = %4 ms after R")
                  .arg(strip_.r_peaks_s.size() - 1)
                  .arg(rejected)
                  .arg(phase_)
                  .arg(1000 * phase_ * strip_.interval_s, 0, 'f', 0);
  } else {
    p.setPen(QColor(150, 150, 150));
    p.drawLine(QPointF(xAt(0), base), QPointF(xAt(1), base));
    for (int k = 0; k < strip_.phases; ++k) {
      const double x = xAt(static_cast<double>(k) / strip_.phases);
      p.drawLine(QPointF(x, base), QPointF(x, k == phase_ ? top : base - 8));
    }
    caption = QString("phase %1 of %2 (no EKG: phases from the manifest, one cycle)")
                  .arg(phase_)
                  .arg(strip_.phases);
  }
  p.setPen(QColor(210, 210, 210));
  p.drawText(QRectF(kMargin, 1, width() - 2 * kMargin, fm.height()), Qt::AlignLeft, caption);
}

}  // namespace echo4d::workstation
