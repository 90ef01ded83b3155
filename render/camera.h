// Pinhole (perspective) and orthographic cameras: pixel -> world ray. Pixel (x, y) has x to the
// right and y downwards (row 0 is the top of the image); its ray goes through the pixel centre
// (x + 0.5, y + 0.5). The vertical extent is the field of view (perspective) or the ortho height
// (orthographic, world units); the horizontal extent follows the image's aspect ratio.
#pragma once

#include <Eigen/Core>
#include <Eigen/Geometry>
#include <string>

namespace echo4d::render {

// origin + t·direction, t >= 0; direction has unit length.
struct Ray {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  Eigen::Vector3d direction = Eigen::Vector3d::UnitZ();
};

// Every coordinate of a camera's eye and target, and an orthographic height, lie within
// ±kMaxCameraCoordinate: the grids' own limit (recon/grid/limits.h asserts they are equal; render/
// sits below recon/ and cannot include it). Beyond it a ray's origin, which every pixel's ray
// starts from, would be refused by the casters or lose the volume in rounding.
inline constexpr double kMaxCameraCoordinate = 1e6;

class Camera {
 public:
  enum class Projection { perspective, orthographic };

  // fov_degrees in (0, 180). Throws InputError for eye == at, an up vector parallel to the view
  // direction, or non-finite values.
  static Camera perspective(const Eigen::Vector3d& eye, const Eigen::Vector3d& at,
                            const Eigen::Vector3d& up, double fov_degrees);
  // height > 0: world height of the view. Rays start on the plane through `eye` normal to the
  // view direction, so only what lies in front of that plane is seen.
  static Camera orthographic(const Eigen::Vector3d& eye, const Eigen::Vector3d& at,
                             const Eigen::Vector3d& up, double height);

  // The default view of a world box for an image of the given aspect (width / height): looking
  // along -z from the +z side (the OpenGL convention), up +y, a 30° perspective whose smaller
  // field of view just contains the box's bounding sphere, so the whole box is in the picture
  // from any aspect.
  static Camera framing(const Eigen::AlignedBox3d& box, double aspect);

  // Parses the --camera string: `;`-separated key=value pairs, keys eye=x,y,z  at=x,y,z
  // up=x,y,z  fov=DEGREES  ortho=HEIGHT (fov and ortho exclude each other). Keys left out take
  // the values of framing(box, aspect); an empty string is that default. Throws InputError
  // naming the bad part.
  static Camera parse(const std::string& spec, const Eigen::AlignedBox3d& box, double aspect);

  // The ray through pixel (x + 0.5, y + 0.5) of a width × height image. Also accepts fractional
  // pixel positions (px, py in [0, width] × [0, height]) for supersampling.
  Ray pixel_ray(double px, double py, int width, int height) const;
  Ray pixel_ray(int x, int y, int width, int height) const {
    return pixel_ray(x + 0.5, y + 0.5, width, height);
  }

  Projection projection() const { return projection_; }
  const Eigen::Vector3d& eye() const { return eye_; }
  const Eigen::Vector3d& at() const { return at_; }  // the look-at point
  const Eigen::Vector3d& forward() const { return forward_; }
  const Eigen::Vector3d& right() const { return right_; }
  const Eigen::Vector3d& up() const { return up_; }
  double fov_degrees() const { return fov_degrees_; }
  double ortho_height() const { return ortho_height_; }
  // The camera as a --camera string (round-trips through parse).
  std::string to_string() const;

 private:
  Camera() = default;
  static Camera look(const Eigen::Vector3d& eye, const Eigen::Vector3d& at,
                     const Eigen::Vector3d& up);
  Projection projection_ = Projection::perspective;
  Eigen::Vector3d eye_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d at_ = -Eigen::Vector3d::UnitZ();
  Eigen::Vector3d forward_ = -Eigen::Vector3d::UnitZ();  // unit, eye -> at
  Eigen::Vector3d right_ = Eigen::Vector3d::UnitX();     // unit, forward × up
  Eigen::Vector3d up_ = Eigen::Vector3d::UnitY();        // unit, orthogonal to forward
  double fov_degrees_ = 30;
  double ortho_height_ = 0;
  double tan_half_fov_ = 0;
};

}  // namespace echo4d::render
