#include "app/workstation/ui/view_panel.h"

#include <QHBoxLayout>
#include <QMouseEvent>
#include <QPainter>
#include <QVBoxLayout>
#include <algorithm>
#include <cstdio>

#include "render/image_io.h"

namespace echo4d::workstation {

ViewCanvas::ViewCanvas(QWidget* parent) : QWidget(parent) {
  setMouseTracking(true);
  setMinimumSize(64, 64);
  setSizePolicy(QSizePolicy::Expanding, QSizePolicy::Expanding);
  setAttribute(Qt::WA_OpaquePaintEvent);
  // The canvas holds the keyboard focus (so Space, Left/Right, R, 1-3 reach the window's
  // shortcuts); the text fields take it only when clicked.
  setFocusPolicy(Qt::StrongFocus);
}

void ViewCanvas::setImage(std::shared_ptr<const ViewImage> image, Stage stage, double white) {
  image_ = std::move(image);
  stage_ = stage;
  white_ = white;
  progress_ = -1;
  error_.clear();
  notice_.clear();
  field_.reset();
  rebuild();
}

void ViewCanvas::setErrorField(std::shared_ptr<const ErrorField> field, const QString& caption) {
  if (field == field_ && caption == field_caption_) return;
  field_ = std::move(field);
  field_caption_ = caption;
  rebuild();
}

void ViewCanvas::setWhite(double white) {
  if (white == white_) return;
  white_ = white;
  rebuild();
}

void ViewCanvas::setProgress(double fraction) {
  progress_ = fraction;
  update();
}

void ViewCanvas::setError(const QString& message) {
  error_ = message;
  progress_ = -1;
  update();
}

void ViewCanvas::clearImage() {
  image_.reset();
  field_.reset();
  displayed_ = QImage();
  progress_ = -1;
  error_.clear();
  notice_.clear();
  update();
}

void ViewCanvas::setNotice(const QString& message) {
  clearImage();
  notice_ = message;
}

void ViewCanvas::setHelpVisible(bool visible) {
  help_ = visible;
  update();
}

void ViewCanvas::rebuild() {
  if (!image_) {
    displayed_ = QImage();
    update();
    return;
  }
  const render::Image& img = image_->image;
  if (field_ && field_->width == img.width() && field_->height == img.height()) {
    // The error view: each value's colour, the colour bar's top the field's maximum.
    const double top = error_scale_top(*field_);
    const std::array<Rgb, 256>& colours = error_colours();
    QImage q(img.width(), img.height(), QImage::Format_RGB32);
    for (int y = 0; y < img.height(); ++y) {
      auto* line = reinterpret_cast<QRgb*>(q.scanLine(y));
      for (int x = 0; x < img.width(); ++x) {
        const Rgb c = colours[static_cast<std::size_t>(error_colour_index(field_->at(x, y), top))];
        line[x] = qRgb(c.r, c.g, c.b);
      }
    }
    displayed_ = std::move(q);
    update();
    return;
  }
  // Playback shows the same few images over and over: each is converted once per white.
  for (const Converted& c : converted_)
    if (c.white == white_ && c.image.lock() == image_) {
      displayed_ = c.grey;
      update();
      return;
    }
  // The same grey levels the comparison's PNG files hold (render::grey_levels).
  const std::vector<unsigned char> grey = render::grey_levels(img, "estimate", white_);
  QImage q(img.width(), img.height(), QImage::Format_Grayscale8);
  for (int y = 0; y < img.height(); ++y)
    std::copy_n(grey.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(img.width()),
                img.width(), q.scanLine(y));
  displayed_ = std::move(q);
  if (stage_ == Stage::final) {
    std::erase_if(converted_, [](const Converted& c) { return c.image.expired(); });
    if (converted_.size() >= kConvertedKept) converted_.pop_front();
    converted_.push_back({image_, white_, displayed_});
  }
  update();
}

QRect ViewCanvas::imageRect() const {
  if (displayed_.isNull()) return {};
  // 1:1 when it fits (the pixels are the file's), else scaled down keeping the aspect; a preview
  // rendered at reduced size is scaled up to the panel.
  QSize size = displayed_.size();
  if (stage_ == Stage::preview) size *= kPreviewDivisor;
  if (size.width() > width() || size.height() > height())
    size.scale(this->size(), Qt::KeepAspectRatio);
  return QRect(QPoint((width() - size.width()) / 2, (height() - size.height()) / 2), size);
}

std::optional<QPoint> ViewCanvas::imagePixel(const QPoint& p) const {
  const QRect r = imageRect();
  if (r.isEmpty() || !r.contains(p)) return {};
  const int x = (p.x() - r.x()) * displayed_.width() / r.width();
  const int y = (p.y() - r.y()) * displayed_.height() / r.height();
  return QPoint(std::clamp(x, 0, displayed_.width() - 1),
                std::clamp(y, 0, displayed_.height() - 1));
}

QString ViewCanvas::label() const {
  if (!image_)
    return !notice_.isEmpty() ? notice_
           : error_.isEmpty() ? QString("waiting for the first image")
                              : error_;
  const ViewImage& v = *image_;
  char line2[160];
  if (v.certified && stage_ != Stage::preview) {
    // The widest certified interval in grey levels of the display (white = 255).
    const double grey = white_ > 0 ? white_ / 255.0 : 1.0;
    std::snprintf(line2, sizeof line2, "%.3f s   certified \u00b1%.3g grey (%s model)", v.seconds,
                  v.stats.widest_error / grey, v.certified_for.c_str());
  } else {
    std::snprintf(line2, sizeof line2, "%.3f s   uncertified", v.seconds);
  }
  QString line3 = stage_name(stage_);
  if (stage_ == Stage::refining && v.pass >= 0) line3 += QString(" (pass %1)").arg(v.pass);
  if (progress_ >= 0) line3 += QString("   rendering %1%").arg(qRound(100 * progress_));
  QString text =
      QString::fromStdString(v.view.method) + "\n" + QString::fromUtf8(line2) + "\n" + line3;
  if (!field_caption_.isEmpty()) text += "\n" + field_caption_;
  if (!error_.isEmpty()) text += "\n" + error_;
  return text;
}

void ViewCanvas::paintEvent(QPaintEvent*) {
  QPainter p(this);
  p.fillRect(rect(), QColor(16, 16, 24));
  if (!displayed_.isNull()) {
    p.setRenderHint(QPainter::SmoothPixmapTransform, stage_ == Stage::preview);
    p.drawImage(imageRect(), displayed_);
  }
  if (!notice_.isEmpty() && !image_) {
    // No image on purpose: the reason, large, where the image would be.
    QFont big = p.font();
    big.setPointSizeF(big.pointSizeF() * 1.3);
    p.setFont(big);
    p.setPen(QColor(255, 220, 120));
    p.drawText(rect().adjusted(12, 12, -12, -12), Qt::AlignCenter | Qt::TextWordWrap, notice_);
  } else {
    // The corner label on a translucent plate, so it reads over any image.
    const QString text = label();
    QFont font = p.font();
    font.setPointSizeF(std::max(7.0, font.pointSizeF() * 0.9));
    p.setFont(font);
    const QRect box = p.fontMetrics()
                          .boundingRect(QRect(0, 0, width() - 16, height()), Qt::TextWordWrap, text)
                          .adjusted(-4, -3, 4, 3)
                          .translated(8, 6);
    p.fillRect(box, QColor(0, 0, 0, 150));
    const bool failed = !error_.isEmpty();
    p.setPen(failed                   ? QColor(255, 120, 110)
             : stage_ == Stage::final ? QColor(170, 240, 170)
                                      : QColor(255, 220, 120));
    p.drawText(box.adjusted(4, 3, -4, -3), Qt::TextWordWrap, text);
    if (field_ && !displayed_.isNull()) paintColourBar(p);
  }
  if (help_) {
    const QString keys =
        "Keys\n"
        "Space   play / pause\n"
        "Left / Right   step one phase\n"
        "R   reset the camera\n"
        "1 / 2 / 3   along the probe axis / side / side at right angles\n"
        "Ctrl+O   open a study    Ctrl+Q   quit\n"
        "F1   this help\n\n"
        "Mouse\n"
        "left drag   orbit      right or middle drag   pan      wheel   zoom";
    const QRect help = rect().adjusted(width() / 10, height() / 5, -width() / 10, -height() / 5);
    p.fillRect(help, QColor(0, 0, 0, 200));
    p.setPen(Qt::white);
    p.drawText(help.adjusted(12, 12, -12, -12), Qt::TextWordWrap, keys);
  }
  p.end();
  emit painted(image_.get(), stage_);
}

void ViewCanvas::paintColourBar(QPainter& p) const {
  // Bottom right (the label holds the top left and may run across): the colour map from 0
  // (bottom) to the field's maximum (top), in grey levels.
  const double top = error_scale_top(*field_);
  const int bar_height = std::clamp(height() / 3, 32, 200);
  const QRect bar(width() - 26, height() - bar_height - 12, 14, bar_height);
  const std::array<Rgb, 256>& colours = error_colours();
  const QString high = QString("%1 grey").arg(top, 0, 'g', 3);
  const QString name = field_->kind == PanelView::width ? "width" : "|this - ref|";
  const int text_width =
      std::max(p.fontMetrics().horizontalAdvance(high), p.fontMetrics().horizontalAdvance(name));
  p.fillRect(QRect(bar.left() - text_width - 10, bar.top() - 20, text_width + 34, bar_height + 40),
             QColor(0, 0, 0, 150));
  for (int row = 0; row < bar_height; ++row) {
    const int index = 255 - row * 255 / std::max(1, bar_height - 1);
    const Rgb c = colours[static_cast<std::size_t>(index)];
    p.fillRect(QRect(bar.left(), bar.top() + row, bar.width(), 1), QColor(c.r, c.g, c.b));
  }
  p.setPen(QColor(200, 200, 200));
  p.drawRect(bar.adjusted(0, 0, -1, -1));
  p.setPen(Qt::white);
  const int tx = bar.left() - text_width - 6;
  p.drawText(QRect(tx, bar.top() - 18, text_width + 30, 16), Qt::AlignLeft | Qt::AlignVCenter,
             name);
  p.drawText(QRect(tx, bar.top(), text_width, 16), Qt::AlignRight | Qt::AlignVCenter, high);
  p.drawText(QRect(tx, bar.bottom() - 15, text_width, 16), Qt::AlignRight | Qt::AlignVCenter, "0");
}

void ViewCanvas::mousePressEvent(QMouseEvent* event) {
  last_ = event->position().toPoint();
  dragging_ = event->button();
}

void ViewCanvas::mouseMoveEvent(QMouseEvent* event) {
  const QPoint at = event->position().toPoint();
  if (dragging_ != Qt::NoButton) {
    const QPoint d = at - last_;
    last_ = at;
    if (dragging_ == Qt::LeftButton)
      emit orbitDragged(d.x(), d.y());
    else if (dragging_ == Qt::RightButton || dragging_ == Qt::MiddleButton)
      emit panDragged(d.x(), d.y());
  }
  const std::optional<QPoint> pixel = imagePixel(at);
  emit hovered(pixel ? pixel->x() : -1, pixel ? pixel->y() : -1);
}

void ViewCanvas::mouseReleaseEvent(QMouseEvent* event) {
  if (event->button() == dragging_) {
    dragging_ = Qt::NoButton;
    emit gestureFinished();
  }
}

void ViewCanvas::wheelEvent(QWheelEvent* event) {
  const double notches = event->angleDelta().y() / 120.0;
  if (notches != 0) emit wheelZoomed(notches);
  event->accept();
}

void ViewCanvas::resizeEvent(QResizeEvent*) {
  emit resized(size());
}

void ViewCanvas::leaveEvent(QEvent*) {
  emit hovered(-1, -1);
}

ViewPanel::ViewPanel(int index, QWidget* parent) : QWidget(parent), index_(index) {
  auto* layout = new QVBoxLayout(this);
  layout->setContentsMargins(2, 2, 2, 2);
  layout->setSpacing(2);
  auto* header = new QHBoxLayout();
  family_ = new QComboBox(this);
  family_->setObjectName(QString("method%1").arg(index));
  family_->setToolTip("rendering method (the registry's methods for this study and mode)");
  knobs_ = new QLineEdit(this);
  knobs_->setObjectName(QString("knobs%1").arg(index));
  knobs_->setPlaceholderText("knobs, e.g. step=0.25 or rel-tol=0.01");
  knobs_->setFocusPolicy(Qt::ClickFocus);
  family_->setFocusPolicy(Qt::ClickFocus);
  view_ = new QComboBox(this);
  view_->setObjectName(QString("view%1").arg(index));
  view_->addItem("image", static_cast<int>(PanelView::image));
  view_->addItem("width", static_cast<int>(PanelView::width));
  view_->addItem("|this - ref|", static_cast<int>(PanelView::difference));
  view_->setToolTip(
      "error view: the image; its certified width (upper - lower); or |this - reference|, in grey "
      "levels of the reference (its brightest / 255), with a colour bar");
  view_->setFocusPolicy(Qt::ClickFocus);
  reference_ = new QCheckBox("reference", this);
  reference_->setObjectName(QString("reference%1").arg(index));
  reference_->setToolTip(
      "the panel the others are measured against and whose brightest pixel is white (one at a "
      "time; unchecked: the first certified panel)");
  reference_->setFocusPolicy(Qt::ClickFocus);
  header->addWidget(family_);
  header->addWidget(knobs_, 1);
  header->addWidget(view_);
  header->addWidget(reference_);
  layout->addLayout(header);
  canvas_ = new ViewCanvas(this);
  canvas_->setObjectName(QString("canvas%1").arg(index));
  layout->addWidget(canvas_, 1);
  connect(family_, &QComboBox::activated, this, [this] {
    knobs_->clear();
    commit();
  });
  connect(knobs_, &QLineEdit::editingFinished, this, [this] { commit(); });
  connect(view_, &QComboBox::activated, this, [this] { emit viewChanged(index_, view()); });
  connect(reference_, &QCheckBox::clicked, this,
          [this](bool checked) { emit referenceToggled(index_, checked); });
}

PanelView ViewPanel::view() const {
  return static_cast<PanelView>(view_->currentData().toInt());
}

void ViewPanel::setView(PanelView view) {
  const QSignalBlocker block(view_);
  view_->setCurrentIndex(view_->findData(static_cast<int>(view)));
}

void ViewPanel::setReferenceShown(bool reference) {
  const QSignalBlocker block(reference_);
  reference_->setChecked(reference);
}

void ViewPanel::setMethods(const std::vector<std::string>& names) {
  names_ = names;
  const QSignalBlocker block(family_);
  family_->clear();
  for (const std::string& n : names) family_->addItem(QString::fromStdString(n));
}

void ViewPanel::setSpec(const std::string& spec) {
  spec_ = spec;
  const std::size_t colon = spec.find(':');
  const QSignalBlocker block_family(family_);
  const QSignalBlocker block_knobs(knobs_);
  family_->setCurrentText(QString::fromStdString(spec.substr(0, colon)));
  knobs_->setText(colon == std::string::npos ? QString()
                                             : QString::fromStdString(spec.substr(colon + 1)));
  knobs_->setStyleSheet({});
  knobs_->setToolTip({});
}

void ViewPanel::commit() {
  std::string spec = family_->currentText().toStdString();
  const std::string knobs = knobs_->text().trimmed().toStdString();
  if (!knobs.empty()) spec += ":" + knobs;
  if (spec == spec_) return;
  const std::string problem = validator_ ? validator_(spec) : std::string();
  if (!problem.empty()) {
    knobs_->setStyleSheet("QLineEdit { background: #5a1e1e; }");
    knobs_->setToolTip(QString::fromStdString(problem));
    return;
  }
  knobs_->setStyleSheet({});
  knobs_->setToolTip({});
  spec_ = spec;
  emit specChanged(index_, spec_);
}

}  // namespace echo4d::workstation
