// The cut-away (issue 16) in the window: the CutAway value (crop clamped to the volume, a crop
// of the whole volume being none, the view plane through the chosen depth), its region reaching
// the RenderRequest (a panel's image is the registry's clipped render, bit for bit, and a crop
// of half the volume empties the rays that lie only in that half and leaves the certified
// intervals of rays that never reach it consistent with the unclipped ones), and the window's
// dock: a crop slider re-renders every panel, back at the volume's bounds the image is the
// unclipped one again, a method without cut-away support shows why instead of an image, a held
// slider's previews are of the clipped volume too, and Reset restores everything.
#include "app/workstation/core/cut_away.h"

#include <QAction>
#include <QCheckBox>
#include <QPushButton>
#include <QSignalSpy>
#include <QSlider>
#include <QTest>

#include "app/pipeline/compare.h"
#include "app/workstation/core/view_render.h"
#include "app/workstation/ui/main_window.h"
#include "render/util/error.h"
#include "tests/workstation/sample_study.h"

using namespace echo4d::workstation;
using echo4d::workstation::testing::sample;
namespace render = echo4d::render;
namespace methods = echo4d::methods;

namespace {

bool same_layers(const render::Image& a, const render::Image& b) {
  if (a.layer_names() != b.layer_names()) return false;
  for (const std::string& name : a.layer_names())
    if (a.layer(name) != b.layer(name)) return false;
  return true;
}

ViewSpec view(const std::string& method, int size) {
  ViewSpec v;
  v.method = method;
  v.width = v.height = size;
  v.mapping = echo4d::recon::EchoMapping::preset("myocardium");
  return v;
}

// A composite cylindrical method that does not honour a cut-away, from the registry (none
// hard-coded: the list of those that do grows); empty when every one does.
std::string method_without_clips() {
  for (const std::string& name : view_method_names(methods::GridKind::cylindrical, false))
    if (!methods::MethodRegistry::builtin().find(name)->info().clips) return name;
  return {};
}

// Any cylindrical view method without a cut-away, composite first, then the MIP ones (which do
// not honour it today); the view of it set to its mode.
bool any_view_without_clips(ViewSpec& v) {
  for (const bool mip : {false, true})
    for (const std::string& name : view_method_names(methods::GridKind::cylindrical, mip))
      if (!methods::MethodRegistry::builtin().find(name)->info().clips) {
        v.method = name;
        v.mip = mip;
        return true;
      }
  return false;
}

// The crop of the sample study's volume that removes its +x half.
Eigen::AlignedBox3d half_crop(const Eigen::AlignedBox3d& bounds) {
  Eigen::AlignedBox3d box = bounds;
  box.max().x() = bounds.center().x();
  return box;
}

// Where each pixel's ray runs inside the volume, relative to the plane x = cut: only below it
// (never reaches the removed half), only above it (all of it removed), or both.
enum class Side { kept, removed, both, misses };
std::vector<Side> sides(const ViewSpec& v, double cut) {
  const Eigen::AlignedBox3d bounds = sample()->bounds();
  const render::Camera camera =
      echo4d::app::comparison_camera(v.camera, bounds, static_cast<double>(v.width) / v.height);
  render::ClipRegion whole;
  whole.crop = bounds;
  std::vector<Side> out;
  for (int y = 0; y < v.height; ++y)
    for (int x = 0; x < v.width; ++x) {
      const render::Ray ray = camera.pixel_ray(x, y, v.width, v.height);
      double t0 = 0, t1 = 1e300;
      if (!render::clip_range(whole, ray, t0, t1)) {
        out.push_back(Side::misses);
        continue;
      }
      const double x0 = (ray.origin + t0 * ray.direction).x();
      const double x1 = (ray.origin + t1 * ray.direction).x();
      const double margin = 1e-6 * bounds.diagonal().norm();
      out.push_back(std::max(x0, x1) < cut - margin   ? Side::kept
                    : std::min(x0, x1) > cut + margin ? Side::removed
                                                      : Side::both);
    }
  return out;
}

// The crop of half the volume as the clipped and unclipped certified images show it: rays only
// in the removed half integrate nothing (some of them saw tissue before), rays that never reach
// it keep certified intervals that overlap the unclipped ones (both hold the same exact value).
void checkHalfCrop(const render::Image& clipped, const render::Image& whole, const ViewSpec& v,
                   double cut) {
  const std::vector<Side> side = sides(v, cut);
  const auto& est = clipped.layer("estimate");
  const auto& lo = clipped.layer("lower");
  const auto& hi = clipped.layer("upper");
  const auto& west = whole.layer("estimate");
  const auto& wlo = whole.layer("lower");
  const auto& whi = whole.layer("upper");
  int kept_lit = 0, emptied = 0, changed = 0;
  for (std::size_t p = 0; p < side.size(); ++p) {
    if (side[p] == Side::removed) {
      QCOMPARE(est[p], 0.0f);
      QCOMPARE(hi[p], 0.0f);
      if (west[p] > 0) ++emptied;
    } else if (side[p] == Side::kept) {
      QVERIFY2(lo[p] <= whi[p] && wlo[p] <= hi[p],
               qPrintable(QString("pixel %1: [%2, %3] vs unclipped [%4, %5]")
                              .arg(p)
                              .arg(lo[p])
                              .arg(hi[p])
                              .arg(wlo[p])
                              .arg(whi[p])));
      if (west[p] > 0) ++kept_lit;
    }
    if (lo[p] > whi[p] || hi[p] < wlo[p]) ++changed;
  }
  // Not vacuous: both sides of the image hold tissue, and the crop really changed pixels.
  QVERIFY2(kept_lit > 20, qPrintable(QString::number(kept_lit)));
  QVERIFY2(emptied > 20, qPrintable(QString::number(emptied)));
  QVERIFY2(changed > 20, qPrintable(QString::number(changed)));
}

bool waitFinal(MainWindow& w) {
  return QTest::qWaitFor([&] { return w.allFinal(); }, 120000);
}

}  // namespace

