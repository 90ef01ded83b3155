#include "render/camera.h"

#include <charconv>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <optional>
#include <sstream>
#include <vector>

#include "render/util/error.h"

namespace echo4d::render {
namespace {

bool finite(const Eigen::Vector3d& v) {
  return v.allFinite();
}

double parse_number(const std::string& text, const std::string& what) {
  double v = 0;
  const char* begin = text.data();
  const char* end = begin + text.size();
  while (begin < end && *begin == ' ') ++begin;
  while (end > begin && end[-1] == ' ') --end;
  if (begin < end && *begin == '+') ++begin;
  const auto [ptr, ec] = std::from_chars(begin, end, v);
  if (begin == end || ec != std::errc() || ptr != end || !std::isfinite(v))
    throw InputError("--camera " + what + ": '" + text + "' is not a finite number");
  return v;
}

Eigen::Vector3d parse_vec3(const std::string& text, const std::string& what) {
  std::vector<double> values;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) values.push_back(parse_number(item, what));
  if (values.size() != 3)
    throw InputError("--camera " + what + "=" + text + ": needs three numbers x,y,z");
  return {values[0], values[1], values[2]};
}

std::string vec3_text(const Eigen::Vector3d& v) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "%.17g,%.17g,%.17g", v[0], v[1], v[2]);
  return buf;
}

}  // namespace

Camera Camera::look(const Eigen::Vector3d& eye, const Eigen::Vector3d& at,
                    const Eigen::Vector3d& up) {
  if (!finite(eye) || !finite(at) || !finite(up))
    throw InputError("camera eye, at and up must be finite");
  if (eye.cwiseAbs().maxCoeff() > kMaxCameraCoordinate ||
      at.cwiseAbs().maxCoeff() > kMaxCameraCoordinate)
    throw InputError("camera eye and at must lie within 1e6 of the origin on every axis (got eye=" +
                     vec3_text(eye) + ", at=" + vec3_text(at) + ")");
  const Eigen::Vector3d view = at - eye;
  if (!(view.norm() > 0)) throw InputError("camera eye and at must differ");
  Camera c;
  c.eye_ = eye;
  c.at_ = at;
  c.forward_ = view.normalized();
  const Eigen::Vector3d right = c.forward_.cross(up);
  // A relative test: up must not be (nearly) parallel to the view direction, or the image's
  // orientation would be decided by rounding.
  if (!(up.norm() > 0) || right.norm() < 1e-9 * up.norm())
    throw InputError("camera up vector must not be parallel to the view direction");
  c.right_ = right.normalized();
  c.up_ = c.right_.cross(c.forward_);
  return c;
}

Camera Camera::perspective(const Eigen::Vector3d& eye, const Eigen::Vector3d& at,
                           const Eigen::Vector3d& up, double fov_degrees) {
  if (!std::isfinite(fov_degrees) || !(fov_degrees > 0) || !(fov_degrees < 180))
    throw InputError("camera fov must be in (0, 180) degrees");
  Camera c = look(eye, at, up);
  c.projection_ = Projection::perspective;
  c.fov_degrees_ = fov_degrees;
  c.tan_half_fov_ = std::tan(0.5 * fov_degrees * std::numbers::pi / 180.0);
  return c;
}

Camera Camera::orthographic(const Eigen::Vector3d& eye, const Eigen::Vector3d& at,
                            const Eigen::Vector3d& up, double height) {
  if (!std::isfinite(height) || !(height > 0) || height > 2 * kMaxCameraCoordinate)
    throw InputError("camera ortho height must be > 0 and at most 2e6");
  Camera c = look(eye, at, up);
  c.projection_ = Projection::orthographic;
  c.ortho_height_ = height;
  return c;
}

