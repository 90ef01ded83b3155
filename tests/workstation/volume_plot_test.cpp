// Measure ▸ Cavity volumes in the window: measured off the GUI thread, the plot holds the same
// numbers as the library (hence as `echo4d volumes`), follows the timeline's phase, says why when
// there is nothing to measure, and paints.
#include <QImage>
#include <QSignalSpy>
#include <QTest>

#include "app/workstation/ui/main_window.h"
#include "recon/measure/cavity.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;
using echo4d::workstation::testing::sample;

class VolumePlotTest : public QObject {
  Q_OBJECT

 private slots:
  void theWindowMeasuresWhatTheLibraryMeasures() {
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(32, 32);
    setup.methods = {"cylpc"};
    setup.layout = "1x1";
    MainWindow w(setup);
    const auto source = sample();
    w.setSource(source);
    QSignalSpy measured(&w, &MainWindow::volumesMeasured);
    w.measureVolumes();
    QVERIFY(measured.wait(60000));
    VolumePlot* plot = w.volumePlot();
    QVERIFY2(plot->message().isEmpty(), qPrintable(plot->message()));
    QCOMPARE(static_cast<int>(plot->volumes().size()), source->phase_count());
    std::vector<double> expected;
    for (int k = 0; k < source->phase_count(); ++k) {
      const auto& v = source->echo(k);
      expected.push_back(echo4d::measure::measure_cavity(v, 0, echo4d::measure::kDefaultCavityLevel,
                                                         echo4d::measure::default_seed_mm(v.grid()))
                             .volume_ml);
    }
    QCOMPARE(plot->volumes(), expected);
    const auto ef = echo4d::measure::ejection_fraction(expected);
    QVERIFY(plot->ejectionFraction().has_value());
    QCOMPARE(plot->ejectionFraction()->ef, ef.ef);
    QCOMPARE(plot->ejectionFraction()->es_phase, ef.es_phase);
    // It paints: the curve's colour appears in a rendering of the widget.
    plot->resize(320, 180);
    const QImage image = plot->grab().toImage();
    bool curve = false;
    for (int y = 0; y < image.height() && !curve; ++y)
      for (int x = 0; x < image.width() && !curve; ++x)
        curve = image.pixelColor(x, y) == QColor(230, 160, 80);
    QVERIFY(curve);
  }

  void withoutAStudyItSaysWhy() {
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(32, 32);
    MainWindow w(setup);
    w.measureVolumes();  // no study yet
    QVERIFY(w.volumePlot()->message().contains("Open a study"));
    QVERIFY(w.volumePlot()->volumes().empty());
  }
};

QTEST_MAIN(VolumePlotTest)
#include "volume_plot_test.moc"
