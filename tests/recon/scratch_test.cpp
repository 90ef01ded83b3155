// The casters' explicit per-thread scratch (CpScratch, AebScratch, FtbScratch, CylCpScratch,
// CylAebScratch, CylMipScratch): one scratch reused across a sequence of rays gives bit for bit
// what a fresh scratch per ray (a null pointer) gives. The scratch holds capacity only, never
// state that outlives a ray.
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include "recon/cylindrical/cyl_aeb.h"
#include "recon/cylindrical/cyl_hierarchy.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/cylindrical/cyl_piece.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_hierarchy.h"
#include "recon/rectilinear/rect_raycast.h"
#include "tests/recon/cyl_reference.h"
#include "tests/support/synthetic_volumes.h"

namespace echo4d::recon {
namespace {

bool same(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

void expect_same(const render::CertifiedRay& a, const render::CertifiedRay& b,
                 const std::string& where) {
  EXPECT_TRUE(same(a.intensity.lower, b.intensity.lower) &&
              same(a.intensity.estimate, b.intensity.estimate) &&
              same(a.intensity.upper, b.intensity.upper))
      << where;
  EXPECT_TRUE(same(a.transparency.lower, b.transparency.lower) &&
              same(a.transparency.estimate, b.transparency.estimate) &&
              same(a.transparency.upper, b.transparency.upper))
      << where;
  EXPECT_EQ(a.met, b.met) << where;
  EXPECT_EQ(a.quadratures, b.quadratures) << where;
  EXPECT_EQ(a.refinements, b.refinements) << where;
  EXPECT_EQ(a.span_depth, b.span_depth) << where;
}

std::vector<render::Ray> camera_rays(const render::Camera& camera, int w, int h) {
  std::vector<render::Ray> rays;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) rays.push_back(camera.pixel_ray(x, y, w, h));
  return rays;
}

TEST(Scratch, RectilinearCastersReuseGivesTheSameResults) {
  const grid::RectVolume v = cloud_grid_scene(16);
  const RectHierarchy h(v);
  const render::Camera camera = render::Camera::framing(v.bounds(), 1.2);
  const std::vector<render::Ray> rays = camera_rays(camera, 12, 10);
  CpOptions cp;
  cp.tolerance = 1e-3;
  AebOptions aeb;
  aeb.tolerance = 1e-3;
  CpScratch cp_scratch;
  AebScratch aeb_scratch;
  FtbScratch ftb_scratch;
  for (std::size_t n = 0; n < rays.size(); ++n) {
    const std::string where = "ray " + std::to_string(n);
    expect_same(cast_cp(v, rays[n], cp, nullptr, &cp_scratch), cast_cp(v, rays[n], cp),
                "cp " + where);
    expect_same(cast_aeb(h, rays[n], aeb, nullptr, nullptr, &aeb_scratch),
                cast_aeb(h, rays[n], aeb), "aeb " + where);
    expect_same(cast_ftb(h, rays[n], FtbOptions{1e-3}, nullptr, &ftb_scratch),
                cast_ftb(h, rays[n], FtbOptions{1e-3}), "ftb " + where);
  }
}

TEST(Scratch, CylindricalCastersReuseGivesTheSameResults) {
  const grid::CylindricalVolume v =
      cyl_reference::random_volume(cyl_reference::small_grid(), 4711, 0.4, 1.0);
  const CylField field(v);
  const CylHierarchy h(v);
  std::vector<render::Ray> rays;
  for (int n = 0; n < 24; ++n) {
    const double a = 0.27 * n, b = 0.61 * n + 1;
    const Eigen::Vector3d origin(9 * std::cos(a), -1.5 + 0.13 * n, 9 * std::sin(a));
    // Towards points near the axis, and every fifth ray past the volume (a miss).
    const Eigen::Vector3d target = n % 5 == 4 ? Eigen::Vector3d(origin.x(), 40, origin.z())
                                              : Eigen::Vector3d(std::cos(b), 0.1, std::sin(b));
    rays.push_back(render::Ray{origin, (target - origin).normalized()});
  }
  CylCpScratch cp_scratch, pcb_scratch;
  CylAebScratch aeb_scratch;
  CylMipScratch mip_scratch;
  CylPieceScratch piece_scratch;
  CylCpOptions pcb{1e-3};
  pcb.method = CylCpOptions::Method::pcb;
  for (std::size_t n = 0; n < rays.size(); ++n) {
    const std::string where = "ray " + std::to_string(n);
    expect_same(cast_cylcp(field, rays[n], CylCpOptions{1e-3}, &cp_scratch),
                cast_cylcp(field, rays[n], CylCpOptions{1e-3}), "cylcp " + where);
    expect_same(cast_cylcp(field, rays[n], pcb, &pcb_scratch), cast_cylcp(field, rays[n], pcb),
                "cylcp pcb " + where);
    expect_same(cast_cylaeb(field, h, rays[n], CylAebOptions{1e-3}, nullptr, &aeb_scratch),
                cast_cylaeb(field, h, rays[n], CylAebOptions{1e-3}), "cylaeb " + where);
    expect_same(cast_cylmip(field, rays[n], CylMipOptions{1e-3}, &mip_scratch),
                cast_cylmip(field, rays[n], CylMipOptions{1e-3}), "cylmip " + where);
    const CylRayGeometry geometry(rays[n]);
    const CylPieceBounds a = cyl_piece_bounds(field, geometry, 1.0, 9.0, &piece_scratch);
    const CylPieceBounds b = cyl_piece_bounds(field, geometry, 1.0, 9.0);
    EXPECT_TRUE(same(a.sigma.lower, b.sigma.lower) && same(a.sigma.upper, b.sigma.upper) &&
                same(a.emission.lower, b.emission.lower) &&
                same(a.emission.upper, b.emission.upper))
        << "piece bounds " << where;
  }
}

}  // namespace
}  // namespace echo4d::recon
