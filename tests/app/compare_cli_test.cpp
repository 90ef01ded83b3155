// `echo4d compare` on a sorted study: phase selection, outputs, and bad input that writes nothing.
#include <gtest/gtest.h>

#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>

#include "render/image_io.h"
#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

class CompareCli : public ::testing::Test {
 protected:
  void SetUp() override {
    const CliRun r =
        run_echo4d("sort --manifest " + quoted(kSample / "manifest.csv") + " --probe " +
                       quoted(kSample / "probe.json") + " --out " + quoted(dir_ / "study"),
                   dir_.path());
    ASSERT_EQ(r.status, 0) << r.err;
  }
  ScratchDir dir_{"compare"};
};

TEST_F(CompareCli, RendersTheChosenPhasesWithTheChosenMethods) {
  const fs::path out = dir_ / "cmp";
  const CliRun r = run_echo4d("compare --study " + quoted(dir_ / "study") + " --phases 5,1 " +
                                  "--methods resample-pc,cylpc --size 20x16 --out " + quoted(out),
                              dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(out / "report.json"))).object();
  const QJsonArray phases = report["phases"].toArray();
  ASSERT_EQ(phases.size(), 2);
  EXPECT_EQ(phases[0].toObject()["phase"].toInt(), 5);
  EXPECT_EQ(phases[1].toObject()["phase"].toInt(), 1);
  const QJsonArray methods = phases[0].toObject()["methods"].toArray();
  ASSERT_EQ(methods.size(), 3);  // the reference first, then the two asked for
  EXPECT_EQ(methods[0].toObject()["method"].toString(), "cylcp");  // the default reference
  EXPECT_EQ(methods[1].toObject()["method"].toString(), "resample-pc");
  EXPECT_EQ(methods[2].toObject()["method"].toString(), "cylpc");
  for (const char* f : {"montage.png", "report.csv", "phase_05/cylpc.exr", "phase_01/cylpc.png",
                        "phase_01/cylcp.exr"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
}

// The issue's own command line: `resample` alone is resampling then the certified caster, the
// same numbers as `resample-cp`, labelled and filed as written.
TEST_F(CompareCli, ResampleAloneIsResampleCp) {
  const fs::path out = dir_ / "resample";
  const CliRun r =
      run_echo4d("compare --study " + quoted(dir_ / "study") + " --phase 3 " +
                     "--methods resample,splat,cylpc,cylaeb,resample-cp --size 16x12 " + "--out " +
                     quoted(out),
                 dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(out / "report.json"))).object();
  const QJsonArray methods = report["phases"].toArray()[0].toObject()["methods"].toArray();
  ASSERT_EQ(methods.size(), 6);
  const QJsonObject alone = methods[1].toObject(), named = methods[5].toObject();
  EXPECT_EQ(alone["method"].toString(), "resample");
  EXPECT_EQ(named["method"].toString(), "resample-cp");
  EXPECT_TRUE(alone["certified"].toBool());
  EXPECT_EQ(alone["max_error_grey"].toDouble(), named["max_error_grey"].toDouble());
  EXPECT_EQ(alone["certified_width_grey"].toDouble(), named["certified_width_grey"].toDouble());
  EXPECT_TRUE(fs::exists(out / "phase_03" / "resample.exr"));
}

// Issue 18's class of "a tolerance that passes the command line fails inside": --rel-tol 1e-300
// became 0 (the shared tolerance times the relative one, then divided) and every run stopped
// with "cylcp: the tolerance must be finite and > 0". Now it renders, the certified methods
// honestly unmet at what double precision reaches.
TEST_F(CompareCli, ATinyRelativeToleranceRendersUnmet) {
  const fs::path out = dir_ / "tiny";
  const CliRun r = run_echo4d("compare --study " + quoted(dir_ / "study") + " --phase 2 " +
                                  "--methods cylaeb,resample-cp --size 12x10 --rel-tol 1e-300 " +
                                  "--out " + quoted(out),
                              dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(out / "report.json"))).object();
  const QJsonArray methods = report["phases"].toArray()[0].toObject()["methods"].toArray();
  ASSERT_EQ(methods.size(), 3);
  for (const auto& m : methods) EXPECT_TRUE(m.toObject()["certified"].toBool());
}

