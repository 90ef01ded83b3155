// `echo4d compare` on a sorted study: phase selection, outputs, and bad input that writes nothing.
#include <gtest/gtest.h>

#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>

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
  EXPECT_EQ(methods[0].toObject()["method"].toString(), "resample-cp");
  EXPECT_EQ(methods[1].toObject()["method"].toString(), "resample-pc");
  EXPECT_EQ(methods[2].toObject()["method"].toString(), "cylpc");
  for (const char* f : {"montage.png", "report.csv", "phase_05/cylpc.exr", "phase_01/cylpc.png",
                        "phase_01/resample-cp.exr"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
}

TEST_F(CompareCli, BadPhaseOrConflictingOptionsExitTwoAndWriteNothing) {
  const std::string base = "compare --study " + quoted(dir_ / "study") + " --size 8x8 --out " +
                           quoted(dir_ / "cmp") + " ";
  for (const auto& [args, message] : std::vector<std::pair<std::string, std::string>>{
           {"--phase 8", "phase 8 does not exist"},
           {"--phase 1 --all-phases", "exclude each other"},
           {"--methods cylpc,bogus", "unknown method 'bogus'"},
           {"--reference resample-pc", "is not one of"}}) {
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

}  // namespace
}  // namespace echo4d::testing