class CutAwayTest : public QObject {
  Q_OBJECT

 private slots:
  void aCropOfTheWholeVolumeIsNoCutAway() {
    const Eigen::AlignedBox3d b = sample()->bounds();
    CutAway c = CutAway::whole(b);
    QVERIFY(!c.active());
    QVERIFY(!c.region().active());
    // Larger than the volume: clamped to it, so still none.
    c.set_crop(Eigen::AlignedBox3d(b.min() - Eigen::Vector3d::Constant(5),
                                   b.max() + Eigen::Vector3d::Constant(5)));
    QVERIFY(!c.active());
    QVERIFY(c.crop.isApprox(b, 0));
    c.set_crop(half_crop(b));
    QVERIFY(c.active());
    QVERIFY(c.region().crop.has_value());
    QVERIFY(!c.region().plane.has_value());
    QCOMPARE(c.region().crop->max().x(), b.center().x());
    // A min above its max lifts the max.
    Eigen::AlignedBox3d crossed = b;
    crossed.min().y() = b.center().y() + 1;
    crossed.max().y() = b.center().y() - 1;
    c.set_crop(crossed);
    QCOMPARE(c.crop.min().y(), b.center().y() + 1);
    QCOMPARE(c.crop.max().y(), b.center().y() + 1);
    // --crop and --clip: the same clamping, the plane as given.
    render::ClipRegion given;
    given.crop = Eigen::AlignedBox3d(b.min() - Eigen::Vector3d::Ones(), b.max());
    given.plane = render::ClipPlane{Eigen::Vector3d(0, 2, 0), 3};
    const CutAway from = CutAway::from_region(b, given);
    QVERIFY(!from.crops());
    QVERIFY(from.plane_on);
    QCOMPARE(from.region().plane->normal, Eigen::Vector3d(0, 2, 0));
    QCOMPARE(from.region().plane->offset, 3.0);
  }

  void clipToViewPlaneCutsWhatLiesInFrontOfTheChosenDepth() {
    const Eigen::AlignedBox3d b = sample()->bounds();
    const Eigen::Vector3d c = b.center();
    CutAway cut = CutAway::whole(b);
    // A fresh plane passes through the centre (depth 0) until it is moved.
    QVERIFY(std::abs(cut.plane_depth()) < 1e-12);
    const Eigen::Vector3d view(1, 2, -2);  // not unit: only its direction counts
    const Eigen::Vector3d v = view.normalized();
    cut.clip_to_view(view, 4);
    QVERIFY(cut.plane_on);
    QVERIFY(cut.plane.normal.isApprox(-v, 1e-15));
    QVERIFY(std::abs(cut.plane_depth() - 4) < 1e-12);
    // The plane passes 4 mm beyond the centre along the view; the centre (in front of it, on
    // the eye's side) is cut away, a point farther along the view is kept.
    const render::ClipPlane& p = cut.plane;
    QVERIFY(std::abs(p.normal.dot(c + 4 * v) - p.offset) < 1e-12);
    QVERIFY(p.normal.dot(c) > p.offset);
    QVERIFY(p.normal.dot(c + 5 * v) <= p.offset);
    cut.set_plane_depth(-3);
    QVERIFY(std::abs(p.normal.dot(c - 3 * v) - p.offset) < 1e-12);
    QVERIFY(p.normal.dot(c) <= p.offset);
  }

