// Cameras: geometry of pixel rays against hand-derived values, the default framing (every box
// corner projects inside the image), the --camera string and its errors.
#include "render/camera.h"

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>

#include "render/util/error.h"

namespace echo4d::render {
namespace {

double degrees_between(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::clamp(a.normalized().dot(b.normalized()), -1.0, 1.0)) * 180 /
         std::numbers::pi;
}

TEST(Camera, PerspectiveCentreAndEdgeRays) {
  const Eigen::Vector3d eye(1, 2, 10), at(1, 2, 0);
  const Camera c = Camera::perspective(eye, at, {0, 1, 0}, 40);
  // Odd size: the centre pixel's ray goes straight at `at`.
  const Ray centre = c.pixel_ray(50, 50, 101, 101);
  EXPECT_EQ(centre.origin, eye);
  EXPECT_NEAR((centre.direction - Eigen::Vector3d(0, 0, -1)).norm(), 0, 1e-15);
  // The top edge of the image (py = 0) is fov/2 above the axis, the left edge (px = 0) is
  // atan(aspect·tan(fov/2)) to the left.
  const Ray top = c.pixel_ray(50.5, 0.0, 101, 101);
  EXPECT_NEAR(degrees_between(top.direction, at - eye), 20, 1e-12);
  EXPECT_GT(top.direction.y(), 0);  // row 0 is at the top: +y
  const Camera wide = Camera::perspective(eye, at, {0, 1, 0}, 40);
  const Ray left = wide.pixel_ray(0.0, 50.0, 200, 100);
  const double expected =
      std::atan(2 * std::tan(20 * std::numbers::pi / 180)) * 180 / std::numbers::pi;
  EXPECT_NEAR(degrees_between(left.direction, at - eye), expected, 1e-12);
  EXPECT_LT(left.direction.x(), 0);  // column 0 is on the left: -x when looking along -z
  EXPECT_NEAR(left.direction.norm(), 1, 1e-15);
}

TEST(Camera, OrthographicRaysAreParallelAndSpanTheHeight) {
  const Camera c = Camera::orthographic({0, 0, 5}, {0, 0, 0}, {0, 1, 0}, 4);
  const Ray a = c.pixel_ray(0.0, 0.0, 20, 10);
  const Ray b = c.pixel_ray(20.0, 10.0, 20, 10);
  EXPECT_EQ(a.direction, b.direction);
  EXPECT_NEAR((a.direction - Eigen::Vector3d(0, 0, -1)).norm(), 0, 1e-15);
  EXPECT_NEAR(a.origin.y() - b.origin.y(), 4, 1e-14);  // height 4 from top to bottom
  EXPECT_NEAR(b.origin.x() - a.origin.x(), 8, 1e-14);  // aspect 2: width 8
  EXPECT_NEAR(a.origin.z(), 5, 1e-15);
}

TEST(Camera, FramingKeepsEveryBoxCornerInTheImage) {
  const Eigen::AlignedBox3d box(Eigen::Vector3d(-1, 2, 3), Eigen::Vector3d(5, 4, 10));
  for (double aspect : {0.5, 1.0, 2.5}) {
    const Camera c = Camera::framing(box, aspect);
    EXPECT_GT(c.eye().z(), box.max().z());  // outside, on the +z side
    const double tan_half = std::tan(0.5 * c.fov_degrees() * std::numbers::pi / 180);
    for (int corner = 0; corner < 8; ++corner) {
      const Eigen::Vector3d p = box.corner(static_cast<Eigen::AlignedBox3d::CornerType>(corner));
      const Eigen::Vector3d v = p - c.eye();
      const double depth = v.dot(c.forward());
      ASSERT_GT(depth, 0);
      const double sx = v.dot(c.right()) / (depth * tan_half * aspect);
      const double sy = v.dot(c.up()) / (depth * tan_half);
      EXPECT_LE(std::fabs(sx), 1.0) << "aspect " << aspect;
      EXPECT_LE(std::fabs(sy), 1.0) << "aspect " << aspect;
    }
  }
}

TEST(Camera, ParsesTheCommandLineString) {
  const Eigen::AlignedBox3d box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  const Camera c = Camera::parse("eye=0,0,5; at=0,0,0;up=0,1,0;fov=25", box, 1);
  EXPECT_EQ(c.projection(), Camera::Projection::perspective);
  EXPECT_EQ(c.eye(), Eigen::Vector3d(0, 0, 5));
  EXPECT_EQ(c.fov_degrees(), 25);
  const Camera o = Camera::parse("ortho=3;eye=2,0,0;at=0,0,0", box, 1);
  EXPECT_EQ(o.projection(), Camera::Projection::orthographic);
  EXPECT_EQ(o.ortho_height(), 3);
  // Default and round trip.
  const Camera d = Camera::parse("", box, 1.5);
  const Camera f = Camera::framing(box, 1.5);
  EXPECT_EQ(d.eye(), f.eye());
  const Camera r = Camera::parse(c.to_string(), box, 1);
  EXPECT_EQ(r.eye(), c.eye());
  EXPECT_EQ(r.forward(), c.forward());
  EXPECT_EQ(r.fov_degrees(), c.fov_degrees());
  // Looking straight down y with the default up: up becomes +z instead of an error.
  const Camera down = Camera::parse("eye=0.5,9,0.5;at=0.5,0,0.5", box, 1);
  EXPECT_NEAR(std::fabs(down.up().z()), 1, 1e-12);
}

TEST(Camera, RejectsBadStrings) {
  const Eigen::AlignedBox3d box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  for (const char* bad :
       {"eye=1,2", "eye=a,b,c", "fov=0", "fov=180", "ortho=-1", "zoom=2", "fov=30;ortho=2",
        "eye=0,0,0;at=0,0,0", "eye=0,0,5;at=0,0,0;up=0,0,1", "eye", "fov=nan"}) {
    EXPECT_THROW(Camera::parse(bad, box, 1), InputError) << bad;
  }
}

// Beyond ±1e6 a pixel ray's origin is outside what the casters accept: refused with the reason,
// not with "up vector must not be parallel" (which an eye at 1e155 used to report).
TEST(Camera, EyesAndTargetsBeyondTheCoordinateRangeAreRefused) {
  const Eigen::AlignedBox3d box(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 1, 1));
  for (const char* far :
       {"eye=0,0,1e155", "eye=0,0,1000001", "eye=0,0,5;at=0,-2e6,0", "eye=0,0,5;ortho=3e6"}) {
    try {
      Camera::parse(far, box, 1);
      ADD_FAILURE() << far << " accepted";
    } catch (const InputError& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.find("within 1e6") != std::string::npos ||
                  what.find("at most 2e6") != std::string::npos)
          << far << ": " << what;
    }
  }
  EXPECT_NO_THROW(Camera::parse("eye=0,0,999999", box, 1));
}

}  // namespace
}  // namespace echo4d::render
