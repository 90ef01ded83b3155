// One view of the window: a header to choose the method (from the registry) and its knobs, and
// a canvas that paints the panel's CPU-rendered image (QImage; no OpenGL) with its label in a
// corner: the method spec, the last render time, "certified ±x grey" or "uncertified", and the
// stage (preview, refining, final). The header's view box turns the panel's error view on
// (issue 16: the width of a certified image, or its difference to the reference panel's, painted
// with a colour map and a colour bar) and its "reference" box marks the panel the others are
// measured against. The canvas turns mouse input into camera requests; it never renders: the
// window sends the requests to the RenderService and hands images back.
#pragma once

#include <QCheckBox>
#include <QComboBox>
#include <QImage>
#include <QLineEdit>
#include <QPoint>
#include <QWidget>
#include <deque>
#include <functional>
#include <memory>
#include <optional>

#include "app/workstation/core/error_view.h"
#include "app/workstation/core/view_render.h"

namespace echo4d::workstation {

class ViewCanvas : public QWidget {
  Q_OBJECT

 public:
  explicit ViewCanvas(QWidget* parent = nullptr);

  // The image shown and how it came about; `white` is the intensity shown as white (the
  // reference panel's brightest pixel, so equal greys mean equal intensities across panels).
  void setImage(std::shared_ptr<const ViewImage> image, Stage stage, double white);
  void setWhite(double white);
  void setProgress(double fraction);  // of the render under way; < 0: none
  void setError(const QString& message);
  void clearImage();
  // Instead of an image: why this panel shows none ("cylpc: no cut-away support"), in the
  // middle of the panel. The next image replaces it.
  void setNotice(const QString& message);
  const QString& notice() const { return notice_; }
  void setHelpVisible(bool visible);
  // The error view: `field` (of the image's size, in grey levels) painted with error_colours()
  // and a colour bar instead of the grey image; `caption` is the label's last line ("width: max
  // 1.2 grey, p99 0.8 grey"). A null field with a caption: the view is on but has nothing to show
  // for this image (the caption says why) and the image is shown. An empty caption: off. A new
  // image turns the field off until the window gives the new one.
  void setErrorField(std::shared_ptr<const ErrorField> field, const QString& caption);
  const std::shared_ptr<const ErrorField>& errorField() const { return field_; }
  const QString& errorCaption() const { return field_caption_; }

  const std::shared_ptr<const ViewImage>& image() const { return image_; }
  Stage stage() const { return stage_; }
  double white() const { return white_; }
  const QImage& displayed() const { return displayed_; }
  const QString& error() const { return error_; }
  // The label text of the corner (three lines, a fourth with the error view's caption), for
  // tests and screenshots.
  QString label() const;
  // The image pixel under a widget position, if any.
  std::optional<QPoint> imagePixel(const QPoint& widget_position) const;

 signals:
  // Mouse gestures, in pixels of the widget: left drag orbits, right or middle drag pans, the
  // wheel zooms (steps of 1/8 notch).
  void orbitDragged(double dx, double dy);
  void panDragged(double dx, double dy);
  void wheelZoomed(double notches);
  void gestureFinished();
  void hovered(int x, int y);  // image pixel under the cursor (-1, -1: none)
  void resized(QSize size);
  // After every paint, with the image painted (nullptr: none): the benchmarks time frames here.
  void painted(const echo4d::workstation::ViewImage* image, echo4d::workstation::Stage stage);

 protected:
  void paintEvent(QPaintEvent* event) override;
  void mousePressEvent(QMouseEvent* event) override;
  void mouseMoveEvent(QMouseEvent* event) override;
  void mouseReleaseEvent(QMouseEvent* event) override;
  void wheelEvent(QWheelEvent* event) override;
  void resizeEvent(QResizeEvent* event) override;
  void leaveEvent(QEvent* event) override;

 private:
  QRect imageRect() const;
  void rebuild();
  void paintColourBar(QPainter& p) const;
  std::shared_ptr<const ViewImage> image_;
  std::shared_ptr<const ErrorField> field_;
  QString field_caption_;
  Stage stage_ = Stage::preview;
  double white_ = 0;
  double progress_ = -1;
  QString error_;
  QString notice_;
  QImage displayed_;
  QPoint last_;
  Qt::MouseButton dragging_ = Qt::NoButton;
  bool help_ = false;
  // The last final images converted to grey, with the white they were converted at (weak: the
  // list never keeps an image the cache has let go).
  struct Converted {
    std::weak_ptr<const ViewImage> image;
    double white;
    QImage grey;
  };
  static constexpr std::size_t kConvertedKept = 64;
  std::deque<Converted> converted_;
};

class ViewPanel : public QWidget {
  Q_OBJECT

 public:
  ViewPanel(int index, QWidget* parent = nullptr);
  int index() const { return index_; }
  ViewCanvas* canvas() const { return canvas_; }

  // The methods offered (registry names) and the chosen spec ("cylpc:step=0.25").
  void setMethods(const std::vector<std::string>& names);
  void setSpec(const std::string& spec);
  const std::string& spec() const { return spec_; }
  // Checks a spec the user typed: the empty string if it is good, else the message (shown in
  // the knob field's tooltip, which turns red; the panel keeps its last good spec).
  void setValidator(std::function<std::string(const std::string&)> validator) {
    validator_ = std::move(validator);
  }
  QString specError() const { return knobs_->toolTip(); }
  QComboBox* familyBox() const { return family_; }
  QLineEdit* knobEdit() const { return knobs_; }
  // What the panel shows: its image, its width or its difference to the reference (the view
  // box, "view%1"); setView does not emit viewChanged.
  PanelView view() const;
  void setView(PanelView view);
  QComboBox* viewBox() const { return view_; }
  // The "reference" box ("reference%1"): checked on the panel the window measures against
  // (the one marked, else the first certified panel); setReferenceShown does not emit.
  void setReferenceShown(bool reference);
  QCheckBox* referenceBox() const { return reference_; }

 signals:
  // A valid new spec was chosen (family in the list, knobs accepted by the registry's schema).
  void specChanged(int index, const std::string& spec);
  void viewChanged(int index, echo4d::workstation::PanelView view);
  // The user checked (mark this panel the reference) or unchecked (back to the default) the box.
  void referenceToggled(int index, bool marked);

 private:
  void commit();
  int index_;
  QComboBox* family_;
  QLineEdit* knobs_;
  QComboBox* view_;
  QCheckBox* reference_;
  ViewCanvas* canvas_;
  std::string spec_;
  std::vector<std::string> names_;
  std::function<std::string(const std::string&)> validator_;
};

}  // namespace echo4d::workstation