  void theCacheKeyCarriesAnActiveRegionOnly() {
    const Eigen::AlignedBox3d b = sample()->bounds();
    ViewSpec v = view("cylcp", 32);
    const std::string plain = v.key();
    v.clip = CutAway::whole(b).region();
    QCOMPARE(v.key(), plain);
    CutAway cut = CutAway::whole(b);
    cut.set_crop(half_crop(b));
    v.clip = cut.region();
    const std::string cropped = v.key();
    QVERIFY(cropped != plain);
    cut.plane_on = true;
    v.clip = cut.region();
    QVERIFY(v.key() != cropped && v.key() != plain);
  }

  void theCutAwayReachesTheRenderRequest() {
    const ViewSpec plain = view("cylcp", 48);
    ViewSpec cropped = plain;
    CutAway cut = CutAway::whole(sample()->bounds());
    cut.set_crop(half_crop(sample()->bounds()));
    cropped.clip = cut.region();
    SceneStore scenes;
    const ViewImage whole = render_view(*sample(), scenes, plain, {});
    const ViewImage clipped = render_view(*sample(), scenes, cropped, {});
    // The panel's image is the registry's render with that clip in its request, bit for bit.
    const auto [method, spec] =
        parse_view_method(cropped.method, methods::GridKind::cylindrical, false);
    const render::Camera camera = echo4d::app::comparison_camera("", sample()->bounds(), 1.0);
    const echo4d::grid::CylindricalVolume mapped =
        echo4d::app::map_for_view(sample()->echo(0), false, cropped.mapping, camera);
    const methods::Scene scene(mapped);
    const auto prepared = method->prepare(scene, spec, methods::MethodDefaults{});
    methods::RenderRequest request(camera, 48, 48);
    request.clip = cut.region();
    request.tolerance =
        echo4d::app::anchored_view_tolerance(*method, *prepared, request, cropped.rel_tol);
    QCOMPARE(clipped.tolerance, request.tolerance);
    QVERIFY(same_layers(clipped.image, method->render(*prepared, request).image));
    checkHalfCrop(clipped.image, whole.image, cropped, cut.crop.max().x());
  }

  void aMethodWithoutCutAwaySupportIsRefusedNotRenderedWhole() {
    ViewSpec v = view("", 32);
    if (!any_view_without_clips(v)) QSKIP("every cylindrical view method honours a cut-away");
    const std::string name = v.method;
    QVERIFY(cut_away_refusal(v, methods::GridKind::cylindrical).empty());  // no cut-away
    CutAway cut = CutAway::whole(sample()->bounds());
    cut.plane_on = true;
    v.clip = cut.region();
    QCOMPARE(cut_away_refusal(v, methods::GridKind::cylindrical), name + ": no cut-away support");
    SceneStore scenes;
    try {
      (void)render_view(*sample(), scenes, v, {});
      QFAIL("rendered the whole volume");
    } catch (const echo4d::InputError& e) {
      QCOMPARE(std::string(e.what()), name + ": no cut-away support");
    }
    // A clipping method is not refused.
    v.method = "cylcp";
    v.mip = false;
    QVERIFY(cut_away_refusal(v, methods::GridKind::cylindrical).empty());
  }

