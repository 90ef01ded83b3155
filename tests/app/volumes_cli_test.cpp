// echo4d volumes against the phantom's closed-form cavity volume (acquisition/phantom.h): every
// phase within 5% and the ejection fraction within 3 percentage points, at two acquisition
// resolutions; bad seeds and levels are clear errors that write nothing.
#include <gtest/gtest.h>

#include <QJsonArray>
#include <algorithm>
#include <cmath>
#include <sstream>
#include <string>
#include <vector>

#include "acquisition/phantom.h"
#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

// Sorts the acquisition in `raw` into dir/study.
fs::path sorted(const ScratchDir& dir, const fs::path& raw) {
  const CliRun r = run_echo4d("sort --manifest " + quoted(raw / "manifest.csv") + " --probe " +
                                  quoted(raw / "probe.json") + " --out " + quoted(dir / "study"),
                              dir.path());
  EXPECT_EQ(r.status, 0) << r.err;
  return dir / "study";
}

// The CSV's per-phase volumes and its EF row.
struct Table {
  std::vector<double> volumes;
  double ef = -1;
};
Table read_table(const fs::path& csv) {
  Table t;
  std::istringstream in(read_file(csv));
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line)) {
    const std::string first = line.substr(0, line.find(','));
    const double value = std::stod(line.substr(line.find(',') + 1));
    if (first == "EF")
      t.ef = value;
    else if (first != "EDV" && first != "ESV")
      t.volumes.push_back(value);
  }
  return t;
}

void expect_phantom_volumes(const fs::path& study, const ScratchDir& dir, int phases) {
  const CliRun r = run_echo4d(
      "volumes --study " + quoted(study) + " --out " + quoted(dir / "volumes.csv"), dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  const Table t = read_table(dir / "volumes.csv");
  ASSERT_EQ(t.volumes.size(), static_cast<std::size_t>(phases));
  const acquisition::Phantom phantom;
  std::vector<double> exact;
  for (int k = 0; k < phases; ++k) {
    // The phantom's phases are regular beats: phase k at fraction k / phases.
    exact.push_back(phantom.cavity_volume_ml(static_cast<double>(k) / phases));
    EXPECT_NEAR(t.volumes[k], exact[k], 0.05 * exact[k]) << "phase " << k;
  }
  const double edv = *std::max_element(exact.begin(), exact.end());
  const double esv = *std::min_element(exact.begin(), exact.end());
  EXPECT_NEAR(t.ef, (edv - esv) / edv, 0.03);
}

TEST(VolumesCli, SampleStudyCavityVolumesAndEjectionFractionMatchThePhantom) {
  ScratchDir dir("volumes");
  expect_phantom_volumes(sorted(dir, kSample), dir, 8);
}

TEST(VolumesCli, ACoarserAcquisitionStillMatchesThePhantom) {
  ScratchDir dir("volumes");
  const CliRun p = run_echo4d(
      "phantom --out " + quoted(dir / "raw") + " --size 96 --angles 16 --phases 6 --seed 3",
      dir.path());
  ASSERT_EQ(p.status, 0) << p.err;
  expect_phantom_volumes(sorted(dir, dir / "raw"), dir, 6);
}

TEST(VolumesCli, BadSeedsLevelsAndOutputsExitTwoAndWriteNothing) {
  ScratchDir dir("volumes");
  const fs::path study = sorted(dir, kSample);
  const fs::path out = dir / "volumes.csv";
  const auto refused = [&](const std::string& options, const std::string& fragment,
                           const fs::path& target) {
    const CliRun r = run_echo4d("volumes --study " + quoted(study) + " " + options, dir.path());
    EXPECT_EQ(r.status, 2) << options << "\n" << r.err;
    EXPECT_NE(r.err.find(fragment), std::string::npos) << options << "\n" << r.err;
    EXPECT_FALSE(fs::exists(target)) << options;
  };
  const std::string to_out = " --out " + quoted(out);
  refused("--seed 0,500,0" + to_out, "lies outside the study's grid", out);
  // Shallow and far from the axis: outside the fan sector of every slice.
  refused("--seed 50,5,0" + to_out, "lies in no data", out);
  // In the myocardium at mid-depth: bright, not cavity.
  const acquisition::Phantom phantom;
  const acquisition::PhaseState ed = phantom.state(0.0);
  const double wall_x = ed.cavity_short_mm + 0.5 * ed.wall_mm;
  refused("--seed " + std::to_string(wall_x) + "," + std::to_string(ed.center_y_mm) + ",0" + to_out,
          "not below the level", out);
  refused("--level 1.5" + to_out, "--level must be in (0, 1]", out);
  refused("--out " + quoted(dir / "volumes.txt"), "must end in .csv or .json", dir / "volumes.txt");
  refused("--out " + quoted(study / "volumes.csv"), "", study / "volumes.csv");
}

TEST(VolumesCli, JsonCarriesTheSameNumbersAsTheCsv) {
  ScratchDir dir("volumes");
  const fs::path study = sorted(dir, kSample);
  ASSERT_EQ(
      run_echo4d("volumes --study " + quoted(study) + " --out " + quoted(dir / "v.csv"), dir.path())
          .status,
      0);
  ASSERT_EQ(run_echo4d("volumes --study " + quoted(study) + " --out " + quoted(dir / "v.json"),
                       dir.path())
                .status,
            0);
  const Table t = read_table(dir / "v.csv");
  const QJsonObject json =
      QJsonDocument::fromJson(QByteArray::fromStdString(read_file(dir / "v.json"))).object();
  EXPECT_EQ(json.value("format").toString(), "echo4d-volumes");
  const QJsonArray phases = json.value("phases").toArray();
  ASSERT_EQ(static_cast<std::size_t>(phases.size()), t.volumes.size());
  for (int k = 0; k < phases.size(); ++k)
    EXPECT_EQ(phases[k].toObject().value("volume_ml").toDouble(), t.volumes[k]) << k;
  EXPECT_EQ(json.value("ef").toDouble(), t.ef);
}

}  // namespace
}  // namespace echo4d::testing
