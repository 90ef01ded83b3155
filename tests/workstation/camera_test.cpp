// The orbit camera against closed forms: the side view is the comparison's default camera, a
// full turn comes back, zoom and pan invert, the projection switch keeps the visible height, and
// the --camera text round-trips (so View > Copy camera reproduces the view headless).
#include <QTest>
#include <cmath>

#include "app/pipeline/compare.h"
#include "app/workstation/core/orbit_camera.h"

using echo4d::workstation::OrbitCamera;

namespace {

const Eigen::AlignedBox3d kBox(Eigen::Vector3d(-57, 2, -57), Eigen::Vector3d(57, 109, 57));

double distance(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return (a - b).norm();
}

}  // namespace

class CameraTest : public QObject {
  Q_OBJECT

 private slots:
  void theSideViewIsTheComparisonsDefaultCamera() {
    for (double aspect : {1.0, 16.0 / 9.0, 0.5}) {
      const OrbitCamera c = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, aspect);
      QCOMPARE(c.text(), echo4d::app::default_heart_camera(kBox, aspect).to_string());
    }
  }

  void standardViewsLookAtTheCentreFromTheSameDistanceAtRightAngles() {
    const Eigen::Vector3d centre = kBox.center();
    const OrbitCamera axis = OrbitCamera::standard(OrbitCamera::StandardView::probe_axis, kBox, 1);
    const OrbitCamera side = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, 1);
    const OrbitCamera right = OrbitCamera::standard(OrbitCamera::StandardView::side_right, kBox, 1);
    const double d = distance(side.eye(), centre);
    for (const OrbitCamera* c : {&axis, &side, &right}) {
      QVERIFY(distance(c->target(), centre) < 1e-12);
      QVERIFY(std::fabs(distance(c->eye(), centre) - d) < 1e-9 * d);
    }
    const auto dir = [&](const OrbitCamera& c) { return (c.eye() - centre).normalized(); };
    QVERIFY(std::fabs(dir(axis).dot(dir(side))) < 1e-12);
    QVERIFY(std::fabs(dir(axis).dot(dir(right))) < 1e-12);
    QVERIFY(std::fabs(dir(side).dot(dir(right))) < 1e-12);
    // Along the probe axis: from depth 0 (small y) into depth.
    QVERIFY(dir(axis).y() < -0.999);
  }

  void aFullTurnInSmallStepsComesBack() {
    OrbitCamera c = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, 1);
    const OrbitCamera start = c;
    for (int n = 0; n < 720; ++n) c.orbit(0.5, 0);
    QVERIFY(distance(c.eye(), start.eye()) < 1e-9 * distance(start.eye(), start.target()));
    QVERIFY(distance(c.up(), start.up()) < 1e-9);
    // A quarter turn to the right puts the eye on the -x side (the object turns with the hand).
    c = start;
    c.orbit(90, 0);
    const Eigen::Vector3d offset = (c.eye() - c.target()).normalized();
    QVERIFY(std::fabs(offset.norm() - 1) < 1e-12);
    QVERIFY(std::fabs(std::fabs(offset.x()) - 1) < 1e-9);
    // Pitching keeps up orthogonal to the view.
    c.orbit(0, 37);
    QVERIFY(std::fabs(c.up().dot((c.target() - c.eye()).normalized())) < 1e-12);
  }

  void zoomAndPanInvert() {
    OrbitCamera c = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, 1);
    const OrbitCamera start = c;
    c.zoom(0.5);
    QVERIFY(std::fabs(distance(c.eye(), c.target()) - 0.5 * distance(start.eye(), start.target())) <
            1e-9);
    c.zoom(2);
    c.pan(0.25, -0.1);
    QVERIFY(distance(c.target(), start.target()) > 1);
    c.pan(-0.25, 0.1);
    QVERIFY(distance(c.eye(), start.eye()) < 1e-9);
    QVERIFY(distance(c.target(), start.target()) < 1e-9);
  }

  // render::Camera refuses eyes beyond ±1e6 (render/camera.h): zooming and panning out stop at
  // that edge and the camera stays valid, however far the user scrolls.
  void zoomAndPanStopAtTheCameraRange() {
    for (bool ortho : {false, true}) {
      OrbitCamera c = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, 1);
      c.set_orthographic(ortho);
      for (int i = 0; i < 200; ++i) c.zoom(1.5);
      for (int i = 0; i < 200; ++i) c.pan(0.5, 0.5);
      const echo4d::render::Camera camera = c.camera();  // throws if out of range
      QVERIFY(camera.eye().cwiseAbs().maxCoeff() <= echo4d::render::kMaxCameraCoordinate);
      QVERIFY(camera.at().cwiseAbs().maxCoeff() <= echo4d::render::kMaxCameraCoordinate);
      c.set_orthographic(!ortho);  // switching keeps it in range too
      QVERIFY(c.camera().eye().cwiseAbs().maxCoeff() <= echo4d::render::kMaxCameraCoordinate);
    }
  }

  void orthographicKeepsTheVisibleHeightAndSwitchesBack() {
    OrbitCamera c = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, 1);
    const OrbitCamera start = c;
    const double height = 2 * distance(c.eye(), c.target()) * std::tan(15.0 * M_PI / 180);
    c.set_orthographic(true);
    QVERIFY(c.orthographic());
    QVERIFY(std::fabs(c.camera().ortho_height() - height) < 1e-9 * height);
    c.set_orthographic(false);
    QVERIFY(distance(c.eye(), start.eye()) < 1e-9 * height);
  }

  void theCameraTextRoundTrips() {
    OrbitCamera c = OrbitCamera::standard(OrbitCamera::StandardView::side, kBox, 1.25);
    c.orbit(33, -12);
    c.zoom(0.8);
    c.pan(0.1, 0.05);
    for (bool ortho : {false, true}) {
      c.set_orthographic(ortho);
      // Eye and target are printed exactly (%.17g); up is re-orthogonalised by the camera, so
      // it may move in its last bits: every pixel ray agrees to rounding.
      const echo4d::render::Camera direct = c.camera();
      const echo4d::render::Camera back = echo4d::render::Camera::parse(c.text(), kBox, 1.25);
      QCOMPARE(back.eye(), direct.eye());
      QCOMPARE(back.at(), direct.at());
      QCOMPARE(back.projection(), direct.projection());
      for (auto [x, y] : {std::pair{0, 0}, std::pair{199, 0}, std::pair{57, 131}}) {
        const auto a = direct.pixel_ray(x, y, 200, 160), b = back.pixel_ray(x, y, 200, 160);
        QVERIFY(distance(a.origin, b.origin) < 1e-12 * a.origin.norm());
        QVERIFY(distance(a.direction, b.direction) < 1e-14);
      }
    }
  }
};

QTEST_GUILESS_MAIN(CameraTest)
#include "camera_test.moc"