Camera Camera::framing(const Eigen::AlignedBox3d& box, double aspect) {
  constexpr double kFov = 30;
  const Eigen::Vector3d center = box.center();
  const double radius = std::max(0.5 * box.diagonal().norm(), 1e-12);
  // The smaller of the two half-angles must hold the bounding sphere.
  const double tan_half_v = std::tan(0.5 * kFov * std::numbers::pi / 180.0);
  const double tan_half = aspect < 1 ? tan_half_v * aspect : tan_half_v;
  const double half_angle = std::atan(tan_half);
  const double distance = radius / std::sin(half_angle);
  return perspective(center + distance * Eigen::Vector3d::UnitZ(), center, Eigen::Vector3d::UnitY(),
                     kFov);
}

Camera Camera::parse(const std::string& spec, const Eigen::AlignedBox3d& box, double aspect) {
  const Camera fallback = framing(box, aspect);
  Eigen::Vector3d eye = fallback.eye_, at = fallback.at_, up = fallback.up_;
  std::optional<double> fov, ortho;
  bool has_up = false;
  std::stringstream ss(spec);
  std::string part;
  while (std::getline(ss, part, ';')) {
    if (part.find_first_not_of(' ') == std::string::npos) continue;
    const auto eq = part.find('=');
    if (eq == std::string::npos)
      throw InputError("--camera: '" + part + "' is not key=value (keys: eye, at, up, fov, ortho)");
    std::string key = part.substr(0, eq);
    key.erase(0, key.find_first_not_of(' '));
    key.erase(key.find_last_not_of(' ') + 1);
    const std::string value = part.substr(eq + 1);
    if (key == "eye") {
      eye = parse_vec3(value, key);
    } else if (key == "at") {
      at = parse_vec3(value, key);
    } else if (key == "up") {
      up = parse_vec3(value, key);
      has_up = true;
    } else if (key == "fov") {
      fov = parse_number(value, key);
    } else if (key == "ortho") {
      ortho = parse_number(value, key);
    } else {
      throw InputError("--camera: unknown key '" + key + "' (keys: eye, at, up, fov, ortho)");
    }
  }
  if (fov && ortho) throw InputError("--camera: give fov (perspective) or ortho, not both");
  // A defaulted up that happens to be parallel to a given view direction (looking straight
  // down y) is replaced by +z rather than rejected: the user never chose it.
  const Eigen::Vector3d view = at - eye;
  if (!has_up && view.norm() > 0 && view.normalized().cross(up).norm() < 1e-6)
    up = Eigen::Vector3d::UnitZ();
  try {
    if (ortho) return orthographic(eye, at, up, *ortho);
    return perspective(eye, at, up, fov.value_or(fallback.fov_degrees_));
  } catch (const InputError& e) {
    throw InputError(std::string("--camera '") + spec + "': " + e.what());
  }
}

Ray Camera::pixel_ray(double px, double py, int width, int height) const {
  const double aspect = static_cast<double>(width) / height;
  // Screen coordinates in [-1, 1] vertically, [-aspect, aspect] horizontally.
  const double sx = (2.0 * px / width - 1.0) * aspect;
  const double sy = 1.0 - 2.0 * py / height;
  Ray ray;
  if (projection_ == Projection::perspective) {
    ray.origin = eye_;
    ray.direction =
        (forward_ + (sx * tan_half_fov_) * right_ + (sy * tan_half_fov_) * up_).normalized();
  } else {
    const double half = 0.5 * ortho_height_;
    ray.origin = eye_ + (sx * half) * right_ + (sy * half) * up_;
    ray.direction = forward_;
  }
  return ray;
}

std::string Camera::to_string() const {
  std::string s = "eye=" + vec3_text(eye_) + ";at=" + vec3_text(at_) + ";up=" + vec3_text(up_);
  char buf[64];
  if (projection_ == Projection::perspective)
    std::snprintf(buf, sizeof buf, ";fov=%.17g", fov_degrees_);
  else
    std::snprintf(buf, sizeof buf, ";ortho=%.17g", ortho_height_);
  return s + buf;
}

}  // namespace echo4d::render
