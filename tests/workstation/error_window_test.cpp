// The error view in the window (issue 16), under the offscreen platform: a certified panel's
// width view shows (upper − lower) / one grey level of the reference in the colour map (read back
// from the painted pixels through the map's inverse, and in the field the canvas holds), with its
// maximum and 99th percentile in the caption; the difference view is |this − reference|, and
// marking another panel as the reference changes it (and the white); the cursor readout over a
// pixel is that pixel's values.
#include <QCheckBox>
#include <QComboBox>
#include <QSignalSpy>
#include <QTest>
#include <algorithm>
#include <cmath>

#include "app/workstation/core/error_view.h"
#include "app/workstation/ui/main_window.h"
#include "render/image_io.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;
using echo4d::workstation::testing::sample;
namespace render = echo4d::render;

namespace {

constexpr int kSize = 40;

bool waitFinal(MainWindow& w) {
  return QTest::qWaitFor([&] { return w.allFinal(); }, 120000);
}

// Chooses a view in panel i's header box as a person does (the item, then `activated`).
void chooseView(MainWindow& w, int i, PanelView view) {
  QComboBox* box = w.panel(i)->viewBox();
  const int item = box->findData(static_cast<int>(view));
  QVERIFY(item >= 0);
  box->setCurrentIndex(item);
  emit box->activated(item);
}

double sorted_p99(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1,
                    static_cast<std::size_t>(std::floor(0.99 * static_cast<double>(v.size()))))];
}

// Every painted pixel is the colour of the value the test computes, through the map's inverse:
// index = round(255 · value / max), max the largest expected value.
void checkPainted(const ViewCanvas* canvas, const std::vector<double>& expected) {
  const QImage shown = canvas->displayed();
  const double top = *std::max_element(expected.begin(), expected.end());
  QVERIFY(top > 0);
  QCOMPARE(shown.width(), kSize);
  for (int y = 0; y < kSize; ++y)
    for (int x = 0; x < kSize; ++x) {
      const QRgb c = shown.pixel(x, y);
      const std::optional<int> index = error_colour_inverse(
          Rgb{static_cast<std::uint8_t>(qRed(c)), static_cast<std::uint8_t>(qGreen(c)),
              static_cast<std::uint8_t>(qBlue(c))});
      QVERIFY(index.has_value());
      const double value = expected[static_cast<std::size_t>(y * kSize + x)];
      QCOMPARE(*index, static_cast<int>(std::lround(255.0 * value / top)));
    }
}

}  // namespace

class ErrorWindowTest : public QObject {
  Q_OBJECT

 private slots:
  void initTestCase() {
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(kSize, kSize);
    setup.methods = {"cylcp", "splat", "cylpc", "cylaeb"};
    setup.layout = "2x2";
    window_ = std::make_unique<MainWindow>(setup);
    window_->resize(900, 700);
    window_->setSource(sample());
    window_->show();
    QVERIFY(QTest::qWaitForWindowExposed(window_.get()));
    QVERIFY(waitFinal(*window_));
  }

  void theWidthViewShowsUpperMinusLowerInTheReferencesGreyLevels() {
    MainWindow& w = *window_;
    QCOMPARE(w.referencePanel(), 0);  // the first certified panel
    QVERIFY(w.panel(0)->referenceBox()->isChecked());
    QVERIFY(!w.panel(1)->referenceBox()->isChecked());
    const ViewCanvas* canvas = w.panel(0)->canvas();
    QVERIFY(!canvas->errorField());
    chooseView(w, 0, PanelView::width);
    QCOMPARE(w.panelView(0), PanelView::width);
    const auto& img = canvas->image();
    QVERIFY(img && img->certified);
    const double grey = render::brightest(img->image, "estimate") / 255.0;
    std::vector<double> expected;
    for (int y = 0; y < kSize; ++y)
      for (int x = 0; x < kSize; ++x)
        expected.push_back(
            (double(img->image.at("upper", x, y)) - double(img->image.at("lower", x, y))) / grey);
    const std::shared_ptr<const ErrorField>& field = canvas->errorField();
    QVERIFY(field);
    QCOMPARE(field->kind, PanelView::width);
    QCOMPARE(field->values, expected);
    checkPainted(canvas, expected);
    const double max = *std::max_element(expected.begin(), expected.end());
    const QString caption = canvas->errorCaption();
    QVERIFY2(caption.contains(QString("max %1 grey").arg(max, 0, 'g', 4)), qPrintable(caption));
    QVERIFY2(caption.contains(QString("p99 %1 grey").arg(sorted_p99(expected), 0, 'g', 4)),
             qPrintable(caption));
    QVERIFY(canvas->label().endsWith(caption));
    // An uncertified panel has no width: it says so and keeps its image.
    chooseView(w, 1, PanelView::width);
    QVERIFY(!w.panel(1)->canvas()->errorField());
    QVERIFY2(w.panel(1)->canvas()->errorCaption().contains("uncertified"),
             qPrintable(w.panel(1)->canvas()->errorCaption()));
    // Back to the image: the grey image again.
    chooseView(w, 0, PanelView::image);
    chooseView(w, 1, PanelView::image);
    QVERIFY(!canvas->errorField());
    QCOMPARE(canvas->displayed().format(), QImage::Format_Grayscale8);
  }