// Knobs make variants of one method side by side, each with its own files and report row; against
// the certified cylindrical reference a finer cylpc step must be closer (the even-step rule
// converges to the continuous model).
TEST_F(CompareCli, MethodKnobsGiveVariantsAndFinerStepsAreCloserToTheReference) {
  const fs::path out = dir_ / "knobs";
  const CliRun r = run_echo4d(
      "compare --study " + quoted(dir_ / "study") + " --phase 2 --reference cylcp " +
          "--methods cylpc:step=2,cylpc:step=0.125,splat:overlap=0.4 --size 24x20 " + "--mapping " +
          quoted("lights=viewer;light=0,0,1;specular=0.3") + " --out " + quoted(out),
      dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(out / "report.json"))).object();
  EXPECT_EQ(report["version"].toInt(), 2);
  EXPECT_NE(report["mapping"].toString().indexOf("viewer"), -1) << r.out;
  const QJsonArray methods = report["phases"].toArray()[0].toObject()["methods"].toArray();
  ASSERT_EQ(methods.size(), 4);
  const QJsonObject coarse = methods[1].toObject(), fine = methods[2].toObject();
  EXPECT_EQ(coarse["method"].toString(), "cylpc:step=2");
  EXPECT_EQ(fine["file"].toString(), "cylpc_step-0.125");
  EXPECT_LT(fine["mean_error_grey"].toDouble(), coarse["mean_error_grey"].toDouble());
  EXPECT_LT(fine["max_error_grey"].toDouble(), coarse["max_error_grey"].toDouble());
  for (const char* f : {"phase_02/cylpc_step-2.exr", "phase_02/cylpc_step-0.125.png",
                        "phase_02/splat_overlap-0.4.exr", "phase_02/cylcp.exr"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
}

// MIP mode: the certified reference brackets the maximum at every pixel, and an even-step MIP
// (values at points of the ray) can never exceed the certified upper bound.
TEST_F(CompareCli, MipModeCertifiesEveryPixelAndEvenStepsStayBelowTheUpperBound) {
  const fs::path out = dir_ / "mip";
  const CliRun r = run_echo4d("compare --study " + quoted(dir_ / "study") +
                                  " --phase 1 --mode mip --methods cylmip-steps:step=0.5 " +
                                  "--size 32x24 --out " + quoted(out),
                              dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(out / "report.json"))).object();
  EXPECT_EQ(report["mode"].toString(), "mip");
  const QJsonArray methods = report["phases"].toArray()[0].toObject()["methods"].toArray();
  ASSERT_EQ(methods.size(), 2);
  EXPECT_EQ(methods[0].toObject()["method"].toString(), "cylmip");
  EXPECT_EQ(methods[0].toObject()["unmet_pixels"].toDouble(), 0.0);
  EXPECT_LE(methods[0].toObject()["certified_width_grey"].toDouble(), 0.002 * 255 * 1.0001);
  const render::Image ref = render::read_exr(out / "phase_01" / "cylmip.exr");
  const render::Image steps = render::read_exr(out / "phase_01" / "cylmip-steps_step-0.5.exr");
  const auto& upper = ref.layer("upper");
  const auto& lower = ref.layer("lower");
  const auto& est = steps.layer("estimate");
  double brightest = 0;
  for (std::size_t n = 0; n < est.size(); ++n) {
    EXPECT_LE(lower[n], upper[n]);
    // The estimate is rounded to the nearest float, the bound up: one float ulp of slack.
    EXPECT_LE(est[n], upper[n] * (1 + 1.2e-7f)) << "pixel " << n;
    brightest = std::max(brightest, double(upper[n]));
  }
  EXPECT_GT(brightest, 0.1) << "the heart is in the picture";
}

