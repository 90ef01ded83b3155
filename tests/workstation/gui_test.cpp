// End to end in a real window on a real X server (Xvfb: scripts/test.sh runs CTest under
// xvfb-run): the sample study opens, both panels become final and their pixels are
// `echo4d compare`'s (the float images bit for bit, the grey levels equal to its PNG files), two
// phases play, a step goes back, a method is switched, a mouse drag turns the linked cameras,
// and a broken study gives a dialog while the old study stays open.
#include <QApplication>
#include <QComboBox>
#include <QMessageBox>
#include <QSignalSpy>
#include <QTemporaryDir>
#include <QTest>
#include <fstream>

#include "app/pipeline/compare.h"
#include "app/workstation/core/study_source.h"
#include "app/workstation/ui/main_window.h"
#include "render/image_io.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;

namespace {

bool same_layers(const echo4d::render::Image& a, const echo4d::render::Image& b) {
  if (a.layer_names() != b.layer_names()) return false;
  for (const std::string& name : a.layer_names())
    if (a.layer(name) != b.layer(name)) return false;
  return true;
}

bool waitFinal(MainWindow& w, int ms = 120000) {
  return QTest::qWaitFor([&] { return w.allFinal(); }, ms);
}

}  // namespace

class GuiTest : public QObject {
  Q_OBJECT

 private slots:
  void initTestCase() {
    QVERIFY2(QGuiApplication::platformName() == "xcb",
             "the end-to-end test runs in a real X server (xvfb-run)");
    source_ = testing::sample();
    WindowSetup setup;
    setup.use_settings = false;
    setup.methods = {"cylcp", "splat"};
    setup.layout = "1x2";
    setup.render_size = QSize(kSize, kSize);
    window_ = std::make_unique<MainWindow>(setup);
    window_->resize(900, 420);
    window_->setSource(source_);
    window_->show();
    QVERIFY(QTest::qWaitForWindowExposed(window_.get()));
    // Keys go to the active window, as they would for a person who clicked into it.
    window_->activateWindow();
    QVERIFY(QTest::qWaitForWindowActive(window_.get()));
  }

  void theTitleNamesTheStudy() {
    QCOMPARE(window_->windowTitle(), QString::fromUtf8("echo4d \u2014 study"));
  }

  void bothPanelsBecomeFinalWithTheComparisonsPixels() {
    MainWindow& w = *window_;
    QVERIFY(waitFinal(w));
    echo4d::app::CompareOptions options;
    options.width = options.height = kSize;
    options.reference = "cylcp";
    options.methods = {"splat"};
    options.mapping = echo4d::recon::EchoMapping::preset("myocardium");
    const echo4d::app::PhaseOutcome outcome =
        echo4d::app::compare_phase(source_->echo(0), 0, options);
    QCOMPARE(outcome.camera, w.camera(0).text());
    QTemporaryDir dir;
    echo4d::app::write_phase_images(dir.path().toStdString(), outcome);
    for (int i = 0; i < 2; ++i) {
      const ViewCanvas* canvas = w.panel(i)->canvas();
      QVERIFY(
          same_layers(canvas->image()->image, outcome.methods[static_cast<std::size_t>(i)].image));
      // The grey levels on screen are the PNG's.
      const QImage png(
          dir.filePath(QString("phase_00/%1.png")
                           .arg(QString::fromStdString(
                               outcome.methods[static_cast<std::size_t>(i)].file_stem))));
      QVERIFY(!png.isNull());
      QCOMPARE(canvas->displayed().convertToFormat(QImage::Format_Grayscale8),
               png.convertToFormat(QImage::Format_Grayscale8));
    }
    QVERIFY(w.panel(0)->canvas()->label().contains("certified"));
    QVERIFY(w.panel(1)->canvas()->label().contains("uncertified"));
    QVERIFY(w.panel(0)->canvas()->label().contains("final"));
    // The value under the cursor: the estimate, and the certified interval around it.
    QWidget* canvas = w.panel(0)->canvas();
    QTest::mouseMove(canvas, canvas->rect().center());
    QVERIFY(QTest::qWaitFor([&] { return w.hoverLabel()->text().contains(" in ["); }, 5000));
    QVERIFY(w.hoverLabel()->text().startsWith("panel 1 ("));
  }

