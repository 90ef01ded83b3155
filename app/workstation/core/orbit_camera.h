// The camera a panel is driven with: an eye orbiting a target point, zoomed, panned, switched
// between perspective and orthographic. It produces the render::Camera every method takes, and
// its --camera text (render::Camera::to_string), so any view of the window can be rendered by
// `echo4d compare --camera ...`.
#pragma once

#include <Eigen/Geometry>
#include <string>

#include "render/camera.h"

namespace echo4d::workstation {

class OrbitCamera {
 public:
  // The three standard views (keys 1, 2, 3): along the probe axis (the y axis of the cylindrical
  // grid, looking from the probe into depth), and two side views at right angles: from +z (the
  // comparison's default view, apex at the top) and from +x.
  enum class StandardView { probe_axis = 1, side = 2, side_right = 3 };

  OrbitCamera() = default;
  // The standard view of `box` for an image of the given aspect (width / height): the same
  // distance and field of view as app::default_heart_camera, which `side` equals.
  static OrbitCamera standard(StandardView view, const Eigen::AlignedBox3d& box, double aspect);
  // From a render camera (for --camera text): eye, look-at point, up, projection.
  static OrbitCamera from(const render::Camera& camera);

  render::Camera camera() const;
  std::string text() const { return camera().to_string(); }

  // Turns the eye around the target: `yaw_degrees` about the view's up axis (dragging right
  // turns the object right), `pitch_degrees` about its right axis.
  void orbit(double yaw_degrees, double pitch_degrees);
  // Multiplies the distance to the target (perspective) or the view height (orthographic) by
  // `factor` (> 0; < 1 comes closer).
  void zoom(double factor);
  // Moves eye and target together by fractions of the view's height: right and up.
  void pan(double right_fraction, double up_fraction);
  // Perspective <-> orthographic with the same visible height at the target.
  void set_orthographic(bool orthographic);
  bool orthographic() const { return orthographic_; }

  const Eigen::Vector3d& eye() const { return eye_; }
  const Eigen::Vector3d& target() const { return target_; }
  const Eigen::Vector3d& up() const { return up_; }
  bool operator==(const OrbitCamera& other) const = default;

 private:
  double view_height_at_target() const;
  Eigen::Vector3d eye_ = Eigen::Vector3d(0, 0, 1);
  Eigen::Vector3d target_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d up_ = Eigen::Vector3d::UnitY();  // unit, orthogonal to eye - target
  double fov_degrees_ = 30;
  bool orthographic_ = false;
  double ortho_height_ = 1;
};

}  // namespace echo4d::workstation
