#include "app/workstation/core/orbit_camera.h"

#include <cmath>
#include <numbers>

#include "app/pipeline/compare.h"
#include "render/util/error.h"

namespace echo4d::workstation {

namespace {

double radians(double degrees) {
  return degrees * std::numbers::pi / 180.0;
}

}  // namespace

OrbitCamera OrbitCamera::standard(StandardView view, const Eigen::AlignedBox3d& box,
                                  double aspect) {
  // The side view is the comparison's default; the others turn its eye about the target so the
  // whole cylinder stays in the picture (the distance fits the bounding sphere).
  OrbitCamera c = from(app::default_heart_camera(box, aspect));
  const Eigen::Vector3d offset = c.eye_ - c.target_;
  const double distance = offset.norm();
  switch (view) {
    case StandardView::side:
      break;
    case StandardView::side_right:
      c.eye_ = c.target_ + Eigen::Vector3d(distance, 0, 0);
      c.up_ = Eigen::Vector3d(0, -1, 0);
      break;
    case StandardView::probe_axis:
      // From the probe (depth 0, the smallest y) looking into depth, +z up on the screen.
      c.eye_ = c.target_ + Eigen::Vector3d(0, -distance, 0);
      c.up_ = Eigen::Vector3d(0, 0, 1);
      break;
  }
  return c;
}

OrbitCamera OrbitCamera::from(const render::Camera& camera) {
  OrbitCamera c;
  c.eye_ = camera.eye();
  c.target_ = camera.at();
  c.up_ = camera.up();
  c.orthographic_ = camera.projection() == render::Camera::Projection::orthographic;
  if (c.orthographic_) {
    c.ortho_height_ = camera.ortho_height();
  } else {
    c.fov_degrees_ = camera.fov_degrees();
    c.ortho_height_ = c.view_height_at_target();
  }
  return c;
}

render::Camera OrbitCamera::camera() const {
  return orthographic_ ? render::Camera::orthographic(eye_, target_, up_, ortho_height_)
                       : render::Camera::perspective(eye_, target_, up_, fov_degrees_);
}

double OrbitCamera::view_height_at_target() const {
  return 2.0 * (eye_ - target_).norm() * std::tan(radians(0.5 * fov_degrees_));
}

void OrbitCamera::orbit(double yaw_degrees, double pitch_degrees) {
  const Eigen::Vector3d offset = eye_ - target_;
  const Eigen::Vector3d forward = -offset.normalized();
  const Eigen::Vector3d right = forward.cross(up_).normalized();
  // Dragging right moves the eye left around the target, so the object turns with the hand.
  const Eigen::Quaterniond turn =
      Eigen::Quaterniond(Eigen::AngleAxisd(radians(-yaw_degrees), up_)) *
      Eigen::Quaterniond(Eigen::AngleAxisd(radians(-pitch_degrees), right));
  eye_ = target_ + turn * offset;
  up_ = (turn * up_).normalized();
  // Re-orthogonalise against rounding drift over many small turns.
  const Eigen::Vector3d f = (target_ - eye_).normalized();
  up_ = (up_ - up_.dot(f) * f).normalized();
}

namespace {

// render::Camera refuses eyes and targets beyond its coordinate range (render/camera.h): a zoom
// or pan that would leave it is not taken, so the view stops at the edge instead of failing.
bool within_camera_range(const Eigen::Vector3d& p) {
  return p.cwiseAbs().maxCoeff() <= render::kMaxCameraCoordinate;
}

}  // namespace

void OrbitCamera::zoom(double factor) {
  ECHO4D_CHECK(factor > 0 && std::isfinite(factor));
  if (orthographic_) {
    if (ortho_height_ * factor <= 2 * render::kMaxCameraCoordinate) ortho_height_ *= factor;
  } else {
    const Eigen::Vector3d eye = target_ + factor * (eye_ - target_);
    if (within_camera_range(eye) && (eye - target_).norm() > 0) eye_ = eye;
  }
}

void OrbitCamera::pan(double right_fraction, double up_fraction) {
  const double height = orthographic_ ? ortho_height_ : view_height_at_target();
  const Eigen::Vector3d forward = (target_ - eye_).normalized();
  const Eigen::Vector3d right = forward.cross(up_).normalized();
  const Eigen::Vector3d shift = height * (right_fraction * right + up_fraction * up_);
  if (!within_camera_range(eye_ + shift) || !within_camera_range(target_ + shift)) return;
  eye_ += shift;
  target_ += shift;
}

void OrbitCamera::set_orthographic(bool orthographic) {
  if (orthographic == orthographic_) return;
  if (orthographic) {
    ortho_height_ = view_height_at_target();
  } else {
    // The distance that shows the same height at the target with the field of view kept.
    double distance = 0.5 * ortho_height_ / std::tan(radians(0.5 * fov_degrees_));
    const Eigen::Vector3d back = (eye_ - target_).normalized();
    // Closer where the distance would leave the camera's coordinate range.
    for (int halvings = 0; halvings < 64 && !within_camera_range(target_ + distance * back);
         ++halvings)
      distance *= 0.5;
    eye_ = target_ + distance * back;
  }
  orthographic_ = orthographic;
}

}  // namespace echo4d::workstation
