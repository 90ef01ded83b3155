// A FIFO (or a folder, or a device) where a file is expected is refused at once with exit 2 and
// a message naming it: opening a FIFO for reading would block for ever. Every command is run
// under `timeout`, so a reader that still blocked fails this test (status 124) instead of
// hanging the suite.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

CliRun run_with_timeout(const std::string& args, const fs::path& dir) {
  const fs::path out = dir / "out.txt", err = dir / "err.txt";
  const std::string command = "timeout 30 '" + std::string(ECHO4D_BINARY) + "' " + args + " >" +
                              quoted(out) + " 2>" + quoted(err) + " </dev/null";
  const int raw = std::system(command.c_str());
  CliRun r;
  r.status = WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
  r.out = read_file(out);
  r.err = read_file(err);
  return r;
}

TEST(FifoInputCli, EveryLoaderRefusesAFifoWithoutBlocking) {
  ScratchDir dir("fifo");
  const auto fifo = [&](const std::string& name) {
    const fs::path p = dir / name;
    EXPECT_EQ(mkfifo(p.c_str(), 0600), 0) << p;
    return p;
  };
  // A raw study whose manifest, probe or frames are FIFOs, and a sorted study whose study.json is.
  fs::create_directories(dir / "raw");
  fs::copy(kSample, dir / "raw", fs::copy_options::recursive);
  const fs::path manifest = fifo("manifest.csv"), probe = fifo("probe.json");
  const std::string first_frame = [&] {
    std::ifstream in(kSample / "manifest.csv");
    std::string header, row;
    std::getline(in, header);
    std::getline(in, row);
    return row.substr(0, row.find(','));
  }();
  fs::remove(dir / "raw" / first_frame);
  EXPECT_EQ(mkfifo((dir / "raw" / first_frame).c_str(), 0600), 0);
  fs::create_directories(dir / "study");
  EXPECT_EQ(mkfifo((dir / "study" / "study.json").c_str(), 0600), 0);
  const std::string sample_manifest = quoted(kSample / "manifest.csv");
  const std::string sample_probe = quoted(kSample / "probe.json");
  for (const auto& [args, named] : std::vector<std::pair<std::string, fs::path>>{
           {"sort --manifest " + quoted(manifest) + " --probe " + sample_probe + " --out " +
                quoted(dir / "s1"),
            manifest},
           {"sort --manifest " + sample_manifest + " --probe " + quoted(probe) + " --out " +
                quoted(dir / "s2"),
            probe},
           {"sort --manifest " + quoted(dir / "raw" / "manifest.csv") + " --probe " + sample_probe +
                " --out " + quoted(dir / "s3"),
            dir / "raw" / first_frame},
           {"compare --study " + quoted(dir / "study") + " --out " + quoted(dir / "c"),
            dir / "study" / "study.json"},
           {"ray --volume " + quoted(fifo("v.vti")) + " --method cp --tol 1e-3 --origin 0,0,0 " +
                "--direction 1,0,0",
            dir / "v.vti"},
           {"ray --volume " + quoted(fifo("v.nrrd")) + " --method cylpc --origin 0,0,0 " +
                "--direction 1,0,0",
            dir / "v.nrrd"},
           {"integrate --rule auto --tol 1e-6 --batch " + quoted(fifo("cases.jsonl")),
            dir / "cases.jsonl"}}) {
    const CliRun r = run_with_timeout(args, dir.path());
    EXPECT_EQ(r.status, 2) << args << ": " << r.err;
    EXPECT_NE(r.err.find(named.filename().string()), std::string::npos) << args << ": " << r.err;
    EXPECT_NE(r.err.find("FIFO"), std::string::npos) << args << ": " << r.err;
  }
}

}  // namespace
}  // namespace echo4d::testing
