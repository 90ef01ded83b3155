// The `echo4d phantom` command line: the built binary reproduces the committed sample study bit
// for bit, and bad arguments give exit status 2, a message on stderr and no output.
#include <gtest/gtest.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>
#include <vector>

#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

// Runs `echo4d phantom ARGS` with stdout and stderr captured in files in `logs`.
CliRun run_phantom(const std::string& args, const fs::path& logs) {
  return run_echo4d("phantom " + args, logs);
}

TEST(PhantomCli, RegeneratesTheCommittedSampleStudyBitForBit) {
  const fs::path committed = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";
  ASSERT_TRUE(fs::is_directory(committed)) << committed << " is missing";
  ScratchDir dir{"phantom"};
  const fs::path study = dir.path() / "study";
  // The command in sample_data/README.md.
  const CliRun r = run_phantom(
      "--out '" + study.string() + "' --size 128 --angles 24 --phases 8 --seed 1", dir.path());
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(study.string()), std::string::npos) << "says where it wrote: " << r.out;
  const auto files = files_under(committed);
  ASSERT_EQ(files_under(study), files);
  EXPECT_EQ(files.size(), 24u * 8u + 3u);
  for (const fs::path& f : files) {
    const std::string expected = read_file(committed / f);
    const std::string got = read_file(study / f);
    if (got == expected) continue;
    // Say whether only the PNG encoding differs (a different zlib) or the pixels themselves.
    std::string detail;
    if (f.extension() == ".png") {
      const cv::Mat a = cv::imread((committed / f).string(), cv::IMREAD_UNCHANGED);
      const cv::Mat b = cv::imread((study / f).string(), cv::IMREAD_UNCHANGED);
      const bool same_pixels =
          a.size() == b.size() && a.type() == b.type() && cv::norm(a, b, cv::NORM_INF) == 0;
      detail = same_pixels ? " (same pixels, different PNG encoding)" : " (pixels differ)";
    }
    ADD_FAILURE() << f << " differs from the committed sample study" << detail;
  }
}

// One bad command line: the arguments after `--out DIR` (or instead of it) and a piece of the
// message stderr must carry. One process per case, so each is its own test.
struct BadArguments {
  const char* name;
  bool with_out;
  std::string args;
  std::string message;
};

// Keeps CTest's test names readable (gtest would otherwise print the struct's bytes).
void PrintTo(const BadArguments& c, std::ostream* os) {
  *os << c.name;
}

class PhantomCliBadArguments : public ::testing::TestWithParam<BadArguments> {};

TEST_P(PhantomCliBadArguments, ExitTwoWithAMessageAndWriteNothing) {
  const BadArguments& c = GetParam();
  ScratchDir dir{"phantom"};
  const fs::path logs = dir.path() / "logs";
  fs::create_directories(logs);
  const std::string out = c.with_out ? "--out '" + (dir.path() / "study").string() + "' " : "";
  const CliRun r = run_phantom(out + c.args, logs);
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find(c.message), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty()) << r.out;
  // Nothing written: no study, no temporary folder left beside it.
  std::vector<fs::path> entries;
  for (const auto& e : fs::directory_iterator(dir.path())) entries.push_back(e.path().filename());
  EXPECT_EQ(entries, std::vector<fs::path>{"logs"});
}

INSTANTIATE_TEST_SUITE_P(
    PhantomCli, PhantomCliBadArguments,
    ::testing::Values(
        BadArguments{"SizeTooSmall", true, "--size 8", "--size 8: must be between 16 and 8192"},
        BadArguments{"SizeNotANumber", true, "--size abc", "--size: 'abc' is not an integer"},
        BadArguments{"SizeFractional", true, "--size 12.5", "--size: '12.5' is not an integer"},
        BadArguments{"OneAngle", true, "--angles 1", "--angles 1: must be between 2"},
        BadArguments{"NoPhases", true, "--phases 0", "--phases 0: must be between 1"},
        BadArguments{"NegativeSeed", true, "--seed -3", "--seed -3: must be between 0"},
        BadArguments{"UnknownOption", true, "--colour red", "colour"},
        BadArguments{"MissingValue", true, "--size", "--size"},
        BadArguments{"StrayArgument", true, "stray", "unexpected argument 'stray'"},
        BadArguments{"MissingOut", false, "--size 64", "missing required option --out"}),
    [](const ::testing::TestParamInfo<BadArguments>& param_info) {
      return std::string(param_info.param.name);
    });

TEST(PhantomCli, RefusesToReplaceANonEmptyFolderUnlessForced) {
  ScratchDir dir{"phantom"};
  const fs::path logs = dir.path() / "logs";
  fs::create_directories(logs);
  const fs::path study = dir.path() / "study";
  fs::create_directories(study);
  { std::ofstream(study / "keep.txt") << "precious"; }
  const std::string small = " --size 16 --angles 2 --phases 1";

  CliRun r = run_phantom("--out '" + study.string() + "'" + small, logs);
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("not empty"), std::string::npos) << r.err;
  EXPECT_EQ(read_file(study / "keep.txt"), "precious");

  // A trailing separator names the same folder.
  r = run_phantom("--out '" + study.string() + "/' --force" + small, logs);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_FALSE(fs::exists(study / "keep.txt"));
  EXPECT_TRUE(fs::exists(study / "manifest.csv"));
  EXPECT_TRUE(fs::exists(study / "frames" / "a001_p00.png"));

  // An empty folder is simply filled; a file in the way is an error.
  const fs::path empty = dir.path() / "empty";
  fs::create_directories(empty);
  EXPECT_EQ(run_phantom("--out '" + empty.string() + "'" + small, logs).status, 0);
  EXPECT_TRUE(fs::exists(empty / "probe.json"));
  { std::ofstream(dir.path() / "file") << "x"; }
  r = run_phantom("--out '" + (dir.path() / "file").string() + "' --force" + small, logs);
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("not a folder"), std::string::npos) << r.err;
}

TEST(PhantomCli, HelpListsTheOptions) {
  ScratchDir dir{"phantom"};
  const CliRun r = run_phantom("--help", dir.path());
  EXPECT_EQ(r.status, 0);
  for (const char* option :
       {"--out", "--size", "--angles", "--phases", "--seed", "--arrhythmia", "--force"})
    EXPECT_NE(r.out.find(option), std::string::npos) << option;
}

}  // namespace
}  // namespace echo4d::testing