TEST_F(CompareCli, BadPhaseOrConflictingOptionsExitTwoAndWriteNothing) {
  const std::string base = "compare --study " + quoted(dir_ / "study") + " --size 8x8 --out " +
                           quoted(dir_ / "cmp") + " ";
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--phase 8", "phase 8 does not exist"},
           {"--phase 1 --all-phases", "exclude each other"},
           {"--methods cylpc,bogus", "unknown method 'bogus'"},
           {"--reference resample-pc", "must be cylaeb, cylcp or resample-cp"},
           {"--methods cylpc:spacing=1", "'spacing=1' is not a knob of cylpc"},
           {"--methods splat:overlap=2", "bad value '2' for overlap"},
           {"--methods resample-pc:step=x", "bad value 'x' for step"},
           {"--methods cylpc:cutoff=1", "bad value '1' for cutoff (in [0, 1))"},
           {"--pc-step 0", "--pc-step must be > 0"},
           {"--methods cylpc:step=1e-9", "steps per ray through this volume, more than the 1e7"},
           {"--preset bone", "unknown preset 'bone'"},
           {"--mapping level=2", "level must be in [0, 1]"},
           {"--mapping lights=camera", "lights must be object or viewer"},
           {"--mode mip --methods cylpc", "cylpc does not belong to the mip mode"},
           {"--methods cylmip-steps", "does not belong to the composite mode"},
           {"--mode mip --reference cylcp", "must be cylmip in mip mode"},
           {"--mode xray", "is not one of"}}) {
    const CliRun r = run_echo4d(base + args, dir_.path());
    EXPECT_EQ(r.status, 2) << args;
    EXPECT_NE(r.err.find(message), std::string::npos) << args << ": " << r.err;
    EXPECT_FALSE(fs::exists(dir_ / "cmp")) << args;
  }
  const CliRun r =
      run_echo4d("compare --study " + quoted(dir_ / "missing") + " --out " + quoted(dir_ / "cmp"),
                 dir_.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("missing"), std::string::npos) << r.err;
}

// An output folder that holds the study (an earlier demo output's folder, here the scratch
// folder itself) or lies inside it is refused before anything is written: the study survives,
// and export --pvd onto the study is refused the same way.
TEST_F(CompareCli, AnOutputHoldingOrInsideTheStudyIsRefusedAndTheStudySurvives) {
  const std::string study = quoted(dir_ / "study");
  const std::string before = read_file(dir_ / "study" / "study.json");
  dir_.file("report.json", "{}");  // so it looks like an earlier comparison output
  for (const auto& [command, message] : std::vector<std::pair<std::string, std::string>>{
           {"compare --study " + study + " --size 8x8 --out " + quoted(dir_.path()),
            "contains the input"},
           {"compare --study " + study + " --size 8x8 --out " + quoted(dir_ / "study"),
            "contains the input"},
           {"compare --study " + study + " --size 8x8 --out " + quoted(dir_ / "study" / "cmp"),
            "lies inside the input folder"},
           {"export --study " + study + " --pvd " + quoted(dir_ / "study"), "contains the input"},
           {"export --study " + study + " --pvd " + quoted(dir_ / "study" / "pvd"),
            "lies inside the input folder"}}) {
    const CliRun r = run_echo4d(command, dir_.path());
    EXPECT_EQ(r.status, 2) << command << ": " << r.err;
    EXPECT_NE(r.err.find(message), std::string::npos) << command << ": " << r.err;
    EXPECT_EQ(read_file(dir_ / "study" / "study.json"), before) << command;
    EXPECT_FALSE(fs::exists(dir_ / "study" / "cmp")) << command;
    EXPECT_FALSE(fs::exists(dir_ / "study" / "pvd")) << command;
  }
}