  void theDockCropsEveryPanelAndResetRestores() {
    const std::string other = method_without_clips();
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(48, 48);
    setup.methods = {"cylcp", other.empty() ? std::string("cylaeb") : other};
    setup.layout = "1x2";
    MainWindow w(setup);
    w.setSource(sample());
    w.show();  // the Reset button is clicked, as a person clicks it
    QVERIFY(QTest::qWaitForWindowExposed(&w));
    QVERIFY(waitFinal(w));
    const auto plain0 = w.panel(0)->canvas()->image();
    const auto plain1 = w.panel(1)->canvas()->image();
    QVERIFY(plain0 && plain1);
    const ViewSpec plain_view = w.viewFor(0, 0);
    QVERIFY(!plain_view.clip.active());

    CutAwayDock* dock = w.cutAwayDock();
    QVERIFY(dock != nullptr);
    QCOMPARE(dock->cutAway().bounds.min(), sample()->bounds().min());
    QSlider* xmax = dock->cropSlider(0, true);
    QCOMPARE(xmax->objectName(), QString("cropxmax"));
    QCOMPARE(xmax->value(), CutAwayDock::kCropSteps);
    QSignalSpy changed(dock, &CutAwayDock::cutAwayChanged);
    xmax->setValue(CutAwayDock::kCropSteps / 2);
    QCOMPARE(changed.count(), 1);
    // Every panel's view has the same region: the dock's.
    const double cut = dock->cutAway().crop.max().x();
    QVERIFY(std::abs(cut - sample()->bounds().center().x()) < 1e-9);
    for (int i = 0; i < 2; ++i) {
      const ViewSpec v = w.viewFor(i, 0);
      QVERIFY(v.clip.crop.has_value());
      QCOMPARE(v.clip.crop->max().x(), cut);
    }
    QVERIFY(waitFinal(w));
    const auto cropped = w.panel(0)->canvas()->image();
    QVERIFY(cropped && cropped->view.clip.active());
    checkHalfCrop(cropped->image, plain0->image, w.viewFor(0, 0), cut);
    if (!other.empty()) {
      // The method without cut-away support says so instead of showing the whole volume.
      const ViewCanvas* c = w.panel(1)->canvas();
      QVERIFY(c->image() == nullptr);
      QCOMPARE(c->notice(), QString::fromStdString(other + ": no cut-away support"));
      QCOMPARE(c->label(), c->notice());
    } else {
      checkHalfCrop(w.panel(1)->canvas()->image()->image, plain1->image, w.viewFor(1, 0), cut);
    }

    // Back at the volume's bounds: no cut-away, and (rendered again, not from the cache) the
    // unclipped image, bit for bit.
    w.service().cache().clear();
    xmax->setValue(CutAwayDock::kCropSteps);
    QVERIFY(!dock->cutAway().active());
    QCOMPARE(w.viewFor(0, 0).key(), plain_view.key());
    QVERIFY(waitFinal(w));
    QVERIFY(w.panel(0)->canvas()->image() != plain0);  // a new render
    QVERIFY(same_layers(w.panel(0)->canvas()->image()->image, plain0->image));
    QVERIFY(same_layers(w.panel(1)->canvas()->image()->image, plain1->image));
    QVERIFY(w.panel(1)->canvas()->notice().isEmpty());

    // The plane facing the camera through the centre: the front half is cut away.
    QAction* to_view = w.findChild<QAction*>("clipToViewPlane");
    QVERIFY(to_view != nullptr);
    to_view->trigger();
    const ViewSpec planed = w.viewFor(0, 0);
    QVERIFY(planed.clip.plane.has_value() && !planed.clip.crop.has_value());
    const render::Camera camera = w.camera(0).camera();
    QVERIFY(planed.clip.plane->normal.isApprox(-camera.forward(), 1e-15));
    QVERIFY(std::abs(planed.clip.plane->normal.dot(sample()->bounds().center()) -
                     planed.clip.plane->offset) < 1e-9);
    QVERIFY(dock->planeBox()->isChecked());
    QVERIFY(waitFinal(w));
    const auto& front_cut = w.panel(0)->canvas()->image()->image;
    int disjoint = 0;
    for (std::size_t p = 0; p < front_cut.pixel_count(); ++p)
      if (front_cut.layer("lower")[p] > plain0->image.layer("upper")[p] ||
          front_cut.layer("upper")[p] < plain0->image.layer("lower")[p])
        ++disjoint;
    QVERIFY2(disjoint > 20, qPrintable(QString::number(disjoint)));
    if (!other.empty()) QVERIFY(!w.panel(1)->canvas()->notice().isEmpty());

    // Reset: the whole volume, no plane, the unclipped images.
    xmax->setValue(CutAwayDock::kCropSteps / 4);
    QVERIFY(dock->cutAway().crops());
    auto* reset = dock->findChild<QPushButton*>("resetCutAway");
    QVERIFY(reset != nullptr);
    QTest::mouseClick(reset, Qt::LeftButton);
    QVERIFY(!dock->cutAway().active());
    QVERIFY(!dock->planeBox()->isChecked());
    QCOMPARE(xmax->value(), CutAwayDock::kCropSteps);
    QCOMPARE(dock->cropSlider(0, false)->value(), 0);
    QCOMPARE(w.viewFor(0, 0).key(), plain_view.key());
    QVERIFY(waitFinal(w));
    QVERIFY(same_layers(w.panel(0)->canvas()->image()->image, plain0->image));
    QVERIFY(same_layers(w.panel(1)->canvas()->image()->image, plain1->image));
  }