  void markingAnotherReferenceChangesTheDifference() {
    MainWindow& w = *window_;
    chooseView(w, 1, PanelView::difference);
    const ViewCanvas* splat = w.panel(1)->canvas();
    const auto difference_to = [&](int reference) {
      const render::Image& ref = w.panel(reference)->canvas()->image()->image;
      const double grey = render::brightest(ref, "estimate") / 255.0;
      std::vector<double> d;
      for (int y = 0; y < kSize; ++y)
        for (int x = 0; x < kSize; ++x)
          d.push_back(std::abs(double(splat->image()->image.at("estimate", x, y)) -
                               double(ref.at("estimate", x, y))) /
                      grey);
      return d;
    };
    const std::vector<double> to_cylcp = difference_to(0);
    QVERIFY(splat->errorField());
    QCOMPARE(splat->errorField()->values, to_cylcp);
    checkPainted(splat, to_cylcp);
    // Panel 3 (cylpc) marked as the reference, as a person clicks its box.
    QTest::mouseClick(w.panel(2)->referenceBox(), Qt::LeftButton);
    QCOMPARE(w.referencePanel(), 2);
    QVERIFY(w.panel(2)->referenceBox()->isChecked());
    QVERIFY(!w.panel(0)->referenceBox()->isChecked());
    const std::vector<double> to_cylpc = difference_to(2);
    QVERIFY(to_cylpc != to_cylcp);
    QCOMPARE(splat->errorField()->values, to_cylpc);
    checkPainted(splat, to_cylpc);
    QVERIFY2(splat->errorCaption().contains("panel 3"), qPrintable(splat->errorCaption()));
    // One white for all: the new reference's brightest.
    const double white = w.panel(2)->canvas()->image()->brightest;
    for (int i = 0; i < 4; ++i) QCOMPARE(w.panel(i)->canvas()->white(), white);
    // Unchecked: back to the first certified panel.
    QTest::mouseClick(w.panel(2)->referenceBox(), Qt::LeftButton);
    QCOMPARE(w.referencePanel(), 0);
    QCOMPARE(splat->errorField()->values, to_cylcp);
    chooseView(w, 1, PanelView::image);
  }

  void theCursorReadoutIsThePixelsValues() {
    MainWindow& w = *window_;
    chooseView(w, 0, PanelView::width);
    ViewCanvas* canvas = w.panel(0)->canvas();
    const auto& img = canvas->image();
    const double grey = w.panel(0)->canvas()->white() / 255.0;
    // A point a few pixels in from the image's corner (the image is centred 1:1).
    const QPoint corner((canvas->width() - kSize) / 2, (canvas->height() - kSize) / 2);
    for (const QPoint at : {QPoint(20, 17), QPoint(5, 30)}) {
      const QPoint widget = corner + at;
      const std::optional<QPoint> pixel = canvas->imagePixel(widget);
      QVERIFY(pixel.has_value());
      QTest::mouseMove(canvas, widget);
      QVERIFY(QTest::qWaitFor([&] { return w.hoverReadout().has_value(); }, 5000));
      QTRY_COMPARE_WITH_TIMEOUT(w.hoverReadout()->x, pixel->x(), 5000);
      const PixelReadout& r = *w.hoverReadout();
      QCOMPARE(r.y, pixel->y());
      const int x = pixel->x(), y = pixel->y();
      QCOMPARE(r.estimate, double(img->image.at("estimate", x, y)));
      QCOMPARE(*r.lower, double(img->image.at("lower", x, y)));
      QCOMPARE(*r.upper, double(img->image.at("upper", x, y)));
      QCOMPARE(
          *r.error_grey,
          (double(img->image.at("upper", x, y)) - double(img->image.at("lower", x, y))) / grey);
      QCOMPARE(r.grey, grey);
      const QString text = w.hoverLabel()->text();
      QVERIFY2(text.startsWith(QString("panel 1 (%1, %2): estimate ").arg(x).arg(y)),
               qPrintable(text));
      QVERIFY2(text.contains(QString::number(r.estimate, 'g', 6)), qPrintable(text));
      QVERIFY2(text.contains(QString::number(r.estimate / grey, 'g', 4) + " grey"),
               qPrintable(text));
      QVERIFY2(text.contains("width " + QString::number(*r.error_grey, 'g', 4) + " grey"),
               qPrintable(text));
    }
    chooseView(w, 0, PanelView::image);
  }

  void cleanupTestCase() { window_.reset(); }

 private:
  std::unique_ptr<MainWindow> window_;
};

QTEST_MAIN(ErrorWindowTest)
#include "error_window_test.moc"
