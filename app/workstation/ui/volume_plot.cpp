#include "app/workstation/ui/volume_plot.h"

#include <QPainter>
#include <QPainterPath>
#include <algorithm>

namespace echo4d::workstation {

VolumePlot::VolumePlot(QWidget* parent) : QWidget(parent) {
  setObjectName("volumePlot");
  setMinimumSize(240, 140);
  message_ = "Measure ▸ Cavity volumes";
}

void VolumePlot::setVolumes(std::vector<double> volumes_ml, const measure::EjectionFraction& ef) {
  volumes_ = std::move(volumes_ml);
  ef_ = ef;
  message_.clear();
  update();
}

void VolumePlot::setMessage(const QString& message) {
  volumes_.clear();
  ef_.reset();
  message_ = message;
  update();
}

void VolumePlot::setCurrentPhase(int phase) {
  current_ = phase;
  update();
}

void VolumePlot::paintEvent(QPaintEvent*) {
  QPainter p(this);
  p.fillRect(rect(), QColor(24, 24, 28));
  p.setPen(QColor(220, 220, 220));
  if (volumes_.empty() || !ef_) {
    p.drawText(rect(), Qt::AlignCenter | Qt::TextWordWrap, message_);
    return;
  }
  const QFontMetrics fm = p.fontMetrics();
  const int left = fm.horizontalAdvance("000 mL") + 8, right = 10, top = 2 * fm.height() + 4,
            bottom = fm.height() + 8;
  const QRectF area(left, top, std::max(10, width() - left - right),
                    std::max(10, height() - top - bottom));
  // From 0 mL, so the EF reads off the plot as the drop from the top.
  const double v_max = 1.1 * *std::max_element(volumes_.begin(), volumes_.end());
  const int n = static_cast<int>(volumes_.size());
  const auto at = [&](int k) {
    const double x = n > 1 ? area.left() + area.width() * k / (n - 1) : area.center().x();
    return QPointF(x,
                   area.bottom() - area.height() * volumes_[static_cast<std::size_t>(k)] / v_max);
  };
  p.setPen(QColor(90, 90, 100));
  p.drawLine(area.bottomLeft(), area.bottomRight());
  p.drawLine(area.bottomLeft(), area.topLeft());
  p.setPen(QColor(200, 200, 200));
  p.drawText(QRectF(0, area.top() - fm.height() / 2.0, left - 4, fm.height()), Qt::AlignRight,
             QString::number(v_max, 'f', 0) + " mL");
  p.drawText(QRectF(0, area.bottom() - fm.height() / 2.0, left - 4, fm.height()), Qt::AlignRight,
             "0");
  QPainterPath curve(at(0));
  for (int k = 1; k < n; ++k) curve.lineTo(at(k));
  p.setRenderHint(QPainter::Antialiasing);
  p.setPen(QPen(QColor(230, 160, 80), 2));
  p.drawPath(curve);
  for (int k = 0; k < n; ++k) {
    const bool current = k == current_;
    p.setBrush(current ? QColor(255, 255, 255) : QColor(230, 160, 80));
    p.setPen(Qt::NoPen);
    p.drawEllipse(at(k), current ? 5 : 3, current ? 5 : 3);
  }
  // EF first: the number the reader came for, and it must not be the one a narrow dock cuts.
  p.setPen(QColor(220, 220, 220));
  p.drawText(QRectF(4, 2, width() - 8, fm.height()), Qt::AlignLeft,
             QString("EF %1%   EDV %2 mL   ESV %3 mL")
                 .arg(100 * ef_->ef, 0, 'f', 1)
                 .arg(ef_->edv_ml, 0, 'f', 1)
                 .arg(ef_->esv_ml, 0, 'f', 1));
  // Which points they are.
  const auto label = [&](int k, const char* text, bool above) {
    const QPointF q = at(k);
    p.drawText(QRectF(q.x() - 20, above ? q.y() - fm.height() - 4 : q.y() + 4, 40, fm.height()),
               Qt::AlignCenter, text);
  };
  label(ef_->ed_phase, "ED", false);
  label(ef_->es_phase, "ES", false);
  p.drawText(
      QRectF(area.left(), area.bottom() + 4, area.width(), fm.height()), Qt::AlignCenter,
      QString("phase %1: %2 mL")
          .arg(current_)
          .arg(current_ < n ? volumes_[static_cast<std::size_t>(current_)] : 0.0, 0, 'f', 1));
}

}  // namespace echo4d::workstation
