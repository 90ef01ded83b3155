// The cardiac-cycle clock: stepping, looping, the rate, and the two playback modes (a phase
// whose images are not ready holds the clock in every-phase mode; real time skips it).
#include "app/workstation/core/timeline.h"

#include <QSignalSpy>
#include <QTest>

using echo4d::workstation::Timeline;

class TimelineTest : public QObject {
  Q_OBJECT

 private slots:
  void stepWrapsWhenLoopingAndStopsAtTheEndsOtherwise() {
    Timeline t;
    t.setPhaseCount(4);
    QCOMPARE(t.phase(), 0);
    QVERIFY(t.loop());  // loop is on by default
    t.step(-1);
    QCOMPARE(t.phase(), 3);
    t.step(1);
    QCOMPARE(t.phase(), 0);
    t.step(6);
    QCOMPARE(t.phase(), 2);
    t.setLoop(false);
    t.step(5);
    QCOMPARE(t.phase(), 3);
    t.step(-9);
    QCOMPARE(t.phase(), 0);
  }

  void stepPausesAndEmitsOnlyRealChanges() {
    Timeline t;
    t.setPhaseCount(3);
    QSignalSpy changed(&t, &Timeline::phaseChanged);
    t.setPhase(0);
    QCOMPARE(changed.count(), 0);
    t.setPhase(7);  // clamped
    QCOMPARE(t.phase(), 2);
    QCOMPARE(changed.count(), 1);
    QCOMPARE(changed.takeFirst().at(0).toInt(), 2);
    t.play();
    QVERIFY(t.playing());
    t.step(1);
    QVERIFY(!t.playing());
  }

  void rateIsClampedAndSetsTheTickInterval() {
    Timeline t;
    QCOMPARE(t.fps(), 15.0);  // the default when the study does not know its frame rate
    t.setFps(1000);
    QCOMPARE(t.fps(), 120.0);
    t.setFps(0);
    QCOMPARE(t.fps(), 0.1);
    t.setFps(std::numeric_limits<double>::quiet_NaN());
    QCOMPARE(t.fps(), 15.0);
  }

  void everyPhaseModeHoldsTheClockUntilThePhaseIsReady() {
    Timeline t;
    t.setPhaseCount(5);
    t.setFps(100);
    bool ready = false;
    t.setReadiness([&](int phase) { return phase != 1 || ready; });
    QSignalSpy wanted(&t, &Timeline::phaseWanted);
    t.play();
    // Phase 1 is not ready: the clock asks for it and stays at 0 however long it runs.
    QVERIFY(QTest::qWaitFor([&] { return wanted.count() >= 3; }, 5000));
    QCOMPARE(t.phase(), 0);
    QVERIFY(t.held());
    QCOMPARE(wanted.first().at(0).toInt(), 1);
    ready = true;
    t.readinessChanged();  // the images landed
    QCOMPARE(t.phase(), 1);
    // Then it plays on, in order, through every phase.
    QSignalSpy changed(&t, &Timeline::phaseChanged);
    QVERIFY(QTest::qWaitFor([&] { return changed.count() >= 4; }, 5000));
    for (int n = 0; n < 4; ++n) QCOMPARE(changed.at(n).at(0).toInt(), (2 + n) % 5);
  }

  void realTimeModeSkipsPhasesThatAreNotReady() {
    Timeline t;
    t.setPhaseCount(50);
    t.setFps(100);
    t.setMode(Timeline::Mode::real_time);
    t.setReadiness([](int) { return false; });
    QSignalSpy changed(&t, &Timeline::phaseChanged);
    t.play();
    QVERIFY(QTest::qWaitFor([&] { return t.phase() >= 10; }, 5000));
    QVERIFY(!t.held());
    // It followed the wall clock: nothing waited for the (never ready) images.
    QVERIFY(changed.count() >= 2);
  }

  void withoutLoopPlaybackStopsAtTheLastPhase() {
    Timeline t;
    t.setPhaseCount(3);
    t.setLoop(false);
    t.setFps(100);
    QSignalSpy playing(&t, &Timeline::playingChanged);
    t.play();
    QVERIFY(QTest::qWaitFor([&] { return !t.playing(); }, 5000));
    QCOMPARE(t.phase(), 2);
    QCOMPARE(playing.count(), 2);  // started, stopped
  }
};

QTEST_GUILESS_MAIN(TimelineTest)
#include "timeline_test.moc"
