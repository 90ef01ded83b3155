// `echo4d ray --method cylpc|cylcp|cylaeb` on cylindrical NRRD volumes through the real binary: the
// same JSON contract as for .vti volumes, with certified bounds containing closed forms (a constant
// medium: I = ε/σ·(1 − e^{−σL}) over the chord; an emission linear in y with σ = 0: I = L·ε at
// the chord's midpoint), the coverage file found by the study's naming or given explicitly, and
// bad invocations answered with exit status 2 and a message.
#include <gtest/gtest.h>

#include <QJsonObject>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "recon/grid/nrrd_io.h"
#include "tests/app/cli_harness.h"
#include "tests/app/cyl_volume_files.h"

namespace echo4d::testing {
namespace {

using echo4d::grid::CylindricalGrid;
using echo4d::grid::CylindricalVolume;

CylindricalGrid test_grid() {
  CylindricalGrid g;
  g.nr = 5;
  g.ny = 4;
  g.nphi = 16;
  g.dr = 1.5;  // R = 6
  g.y0 = -3;
  g.dy = 2;  // y in [-3, 3]
  g.phi0 = 0.1;
  return g;
}

constexpr double kSigma = 0.5, kEmission = 2.0;
constexpr double kSlope = 0.25, kIntercept = 1.0;  // linear case: ε = 1 + 0.25·y, σ = 0

// Writes the fields and coverage files (study naming: NAME.nrrd + NAME_coverage.nrrd).
fs::path write_volume(const ScratchDir& dir, const std::string& name, bool linear) {
  const CylindricalGrid g = test_grid();
  CylindricalVolume v(g, {"absorption", "emission"});
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        v.at(0, i, j, k) = linear ? 0.0f : static_cast<float>(kSigma);
        v.at(1, i, j, k) = static_cast<float>(linear ? kIntercept + kSlope * g.y(j) : kEmission);
      }
  return write_measured_volume(dir.path(), name, v);
}

// Chord [t0, t1] of the ray origin + t·unit(direction) through the cylinder r <= 6, assuming it
// stays inside the y range (the test rays do).
void chord(const double o[3], const double d_raw[3], double& t0, double& t1) {
  const long double n =
      std::sqrt((long double)d_raw[0] * d_raw[0] + (long double)d_raw[1] * d_raw[1] +
                (long double)d_raw[2] * d_raw[2]);
  const long double dx = d_raw[0] / n, dz = d_raw[2] / n;
  const long double a = dx * dx + dz * dz, b = o[0] * dx + o[2] * dz,
                    c = (long double)o[0] * o[0] + (long double)o[2] * o[2] - 36;
  const long double s = std::sqrt(b * b - a * c);
  t0 = static_cast<double>(std::max<long double>(0, (-b - s) / a));
  t1 = static_cast<double>((-b + s) / a);
}

std::string ray_line(int id, const double o[3], const double d[3]) {
  std::ostringstream os;
  os.precision(17);
  os << "{\"id\": " << id << ", \"origin\": [" << o[0] << "," << o[1] << "," << o[2]
     << "], \"direction\": [" << d[0] << "," << d[1] << "," << d[2] << "]}\n";
  return os.str();
}

struct TestRay {
  double o[3], d[3];
};

const std::vector<TestRay> kRays = {
    {{-20, 0.2, 0.5}, {1, 0, 0}},     // across, off the axis
    {{-15, -1, -9}, {1, 0.05, 0.6}},  // oblique, rising in y
    {{0, 0.5, 0}, {0.3, -0.02, -1}},  // eye on the axis, inside
    {{-10, 1, 0}, {1, 0, 0}},         // exactly through the axis
};

// kRays as DIR/rays.jsonl, ids 0, 1, ...
void write_test_rays(const ScratchDir& dir) {
  std::string batch;
  for (std::size_t n = 0; n < kRays.size(); ++n)
    batch += ray_line(static_cast<int>(n), kRays[n].o, kRays[n].d);
  std::ofstream(dir / "rays.jsonl") << batch;
}

TEST(RayCylCli, CertifiedBoundsContainTheConstantMediumClosedForm) {
  ScratchDir dir{"ray_cyl"};
  const fs::path volume = write_volume(dir, "phase_00", false);
  write_test_rays(dir);
  const double tol = 1e-6;
  for (const std::string method : {"cylcp", "cylaeb"}) {
    const JsonCliRun r =
        run_echo4d_json("ray --volume '" + volume.string() + "' --method " + method +
                            " --tol 1e-6 --batch '" + (dir / "rays.jsonl").string() + "'",
                        dir.path());
    ASSERT_EQ(r.status, 0) << r.err;
    ASSERT_EQ(r.objects.size(), kRays.size());
    for (std::size_t n = 0; n < kRays.size(); ++n) {
      SCOPED_TRACE(method + " ray " + std::to_string(n));
      const QJsonObject& line = r.objects[n];
      EXPECT_EQ(line.value("id").toInt(), static_cast<int>(n));
      double t0, t1;
      chord(kRays[n].o, kRays[n].d, t0, t1);
      const double exact = kEmission / kSigma * -std::expm1(-kSigma * (t1 - t0));
      EXPECT_LE(line.value("lower").toDouble(), exact);
      EXPECT_GE(line.value("upper").toDouble(), exact);
      EXPECT_LE(line.value("upper").toDouble() - line.value("lower").toDouble(), tol);
      EXPECT_TRUE(line.value("met").toBool());
      EXPECT_NEAR(line.value("transparency").toDouble(), std::exp(-kSigma * (t1 - t0)), 1e-9);
      // A constant medium needs no refinement in cylaeb: the root's bounds are already exact.
      EXPECT_GE(line.value("segments").toInt(), method == "cylcp" ? 1 : 0);
    }
  }

  // cylpc: a constant medium is integrated exactly by constant pieces (up to rounding).
  const JsonCliRun pc =
      run_echo4d_json("ray --volume '" + volume.string() + "' --method cylpc --batch '" +
                          (dir / "rays.jsonl").string() + "'",
                      dir.path());
  ASSERT_EQ(pc.status, 0) << pc.err;
  ASSERT_EQ(pc.objects.size(), kRays.size());
  for (std::size_t n = 0; n < kRays.size(); ++n) {
    double t0, t1;
    chord(kRays[n].o, kRays[n].d, t0, t1);
    EXPECT_NEAR(pc.objects[n].value("estimate").toDouble(),
                kEmission / kSigma * -std::expm1(-kSigma * (t1 - t0)), 1e-12);
    EXPECT_FALSE(pc.objects[n].contains("lower"));
  }
}

TEST(RayCylCli, LinearEmissionClosedFormWithExplicitCoverage) {
  ScratchDir dir{"ray_cyl"};
  const fs::path volume = write_volume(dir, "linear", true);
  fs::rename(dir / "linear_coverage.nrrd", dir / "mask.nrrd");  // not the default name
  const TestRay& ray = kRays[1];
  std::ostringstream args;
  args.precision(17);
  args << "ray --volume '" << volume.string() << "' --coverage '" << (dir / "mask.nrrd").string()
       << "' --method cylcp --tol 1e-4 --origin " << ray.o[0] << "," << ray.o[1] << "," << ray.o[2]
       << " --direction " << ray.d[0] << "," << ray.d[1] << "," << ray.d[2];
  const JsonCliRun r = run_echo4d_json(args.str(), dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  ASSERT_EQ(r.objects.size(), 1u);
  double t0, t1;
  chord(ray.o, ray.d, t0, t1);
  const double norm = std::sqrt(ray.d[0] * ray.d[0] + ray.d[1] * ray.d[1] + ray.d[2] * ray.d[2]);
  const double y_mid = ray.o[1] + 0.5 * (t0 + t1) * ray.d[1] / norm;
  const double exact = (t1 - t0) * (kIntercept + kSlope * y_mid);
  EXPECT_LE(r.objects[0].value("lower").toDouble(), exact);
  EXPECT_GE(r.objects[0].value("upper").toDouble(), exact);
  EXPECT_LE(r.objects[0].value("upper").toDouble() - r.objects[0].value("lower").toDouble(), 1e-4);
  // σ = 0: T = 1, enclosed within the outward rounding of compositing (each interval product
  // steps one ulp down, over ~1e4 pieces at this tolerance).
  EXPECT_GE(r.objects[0].value("transparency_lower").toDouble(), 1 - 1e-9);
  EXPECT_EQ(r.objects[0].value("transparency_upper").toDouble(), 1.0);
}

TEST(RayCylCli, BadInvocationsAreExitStatusTwo) {
  ScratchDir dir{"ray_cyl"};
  const fs::path volume = write_volume(dir, "phase_00", false);
  const std::string one_ray = " --origin -20,0,0.5 --direction 1,0,0";
  // No coverage file under the default name.
  fs::copy_file(volume, dir / "lonely.nrrd");
  JsonCliRun r = run_echo4d_json(
      "ray --volume '" + (dir / "lonely.nrrd").string() + "' --method cylcp --tol 1e-3" + one_ray,
      dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("lonely_coverage.nrrd"), std::string::npos) << r.err;
  // Options of other methods.
  r = run_echo4d_json(
      "ray --volume '" + volume.string() + "' --method cylcp --tol 1e-3 --rule simpson" + one_ray,
      dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--rule"), std::string::npos) << r.err;
  r = run_echo4d_json("ray --volume '" + volume.string() + "' --method cylpc --tol 1e-3" + one_ray,
                      dir.path());
  EXPECT_EQ(r.status, 2);
  r = run_echo4d_json("ray --volume '" + volume.string() + "' --method cylcp" + one_ray,
                      dir.path());  // no --tol
  EXPECT_EQ(r.status, 2);
  // A bad line among good ones: answered in place, exit status 2.
  std::ofstream(dir / "rays.jsonl") << ray_line(7, kRays[0].o, kRays[0].d) << "{not json\n";
  r = run_echo4d_json("ray --volume '" + volume.string() + "' --method cylpc --batch '" +
                          (dir / "rays.jsonl").string() + "'",
                      dir.path());
  EXPECT_EQ(r.status, 2);
  ASSERT_EQ(r.objects.size(), 2u);
  EXPECT_EQ(r.objects[0].value("id").toInt(), 7);
  EXPECT_TRUE(r.objects[1].contains("error"));
  // A mapped-intensity volume (no absorption/emission fields) is refused with the field names.
  CylindricalVolume echo(test_grid(), {"intensity"});
  echo4d::grid::write_nrrd_fields(dir / "echo.nrrd", echo, 0, echo4d::grid::NrrdEncoding::raw);
  echo4d::grid::write_nrrd_coverage(dir / "echo_coverage.nrrd", echo, 0,
                                    echo4d::grid::NrrdEncoding::raw);
  r = run_echo4d_json(
      "ray --volume '" + (dir / "echo.nrrd").string() + "' --method cylcp --tol 1e-3" + one_ray,
      dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("absorption"), std::string::npos) << r.err;
}

// Issue 18: an origin around 1e155 never returned in cylcp and cylpc and held back every later
// line of the batch; cylaeb certified a lower bound above the exact value. Such an origin is now
// refused on its own line (the others answered in order, exit 2), and a direction of any finite
// length is the same ray.
TEST(RayCylCli, FarOriginsAreRefusedPerLine) {
  ScratchDir dir{"ray_cyl"};
  const fs::path volume = write_volume(dir, "phase_00", false);
  const double far[3] = {-1e155, 0.2, 0.5}, huge_d[3] = {1e300, 0, 0}, tiny_d[3] = {1e-310, 0, 0};
  std::ofstream(dir / "rays.jsonl")
      << ray_line(1, far, kRays[0].d) << ray_line(2, kRays[0].o, kRays[0].d)
      << ray_line(3, kRays[0].o, huge_d) << ray_line(4, kRays[0].o, tiny_d);
  for (const std::string method : {"cylpc", "cylcp", "cylaeb"}) {
    const JsonCliRun r = run_echo4d_json("ray --volume '" + volume.string() + "' --method " +
                                             method + (method == "cylpc" ? "" : " --tol 1e-6") +
                                             " --batch '" + (dir / "rays.jsonl").string() + "'",
                                         dir.path());
    EXPECT_EQ(r.status, 2) << method << ": " << r.err;
    ASSERT_EQ(r.objects.size(), 4u) << method << ": " << r.out;
    EXPECT_EQ(r.objects[0].value("id").toInt(), 1);
    EXPECT_NE(r.objects[0].value("error").toString().toStdString().find("origin"),
              std::string::npos)
        << r.out;
    for (int n = 1; n < 4; ++n) {
      EXPECT_EQ(r.objects[n].value("id").toInt(), n + 1);
      EXPECT_FALSE(r.objects[n].contains("error")) << method << ": " << r.out;
      EXPECT_EQ(r.objects[n].value("estimate").toDouble(),
                r.objects[1].value("estimate").toDouble())
          << method << ": " << r.out;
    }
  }
}

// Issue 18: --tol 1e-300 passed the command line and then failed an internal check in cylcp
// (exit 1, the whole batch lost). Every ray is now answered, unmet, its bounds still holding.
TEST(RayCylCli, AToleranceBelowReachIsAnsweredUnmet) {
  ScratchDir dir{"ray_cyl"};
  const fs::path volume = write_volume(dir, "phase_00", false);
  write_test_rays(dir);
  for (const std::string method : {"cylcp", "cylaeb"}) {
    const JsonCliRun r =
        run_echo4d_json("ray --volume '" + volume.string() + "' --method " + method +
                            " --tol 1e-300 --batch '" + (dir / "rays.jsonl").string() + "'",
                        dir.path());
    ASSERT_EQ(r.status, 0) << method << ": " << r.err;
    ASSERT_EQ(r.objects.size(), kRays.size());
    for (std::size_t n = 0; n < kRays.size(); ++n) {
      double t0, t1;
      chord(kRays[n].o, kRays[n].d, t0, t1);
      const double exact = kEmission / kSigma * -std::expm1(-kSigma * (t1 - t0));
      EXPECT_FALSE(r.objects[n].value("met").toBool()) << method;
      EXPECT_LE(r.objects[n].value("lower").toDouble(), exact) << method;
      EXPECT_GE(r.objects[n].value("upper").toDouble(), exact) << method;
    }
  }
}

}  // namespace
}  // namespace echo4d::testing
