// The render service off the GUI thread: a final image equals a direct render_view of the same
// view (bit for bit) and lands in the cache; a repeated view comes from the cache; a cancelled
// job returns without delivering or caching anything; a newer request cancels an older one; a
// failing method becomes renderFailed, never a crash; a changed mapping never serves an old image.
#include "app/workstation/core/render_service.h"

#include <QSignalSpy>
#include <QTemporaryDir>
#include <QTest>

#include "app/pipeline/compare.h"
#include "app/workstation/core/study_source.h"
#include "recon/grid/rect_volume.h"
#include "tests/support/synthetic_volumes.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;
using echo4d::workstation::testing::sample;

namespace {

ViewSpec view(const std::string& method, int size) {
  ViewSpec v;
  v.method = method;
  v.width = v.height = size;
  v.mapping = echo4d::recon::EchoMapping::preset("myocardium");
  return v;
}

bool same_layers(const echo4d::render::Image& a, const echo4d::render::Image& b) {
  if (a.layer_names() != b.layer_names()) return false;
  for (const std::string& name : a.layer_names())
    if (a.layer(name) != b.layer(name)) return false;
  return true;
}

}  // namespace

class RenderServiceTest : public QObject {
  Q_OBJECT

 private slots:
  void theSampleStudyOpensWithItsPhasesAndTiming() {
    const auto s = sample();
    QCOMPARE(s->kind(), StudySource::Kind::raw);
    QCOMPARE(s->phase_count(), 8);
    QCOMPARE(s->grid_text(), std::string("64 x 120 x 48 (r, y, phi)"));
    // probe.json: interval_s 0.1, so 10 phases per second and phase k at k * 100 ms.
    QVERIFY(s->frame_rate().has_value());
    QCOMPARE(*s->frame_rate(), 10.0);
    QCOMPARE(*s->phase_time_s(3), 3 * 0.1);
  }

  void aFinalImageEqualsADirectRenderAndIsCached() {
    RenderService service;
    service.setSource(sample());
    const ViewSpec v = view("cylcp", 48);
    QSignalSpy ready(&service, &RenderService::imageReady);
    const quint64 ticket = service.submit(0, v, Stage::final, RenderService::Priority::visible);
    QVERIFY(ticket > 0);
    QVERIFY(ready.wait(60000));
    const auto image = ready.first().at(2).value<std::shared_ptr<const ViewImage>>();
    QCOMPARE(ready.first().at(1).toULongLong(), ticket);
    SceneStore scenes;
    const ViewImage direct = render_view(*sample(), scenes, v, {});
    QVERIFY(same_layers(image->image, direct.image));
    QVERIFY(image->certified);
    QCOMPARE(image->stats.unmet_pixels, 0L);
    QVERIFY(service.cache().contains(v.key()));
    // The same view again: answered from the cache before submit returns.
    ready.clear();
    QCOMPARE(service.submit(0, v, Stage::final, RenderService::Priority::visible), quint64{0});
    QCOMPARE(ready.count(), 1);
    QCOMPARE(ready.first().at(2).value<std::shared_ptr<const ViewImage>>(), image);
  }

  void aCancelledJobReturnsWithoutDeliveringOrCaching() {
    RenderService service;
    service.setSource(sample());
    const ViewSpec slow = view("cylaeb", 384);
    QSignalSpy ready(&service, &RenderService::imageReady);
    QSignalSpy cancelled(&service, &RenderService::jobCancelled);
    QSignalSpy progress(&service, &RenderService::progress);
    const quint64 ticket = service.submit(0, slow, Stage::final, RenderService::Priority::visible);
    QVERIFY(progress.wait(60000));  // it is running
    service.cancel(0);
    QVERIFY(QTest::qWaitFor([&] { return cancelled.count() > 0; }, 10000));
    QCOMPARE(cancelled.first().at(1).toULongLong(), ticket);
    QVERIFY(QTest::qWaitFor([&] { return service.pending() == 0; }, 10000));
    // A later job's delivery comes after anything the cancelled one could have queued.
    const ViewSpec marker = view("cylpc", 8);
    service.submit(1, marker, Stage::final, RenderService::Priority::visible);
    QVERIFY(ready.wait(30000));
    QCOMPARE(ready.count(), 1);
    QCOMPARE(ready.first().at(0).toInt(), 1);
    QVERIFY(!service.cache().contains(slow.key()));
  }

  void aNewerRequestOfThePanelCancelsTheOlder() {
    RenderService service;
    service.setSource(sample());
    QSignalSpy ready(&service, &RenderService::imageReady);
    QSignalSpy cancelled(&service, &RenderService::jobCancelled);
    const quint64 first =
        service.submit(0, view("cylaeb", 320), Stage::final, RenderService::Priority::visible);
    const ViewSpec newer = view("cylpc", 32);
    const quint64 second = service.submit(0, newer, Stage::final, RenderService::Priority::visible);
    QVERIFY(QTest::qWaitFor([&] { return ready.count() > 0; }, 60000));
    QCOMPARE(ready.count(), 1);
    QCOMPARE(ready.first().at(1).toULongLong(), second);
    QVERIFY(QTest::qWaitFor([&] { return cancelled.count() > 0; }, 10000));
    QCOMPARE(cancelled.first().at(1).toULongLong(), first);
    // Another panel's job is not touched.
    ready.clear();
    service.submit(1, view("cylpc", 24), Stage::final, RenderService::Priority::visible);
    service.submit(2, view("cylpc", 20), Stage::final, RenderService::Priority::visible);
    QVERIFY(QTest::qWaitFor([&] { return ready.count() == 2; }, 60000));
  }