  void spacePlaysTwoPhasesAndLeftStepsBack() {
    MainWindow& w = *window_;
    QSignalSpy phases(&w.timeline(), &Timeline::phaseChanged);
    QTest::keyClick(&w, Qt::Key_Space);
    QVERIFY(w.timeline().playing());
    QVERIFY(QTest::qWaitFor([&] { return w.timeline().phase() >= 2; }, 120000));
    QTest::keyClick(&w, Qt::Key_Space);
    QVERIFY(!w.timeline().playing());
    // Every phase in order: 1 then 2, none skipped.
    QVERIFY(phases.count() >= 2);
    QCOMPARE(phases.at(0).at(0).toInt(), 1);
    QCOMPARE(phases.at(1).at(0).toInt(), 2);
    const int at = w.timeline().phase();
    QTest::keyClick(&w, Qt::Key_Left);
    QCOMPARE(w.timeline().phase(), at - 1);
    QVERIFY(waitFinal(w));
    QCOMPARE(w.panel(0)->canvas()->image()->view.phase, at - 1);
  }

  void switchingAMethodRendersTheNewOne() {
    MainWindow& w = *window_;
    QComboBox* box = w.panel(1)->familyBox();
    const int index = box->findText("cylpc");
    QVERIFY(index >= 0);
    box->setCurrentIndex(index);
    emit box->activated(index);
    QCOMPARE(w.panel(1)->spec(), std::string("cylpc"));
    QVERIFY(waitFinal(w));
    QCOMPARE(w.panel(1)->canvas()->image()->view.method, std::string("cylpc"));
  }

  void aMouseDragTurnsTheLinkedCamerasAndThePanelsFollow() {
    MainWindow& w = *window_;
    QWidget* canvas = w.panel(0)->canvas();
    const std::string before = w.camera(0).text();
    const QPoint start = canvas->rect().center();
    QTest::mousePress(canvas, Qt::LeftButton, {}, start);
    for (int step = 1; step <= 6; ++step)
      QTest::mouseMove(canvas, start + QPoint(10 * step, 2 * step));
    QTest::mouseRelease(canvas, Qt::LeftButton, {}, start + QPoint(60, 12));
    QVERIFY(w.camera(0).text() != before);
    QCOMPARE(w.camera(1).text(), w.camera(0).text());
    QVERIFY(waitFinal(w));
    for (int i = 0; i < 2; ++i)
      QCOMPARE(w.panel(i)->canvas()->image()->view.camera, w.camera(0).text());
  }

  void aBrokenStudyGivesADialogAndTheOldStudyStays() {
    MainWindow& w = *window_;
    QTemporaryDir dir;
    std::ofstream(dir.filePath("study.json").toStdString()) << "{ not json";
    QSignalSpy failed(&w, &MainWindow::openFailed);
    w.openPath(dir.path());
    QVERIFY(failed.wait(30000));
    auto* box = w.findChild<QMessageBox*>("openError");
    QVERIFY(box != nullptr);
    QVERIFY(QTest::qWaitFor([&] { return box->isVisible(); }, 5000));
    QVERIFY(box->text().contains(dir.path()));
    QVERIFY2(box->text().contains("study.json"), qPrintable(box->text()));
    QCOMPARE(w.service().source(), source_);
    QCOMPARE(w.windowTitle(), QString::fromUtf8("echo4d \u2014 study"));
    box->accept();
  }

  void cleanupTestCase() { window_.reset(); }

 private:
  static constexpr int kSize = 96;
  std::shared_ptr<const StudySource> source_;
  std::unique_ptr<MainWindow> window_;
};

QTEST_MAIN(GuiTest)
#include "gui_test.moc"
