// The window's controllers under the offscreen platform: panel configuration from the method
// registry (the list is the registry's, a bad knob is refused with the schema's message), camera
// linking across panels, and the layout.
#include <QAction>
#include <QApplication>
#include <QClipboard>
#include <QDoubleSpinBox>
#include <QDropEvent>
#include <QLineEdit>
#include <QMimeData>
#include <QSettings>
#include <QSignalSpy>
#include <QStandardPaths>
#include <QTemporaryDir>
#include <QTest>

#include "acquisition/sorter.h"
#include "app/pipeline/compare.h"
#include "app/workstation/core/study_source.h"
#include "app/workstation/ui/main_window.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;
using echo4d::workstation::testing::sample;

namespace {

WindowSetup quiet_setup() {
  WindowSetup setup;
  setup.use_settings = false;
  setup.render_size = QSize(32, 32);  // small: these tests are about control, not pictures
  setup.methods = {"cylpc", "cylpc:step=2", "splat", "cylpc"};
  setup.layout = "2x2";
  return setup;
}

}  // namespace

class WindowTest : public QObject {
  Q_OBJECT

 private slots:
  void panelsOfferTheRegistrysMethodsForTheStudyAndMode() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    QComboBox* box = w.panel(0)->familyBox();
    std::vector<std::string> offered;
    for (int i = 0; i < box->count(); ++i) offered.push_back(box->itemText(i).toStdString());
    // The composite methods of the cylindrical grid, as `echo4d compare` knows them.
    std::vector<std::string> compare_names;
    for (const std::string& n : echo4d::app::comparison_method_names())
      if (n != "cylmip" && n != "cylmip-steps") compare_names.push_back(n);
    QCOMPARE(offered, compare_names);
    QCOMPARE(w.panel(1)->spec(), std::string("cylpc:step=2"));
  }

  void aBadKnobIsRefusedWithTheSchemasMessage() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    ViewPanel* p = w.panel(0);
    QSignalSpy changed(p, &ViewPanel::specChanged);
    p->knobEdit()->setText("step=-2");
    emit p->knobEdit()->editingFinished();
    QCOMPARE(changed.count(), 0);
    QCOMPARE(p->spec(), std::string("cylpc"));
    QVERIFY2(p->specError().contains("step"), qPrintable(p->specError()));
    p->knobEdit()->setText("step=0.25");
    emit p->knobEdit()->editingFinished();
    QCOMPARE(changed.count(), 1);
    QCOMPARE(p->spec(), std::string("cylpc:step=0.25"));
    QVERIFY(p->specError().isEmpty());
    QCOMPARE(w.viewFor(0, 0).method, std::string("cylpc:step=0.25"));
  }

  void linkedCamerasFollowAndUnlinkedOnesDoNot() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    QVERIFY(w.cameraLinked());  // linked by default
    const std::string start = w.camera(0).text();
    w.orbitCamera(1, 40, 0);
    QVERIFY(w.camera(0).text() != start);
    for (int i = 1; i < 4; ++i) QCOMPARE(w.camera(i).text(), w.camera(0).text());
    w.setCameraLinked(false);
    const std::string linked = w.camera(0).text();
    w.orbitCamera(2, 0, 30);
    QCOMPARE(w.camera(0).text(), linked);
    QVERIFY(w.camera(2).text() != linked);
    // Linking again makes every panel take the first panel's camera.
    w.setCameraLinked(true);
    for (int i = 1; i < 4; ++i) QCOMPARE(w.camera(i).text(), w.camera(0).text());
  }

  void copyCameraPutsTheCompareCameraTextOnTheClipboard() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    w.orbitCamera(0, 25, -10);
    QAction* copy = w.findChild<QAction*>("copyCamera");
    QVERIFY(copy != nullptr);
    copy->trigger();
    const std::string text = QGuiApplication::clipboard()->text().toStdString();
    QCOMPARE(text, w.camera(0).text());
    // The text is a camera `echo4d compare --camera` accepts, and it is this view.
    const echo4d::render::Camera parsed =
        echo4d::render::Camera::parse(text, sample()->bounds(), 1.0);
    QCOMPARE(parsed.eye(), w.camera(0).eye());
  }

  void droppingASortedStudyOpensIt() {
    QTemporaryDir dir;
    echo4d::acquisition::SortRequest request;
    const std::filesystem::path raw = testing::sample_study_dir();
    request.manifest = raw / "manifest.csv";
    request.probe = raw / "probe.json";
    const std::filesystem::path sorted = dir.filePath("sorted").toStdString();
    echo4d::acquisition::sort_study(request, sorted);
    MainWindow w(quiet_setup());
    w.setSource(sample());
    QSignalSpy changed(&w, &MainWindow::sourceChanged);
    QSignalSpy failed(&w, &MainWindow::openFailed);
    auto* mime = new QMimeData();
    mime->setUrls({QUrl::fromLocalFile(QString::fromStdString(sorted.string()))});
    // As a desktop delivers it: the drag enters (and is accepted), then the drop.
    w.show();
    QDragEnterEvent enter(QPoint(10, 10), Qt::CopyAction, mime, Qt::LeftButton, Qt::NoModifier);
    QApplication::sendEvent(&w, &enter);
    QVERIFY(enter.isAccepted());
    QDropEvent drop(QPointF(10, 10), Qt::CopyAction, mime, Qt::LeftButton, Qt::NoModifier);
    QApplication::sendEvent(&w, &drop);
    QVERIFY(QTest::qWaitFor([&] { return !changed.isEmpty() || !failed.isEmpty(); }, 60000));
    QVERIFY2(failed.isEmpty(), qPrintable(failed.value(0).value(0).toString()));
    QCOMPARE(w.service().source()->kind(), StudySource::Kind::study);
    QCOMPARE(w.service().source()->phase_count(), 8);
    QCOMPARE(w.windowTitle(), QString::fromUtf8("echo4d \u2014 sorted"));
    delete mime;
  }

  void theClassificationDockChangesWhatThePanelsAskFor() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    auto* dock = w.findChild<MappingDock*>("classificationDock");
    QVERIFY(dock != nullptr);
    auto* level = dock->findChild<QDoubleSpinBox*>("level");
    auto* light = dock->findChild<QLineEdit*>("light");
    QVERIFY(level && light);
    QSignalSpy changed(dock, &MappingDock::mappingChanged);
    const std::string before = w.viewFor(0, 0).key();
    level->setValue(0.5);
    QCOMPARE(changed.count(), 1);
    QCOMPARE(w.viewFor(0, 0).mapping.level, 0.5);
    QVERIFY(w.viewFor(0, 0).key() != before);
    QCOMPARE(dock->presetBox()->currentText(), QString("custom"));
    // A light that is not three numbers is refused with --mapping's message; nothing changes.
    light->setText("1,2");
    emit light->editingFinished();
    QCOMPARE(changed.count(), 1);
    QVERIFY(light->toolTip().contains("light"));
    light->setText("0,0,1");
    emit light->editingFinished();
    QCOMPARE(changed.count(), 2);
    QCOMPARE(w.viewFor(0, 0).mapping.light, Eigen::Vector3d(0, 0, 1));
    // Back to a preset: its values, and the preset named again.
    dock->presetBox()->setCurrentText("myocardium");
    emit dock->presetBox()->activated(dock->presetBox()->currentIndex());
    QCOMPARE(w.viewFor(0, 0).key(), before);
  }

  void aPanelsViewCarriesItsCameraPhaseAndSize() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    const ViewSpec v = w.viewFor(2, 5);
    QCOMPARE(v.phase, 5);
    QCOMPARE(v.method, std::string("splat"));
    QCOMPARE(v.width, 32);
    QCOMPARE(v.camera, w.camera(2).text());
    QVERIFY(!v.mip);
  }

  void layoutsShowOneTwoOrFourPanels() {
    MainWindow w(quiet_setup());
    w.setSource(sample());
    w.show();
    for (auto [r, c, n] : {std::tuple{1, 1, 1}, std::tuple{1, 2, 2}, std::tuple{2, 2, 4}}) {
      w.setLayoutGrid(r, c);
      QCOMPARE(w.panelCount(), n);
      for (int i = 0; i < MainWindow::kMaxPanels; ++i) QCOMPARE(w.panel(i)->isVisible(), i < n);
    }
  }

  void settingsPersistBetweenRuns() {
    QStandardPaths::setTestModeEnabled(true);  // a settings file of the test's own
    QCoreApplication::setOrganizationName("echo4d-tests");
    QCoreApplication::setApplicationName("window_test");
    QSettings().clear();
    WindowSetup setup = quiet_setup();
    setup.use_settings = true;
    setup.layout.reset();
    setup.methods.clear();
    {
      MainWindow w(setup);
      w.setSource(sample());
      w.setLayoutGrid(2, 2);
      QCOMPARE(w.panel(2)->spec(), std::string("cylpc"));  // the third panel's default
      w.panel(2)->knobEdit()->setText("step=3");
      emit w.panel(2)->knobEdit()->editingFinished();
      w.timeline().setFps(7);
      w.close();  // saves
    }
    MainWindow again(setup);
    again.setSource(sample());
    QCOMPARE(again.panelCount(), 4);
    QCOMPARE(again.panel(2)->spec(), std::string("cylpc:step=3"));
    QCOMPARE(again.viewFor(2, 0).method, std::string("cylpc:step=3"));
    QCOMPARE(again.timeline().fps(), 7.0);  // the saved rate wins over the study's
    QSettings().clear();
  }

  void everyPanelBecomesFinal() {
    MainWindow w(quiet_setup());
    QSignalSpy final_spy(&w, &MainWindow::allPanelsFinal);
    w.setSource(sample());
    QVERIFY(final_spy.wait(60000));
    QVERIFY(w.allFinal());
    for (int i = 0; i < 4; ++i)
      QCOMPARE(w.panel(i)->canvas()->image()->view.key(), w.viewFor(i, 0).key());
  }
};

QTEST_MAIN(WindowTest)
#include "window_test.moc"
