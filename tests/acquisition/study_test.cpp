// study.json: a written study reads back, and every kind of damage to it is a clear InputError
// naming study.json and the field.
#include "acquisition/study.h"

#include <gtest/gtest.h>

#include "acquisition/sorter.h"
#include "render/util/error.h"
#include "synthetic_study.h"

namespace echo4d::acquisition {
namespace {

using namespace echo4d::acquisition::testing;

std::string read_error(const fs::path& dir) {
  try {
    read_study(dir);
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "read_study(" << dir << ") did not fail";
  return "";
}

// A synthetic acquisition of 2 phases in `dir` and the request that sorts it.
SortRequest two_phase_acquisition(const ScratchDir& dir) {
  StudySpec spec;
  spec.phases = 2;
  write_study(dir.path(), spec);
  SortRequest req;
  req.manifest = dir / "manifest.csv";
  req.probe = dir / "probe.json";
  return req;
}

TEST(Study, DamagedStudyJsonNamesTheField) {
  ScratchDir dir("study");
  const SortRequest req = two_phase_acquisition(dir);
  const fs::path study = dir / "study";
  sort_study(req, study);
  const Study s = read_study(study);
  EXPECT_EQ(s.record.phases.size(), 2u);
  EXPECT_EQ(s.record.qc.angles.angle_count, 8);
  EXPECT_EQ(s.record.fields, std::vector<std::string>{"intensity"});

  const fs::path json = study / "study.json";
  const std::string good = slurp(json);
  auto damaged = [&](const std::string& from, const std::string& to) {
    std::string text = good;
    const auto at = text.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    text.replace(at, from.size(), to);
    spit(json, text);
    return read_error(study);
  };
  EXPECT_NE(damaged("\"echo4d-study\"", "\"echo4d-stud\"").find("field 'format'"),
            std::string::npos);
  EXPECT_NE(
      damaged("\"nphi\": 16", "\"nphi\": \"16\"").find("field 'grid.nphi' must be a finite number"),
      std::string::npos);
  EXPECT_NE(damaged("\"phase_01.nrrd\"", "\"../phase_01.nrrd\"").find("plain file name"),
            std::string::npos);
  EXPECT_NE(damaged("\"phase_count\": 2", "\"phase_count\": 3").find("phase_count (3)"),
            std::string::npos);
  EXPECT_NE(damaged("{", "[").find(json.string() + ": invalid JSON"), std::string::npos);
  spit(json, good);
  fs::remove(study / "phase_01_coverage.nrrd");
  const std::string missing = read_error(study);
  EXPECT_NE(missing.find("phase_01_coverage.nrrd, which is missing"), std::string::npos) << missing;
  EXPECT_NE(read_error(dir / "nowhere").find("does not exist"), std::string::npos);
  EXPECT_NE(read_error(dir.path()).find("is this folder a study"), std::string::npos);
}

TEST(Study, LoadPhaseChecksTheGridAgainstStudyJson) {
  ScratchDir dir("study");
  const SortRequest req = two_phase_acquisition(dir);
  sort_study(req, dir / "study");
  // Swap the phases' files: the NRRD header's echo4d_phase then disagrees with study.json.
  fs::rename(dir / "study" / "phase_00.nrrd", dir / "study" / "tmp.nrrd");
  fs::rename(dir / "study" / "phase_01.nrrd", dir / "study" / "phase_00.nrrd");
  fs::rename(dir / "study" / "tmp.nrrd", dir / "study" / "phase_01.nrrd");
  const Study s = read_study(dir / "study");
  try {
    load_phase(s, 0);
    FAIL() << "swapped phase files accepted";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("echo4d_phase 0 differs"), std::string::npos) << e.what();
  }
  EXPECT_THROW(load_phase(s, 2), InputError);
}

// A reader holds a study by its path; `sort --out` into the same folder replaces the folder by a
// rename. A phase loaded after that comes from the other acquisition, so load_phase refuses it.
TEST(Study, APhaseOfAStudyReplacedAfterItWasReadIsRefused) {
  ScratchDir dir("study");
  const SortRequest req = two_phase_acquisition(dir);
  const fs::path study = dir / "study";
  sort_study(req, study);
  const Study before = read_study(study);
  load_phase(before, 0);  // the same folder: fine
  // The real replacement (sort's atomic rename), with the same inputs: even an identical
  // acquisition is a different folder, and the reader cannot tell that it is identical.
  sort_study(req, study);
  try {
    load_phase(before, 1);
    FAIL() << "a phase of the replacing study was loaded as the old study's";
  } catch (const InputError& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find(study.string() + ": the study was replaced while it was being read"),
              std::string::npos)
        << what;
  }
  // Read again, it loads.
  const Study after = read_study(study);
  EXPECT_NO_THROW(load_phase(after, 1));
}

}  // namespace
}  // namespace echo4d::acquisition