  void aHeldSliderPreviewsTheCutAwayNotTheWholeVolume() {
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(32, 32);
    setup.methods = {"cylcp"};
    setup.layout = "1x1";
    MainWindow w(setup);
    w.setSource(sample());
    QVERIFY(waitFinal(w));
    CutAwayDock* dock = w.cutAwayDock();
    QSlider* zmax = dock->cropSlider(2, true);
    QSignalSpy changed(dock, &CutAwayDock::cutAwayChanged);
    QSignalSpy ready(&w.service(), &RenderService::imageReady);
    zmax->setSliderDown(true);  // as while the mouse holds it
    zmax->setValue(CutAwayDock::kCropSteps / 2);
    QCOMPARE(changed.count(), 1);
    QCOMPARE(changed.first().at(0).toBool(), true);
    // The quick preview method ignores a cut-away (or not: whichever is used must honour it):
    // the preview is of the clipped volume, at the preview's size.
    QVERIFY(QTest::qWaitFor(
        [&] {
          for (const QList<QVariant>& r : ready)
            if (r.at(3).value<Stage>() == Stage::preview) return true;
          return false;
        },
        60000));
    for (const QList<QVariant>& r : ready) {
      const auto image = r.at(2).value<std::shared_ptr<const ViewImage>>();
      QVERIFY(image->view.clip.active());
      QVERIFY(cut_away_refusal(image->view, methods::GridKind::cylindrical).empty());
      if (r.at(3).value<Stage>() == Stage::preview)
        QCOMPARE(image->view.width, 32 / kPreviewDivisor);
    }
    zmax->setSliderDown(false);  // let go: the final
    QCOMPARE(changed.last().at(0).toBool(), false);
    QVERIFY(waitFinal(w));
    QVERIFY(w.panel(0)->canvas()->image()->view.clip.crop.has_value());
  }

  void aCropFaceMovedPastTheOtherTakesItAlong() {
    WindowSetup setup;
    setup.use_settings = false;
    setup.render_size = QSize(16, 16);
    setup.methods = {"cylcp"};
    setup.layout = "1x1";
    MainWindow w(setup);
    w.setSource(sample());
    CutAwayDock* dock = w.cutAwayDock();
    dock->cropSlider(2, true)->setValue(50);
    dock->cropSlider(2, false)->setValue(120);
    QCOMPARE(dock->cropSlider(2, true)->value(), 120);
    QCOMPARE(dock->cutAway().crop.min().z(), dock->cutAway().crop.max().z());
    // The depth slider moves the plane along its normal, the offset box follows.
    dock->planeBox()->setChecked(true);
    dock->depthSlider()->setValue(50);  // 5 mm past the centre
    QVERIFY(std::abs(dock->cutAway().plane_depth() - 50 * CutAwayDock::kDepthStep) < 1e-9);
    QVERIFY(std::abs(dock->offsetBox()->value() - dock->cutAway().plane.offset) < 1e-3);
    // A zero normal is refused, as --clip refuses it; the last good one stays.
    const Eigen::Vector3d normal = dock->cutAway().plane.normal;
    QSignalSpy changed(dock, &CutAwayDock::cutAwayChanged);
    for (const char* bad : {"0,0,0", "1,2", "1,x,2"}) {
      dock->normalEdit()->setText(bad);
      emit dock->normalEdit()->editingFinished();
      QCOMPARE(dock->cutAway().plane.normal, normal);
      QVERIFY(dock->normalEdit()->toolTip().startsWith("not a normal"));
    }
    QCOMPARE(changed.count(), 0);
    dock->normalEdit()->setText("1, 0, -1");
    emit dock->normalEdit()->editingFinished();
    QCOMPARE(changed.count(), 1);
    QCOMPARE(dock->cutAway().plane.normal, Eigen::Vector3d(1, 0, -1));
    QCOMPARE(w.viewFor(0, 0).clip.plane->normal, Eigen::Vector3d(1, 0, -1));
  }
};

QTEST_MAIN(CutAwayTest)
#include "cut_away_test.moc"