// A cut-away reaches every method and the reference: with the half z > 0 clipped away, the
// report records the plane, the certified reference still meets its tolerance everywhere, and the
// reference image differs from the uncut one; in MIP mode the cut's maxima are the kept part's.
TEST_F(CompareCli, ACutAwayReachesEveryMethodAndTheReference) {
  const fs::path cut = dir_ / "cut", whole = dir_ / "whole";
  const std::string common = "compare --study " + quoted(dir_ / "study") +
                             " --phase 2 --methods cylpc,splat,resample-pc --size 24x20 --out ";
  ASSERT_EQ(run_echo4d(common + quoted(whole), dir_.path()).status, 0);
  const CliRun r = run_echo4d(common + quoted(cut) + " --clip 0,0,1,0", dir_.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const QJsonObject report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(cut / "report.json"))).object();
  const QJsonObject phase = report["phases"].toArray()[0].toObject();
  const QJsonArray plane = phase["clip"].toArray();
  ASSERT_EQ(plane.size(), 4);
  EXPECT_EQ(plane[2].toDouble(), 1.0);
  EXPECT_FALSE(phase.contains("crop"));
  const QJsonArray methods = phase["methods"].toArray();
  ASSERT_EQ(methods.size(), 4);
  EXPECT_EQ(methods[0].toObject()["unmet_pixels"].toDouble(), 0.0);
  const render::Image a = render::read_exr(cut / "phase_02" / "cylcp.exr");
  const render::Image b = render::read_exr(whole / "phase_02" / "cylcp.exr");
  // The heart fills part of the frame; the cut (the half nearer the eye) changes most of it.
  int changed = 0, heart = 0;
  for (std::size_t n = 0; n < a.pixel_count(); ++n) {
    if (b.layer("estimate")[n] > 0) ++heart;
    if (a.layer("estimate")[n] != b.layer("estimate")[n]) ++changed;
  }
  EXPECT_GT(heart, 20);
  EXPECT_GT(changed, heart / 2) << heart;

  // The open-apex preset is the same cut for the default camera (which looks along −z at a
  // target on the probe axis): the plane through the axis facing the eye, z <= 0, bit for bit.
  const fs::path apex = dir_ / "apex";
  ASSERT_EQ(run_echo4d(common + quoted(apex) + " --cut-away open-apex", dir_.path()).status, 0);
  const QJsonObject apex_report =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(apex / "report.json"))).object();
  EXPECT_EQ(apex_report["cut_away"].toString(), "open-apex");
  const QJsonArray apex_plane = apex_report["phases"].toArray()[0].toObject()["clip"].toArray();
  ASSERT_EQ(apex_plane.size(), 4);
  EXPECT_NEAR(apex_plane[2].toDouble(), 1.0, 1e-12);
  EXPECT_NEAR(apex_plane[3].toDouble(), 0.0, 1e-9);
  const render::Image c = render::read_exr(apex / "phase_02" / "cylcp.exr");
  int apart = 0;
  for (std::size_t n = 0; n < a.pixel_count(); ++n)
    if (std::fabs(c.layer("estimate")[n] - a.layer("estimate")[n]) >
        1e-3 * (1 + std::fabs(a.layer("estimate")[n])))
      ++apart;
  EXPECT_EQ(apart, 0);
  EXPECT_EQ(run_echo4d(common + quoted(dir_ / "both") + " --cut-away open-apex --clip 1,0,0,0",
                       dir_.path())
                .status,
            2);

  // MIP mode clips too: the certified maximum over the kept half is never above the uncut one
  // (a maximum over a subset), and the cut lowers it somewhere on the heart.
  const std::string mip =
      "compare --study " + quoted(dir_ / "study") + " --phase 2 --mode mip --size 24x20 --out ";
  ASSERT_EQ(run_echo4d(mip + quoted(dir_ / "mip-whole"), dir_.path()).status, 0);
  const CliRun cut_mip =
      run_echo4d(mip + quoted(dir_ / "mip-cut") + " --clip 0,0,1,0", dir_.path());
  ASSERT_EQ(cut_mip.status, 0) << cut_mip.err;
  const render::Image mw = render::read_exr(dir_ / "mip-whole" / "phase_02" / "cylmip.exr");
  const render::Image mc = render::read_exr(dir_ / "mip-cut" / "phase_02" / "cylmip.exr");
  int lowered = 0;
  for (std::size_t n = 0; n < mw.pixel_count(); ++n) {
    EXPECT_LE(mc.layer("lower")[n], mw.layer("upper")[n]) << n;
    if (mc.layer("upper")[n] < mw.layer("lower")[n]) ++lowered;
  }
  EXPECT_GT(lowered, 10);
}

}  // namespace
}  // namespace echo4d::testing