  void aFailingRenderIsReportedAndTheServiceGoesOn() {
    RenderService service;
    service.setSource(sample());
    QSignalSpy failed(&service, &RenderService::renderFailed);
    QSignalSpy ready(&service, &RenderService::imageReady);
    service.submit(0, view("cylpc:step=-1", 32), Stage::final, RenderService::Priority::visible);
    QVERIFY(failed.wait(30000));
    QVERIFY(failed.first().at(2).toString().contains("step"));
    service.submit(0, view("cylpc", 32), Stage::final, RenderService::Priority::visible);
    QVERIFY(ready.wait(30000));
  }

  void aChangedMappingNeverServesTheOldImage() {
    RenderService service;
    service.setSource(sample());
    QSignalSpy ready(&service, &RenderService::imageReady);
    ViewSpec v = view("cylpc", 40);
    service.submit(0, v, Stage::final, RenderService::Priority::visible);
    QVERIFY(ready.wait(30000));
    const auto before = ready.takeFirst().at(2).value<std::shared_ptr<const ViewImage>>();
    v.mapping.level = 0.5;
    QVERIFY(service.submit(0, v, Stage::final, RenderService::Priority::visible) > 0);
    QVERIFY(ready.wait(30000));
    const auto after = ready.takeFirst().at(2).value<std::shared_ptr<const ViewImage>>();
    QVERIFY(!same_layers(before->image, after->image));
    QCOMPARE(after->view.mapping.level, 0.5);
  }

  void aProgressiveMethodShowsEachPassThenTheFinal() {
    QTemporaryDir dir;
    const std::filesystem::path vti = dir.filePath("ct.vti").toStdString();
    echo4d::grid::write_vti(vti, echo4d::recon::ct_phantom({40, 32, 24}));
    RenderService service;
    service.setSource(StudySource::open(vti));
    QSignalSpy ready(&service, &RenderService::imageReady);
    ViewSpec v = view("aeb", 48);
    service.submit(0, v, Stage::final, RenderService::Priority::visible);
    QVERIFY(QTest::qWaitFor(
        [&] { return !ready.isEmpty() && ready.last().at(3).value<Stage>() == Stage::final; },
        120000));
    // Passes first (each a complete certified image at a tighter tolerance), the final last.
    QVERIFY(ready.count() >= 2);
    double last_tolerance = 1e300;
    for (int n = 0; n + 1 < ready.count(); ++n) {
      QCOMPARE(ready.at(n).at(3).value<Stage>(), Stage::refining);
      const auto pass = ready.at(n).at(2).value<std::shared_ptr<const ViewImage>>();
      QCOMPARE(pass->pass, n);
      QVERIFY(pass->tolerance < last_tolerance);
      last_tolerance = pass->tolerance;
    }
    const auto final_image = ready.last().at(2).value<std::shared_ptr<const ViewImage>>();
    QCOMPARE(final_image->stats.unmet_pixels, 0L);
    QVERIFY(final_image->stats.widest_error <= final_image->tolerance);
  }

  void scenesOfTwoOpeningsAreNeverShared() {
    // Two openings of the same folder are two studies: a mapped volume built for one (say by a
    // render that finished after the study was replaced) is never served for the other.
    const auto a = StudySource::open(testing::sample_study_dir());
    const auto b = StudySource::open(testing::sample_study_dir());
    QVERIFY(a->id() != b->id());
    SceneStore scenes;
    const ViewSpec v = view("cylpc", 16);
    const auto camera = echo4d::app::comparison_camera("", a->bounds(), 1.0);
    const auto from_a = scenes.scene(*a, v, camera, nullptr);
    QCOMPARE(scenes.scene(*a, v, camera, nullptr), from_a);
    QVERIFY(scenes.scene(*b, v, camera, nullptr) != from_a);
  }

  void replacingTheStudyCancelsAndEmptiesTheCache() {
    RenderService service;
    service.setSource(sample());
    QSignalSpy ready(&service, &RenderService::imageReady);
    const ViewSpec v = view("cylpc", 32);
    service.submit(0, v, Stage::final, RenderService::Priority::visible);
    QVERIFY(ready.wait(30000));
    QVERIFY(service.cache().size() == 1);
    service.setSource(sample());
    QCOMPARE(service.cache().size(), std::size_t{0});
    QCOMPARE(service.sceneBytes(), std::size_t{0});
  }
};

QTEST_GUILESS_MAIN(RenderServiceTest)
#include "render_service_test.moc"
