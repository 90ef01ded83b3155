// The EKG strip (issue 16): which phase a time of the recording shows (the gating rule of
// acquisition/ekg.h: round((t − R_b)/D) in an accepted beat, if below P), the windows of a phase,
// the manifest-gated cycle, and the widget's clicks selecting phases. Expected values are worked
// out by hand from the rule.
#include "app/workstation/core/ekg_strip.h"

#include <QSignalSpy>
#include <QTest>

#include "acquisition/study.h"
#include "app/workstation/ui/ekg_strip_widget.h"
#include "app/workstation/ui/main_window.h"
#include "tests/workstation/sample_study.h"

using echo4d::workstation::EkgStrip;
using echo4d::workstation::EkgStripWidget;

namespace {

// R waves at 0, 1, 2, 3.3, 4.3 s; beat 2 (2 → 3.3 s) rejected; D = 0.1 s, 8 phases.
echo4d::acquisition::StudyRecord gated_record() {
  echo4d::acquisition::StudyRecord r;
  r.gating.source = "ekg";
  r.gating.interval_s = 0.1;
  r.gating.r_peaks_s = {0, 1, 2, 3.3, 4.3};
  echo4d::acquisition::RejectedBeat b;
  b.index = 2;
  b.start_s = 2;
  b.rr_s = 1.3;
  r.qc.rejected_beats.push_back(b);
  return r;
}

}  // namespace

class EkgStripTest : public QObject {
  Q_OBJECT

 private slots:
  void aGatedStudyShowsThePhaseOfTheBeatAtEachTime() {
    const EkgStrip s = echo4d::workstation::ekg_strip(gated_record(), 8);
    QVERIFY(s.gated);
    QCOMPARE(s.start(), 0.0);
    QCOMPARE(s.end(), 4.3);
    QCOMPARE(s.phase_at(1.23), 2);   // 0.23 s after R: round(2.3)
    QCOMPARE(s.phase_at(0.0), 0);    // on the R wave
    QCOMPARE(s.phase_at(3.56), 3);   // beat 3: 0.26 s after its R wave
    QCOMPARE(s.phase_at(0.76), -1);  // round(7.6) = 8: past the last phase
    QCOMPARE(s.phase_at(2.5), -1);   // the rejected beat
    QCOMPARE(s.phase_at(-0.1), -1);  // before the first R wave
    QCOMPARE(s.phase_at(4.4), -1);   // after the last
  }

  void aPhasesWindowsLieInEveryAcceptedBeat() {
    const EkgStrip s = echo4d::workstation::ekg_strip(gated_record(), 8);
    const auto w = s.windows(3);
    QCOMPARE(w.size(), std::size_t(3));  // beats 0, 1 and 3; not the rejected beat 2
    QVERIFY(std::abs(w[0].first - 0.25) < 1e-12 && std::abs(w[0].second - 0.35) < 1e-12);
    QVERIFY(std::abs(w[1].first - 1.25) < 1e-12 && std::abs(w[1].second - 1.35) < 1e-12);
    QVERIFY(std::abs(w[2].first - 3.55) < 1e-12 && std::abs(w[2].second - 3.65) < 1e-12);
    // Phase 0's window starts at the R wave (clipped to the beat).
    QCOMPARE(s.windows(0)[0].first, 0.0);
    // Every window's centre shows its phase.
    for (int k = 0; k < 8; ++k)
      for (const auto& [lo, hi] : s.windows(k)) QCOMPARE(s.phase_at(0.5 * (lo + hi)), k);
  }

  void aManifestStudyShowsOneCycleOfPhaseTicks() {
    echo4d::acquisition::StudyRecord r;
    r.gating.source = "manifest";
    const EkgStrip s = echo4d::workstation::ekg_strip(r, 4);
    QVERIFY(!s.gated);
    QCOMPARE(s.phase_at(0.1), 0);  // 0.4 of a phase
    QCOMPARE(s.phase_at(0.2), 1);  // 0.8
    QCOMPARE(s.phase_at(0.9), 0);  // 3.6: nearest tick is phase 0 of the next cycle
    QCOMPARE(s.phase_at(0.6), 2);  // 2.4
    // An EKG source without a kept trace (a study sorted before it was) falls back to ticks.
    echo4d::acquisition::StudyRecord old = gated_record();
    old.gating.r_peaks_s.clear();
    QVERIFY(!echo4d::workstation::ekg_strip(old, 8).gated);
  }

  void clickingTheStripSelectsThePhaseThere() {
    EkgStripWidget w;
    w.resize(640, 48);
    w.setStrip(echo4d::workstation::ekg_strip(gated_record(), 8));
    w.show();
    QVERIFY(QTest::qWaitForWindowExposed(&w));
    QSignalSpy clicked(&w, &EkgStripWidget::phaseClicked);
    const auto click_at = [&](double t) {
      QTest::mouseClick(&w, Qt::LeftButton, {},
                        QPoint(static_cast<int>(std::lround(w.xAt(t))), 30));
    };
    click_at(1.52);  // 0.52 s after R: phase 5
    QCOMPARE(clicked.count(), 1);
    QCOMPARE(clicked.at(0).at(0).toInt(), 5);
    QCOMPARE(w.phase(), 5);
    click_at(2.6);  // the rejected beat: nothing selected
    QCOMPARE(clicked.count(), 1);
    QCOMPARE(w.phase(), 5);
    // The pixel mapping round-trips (to within a pixel's time).
    const double per_pixel = 4.3 / (640 - 16);
    QVERIFY(std::abs(w.timeAt(w.xAt(3.1)) - 3.1) < 1e-9);
    QVERIFY(per_pixel < 0.1);  // a pixel is finer than a phase window
    w.setPhase(12);            // clamped
    QCOMPARE(w.phase(), 7);
  }

  // In the window on the sample study (phases from its manifest): the strip shows one cycle of
  // its phases, follows the timeline, and a click on it moves the timeline.
  void inTheWindowTheStripAndTheTimelineFollowEachOther() {
    using namespace echo4d::workstation;
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(32, 32);
    setup.methods = {"cylpc"};
    setup.layout = "1x1";
    MainWindow w(setup);
    w.setSource(testing::sample());
    w.show();
    QVERIFY(QTest::qWaitForWindowExposed(&w));
    EkgStripWidget* strip = w.ekgStrip();
    QVERIFY(strip != nullptr);
    QVERIFY(!strip->strip().gated);
    QCOMPARE(strip->strip().phases, testing::sample()->phase_count());
    w.timeline().setPhase(2);
    QCOMPARE(strip->phase(), 2);
    const double t = 5.0 / strip->strip().phases;  // phase 5's tick
    QTest::mouseClick(strip, Qt::LeftButton, {},
                      QPoint(static_cast<int>(std::lround(strip->xAt(t))), 30));
    QCOMPARE(w.timeline().phase(), 5);
    QCOMPARE(strip->phase(), 5);
  }
};

QTEST_MAIN(EkgStripTest)
#include "ekg_strip_test.moc"
