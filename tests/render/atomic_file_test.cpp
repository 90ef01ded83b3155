// Output safety (render/util/atomic_file.h): a replaced folder is never lost, whichever step
// fails; temporaries are unique and those of dead processes are cleaned; outputs and inputs are
// kept apart.
#include "render/util/atomic_file.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <fstream>
#include <set>
#include <stdexcept>

#include "render/util/error.h"
#include "tests/scratch_dir.h"

namespace echo4d {
namespace {

namespace fs = std::filesystem;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void spit(const fs::path& p, const std::string& text) {
  std::ofstream(p) << text;
}

// The names in `dir`, sorted.
std::set<std::string> names_in(const fs::path& dir) {
  std::set<std::string> names;
  for (const auto& e : fs::directory_iterator(dir)) names.insert(e.path().filename().string());
  return names;
}

// A PID that certainly ran and is certainly gone: a child that exited and was reaped.
long dead_pid() {
  const pid_t child = ::fork();
  if (child == 0) ::_exit(0);
  int status = 0;
  ::waitpid(child, &status, 0);
  return child;
}

struct FaultReset {
  ~FaultReset() { fault_injection::set_rename_fault({}); }
};

TEST(AtomicDirectory, ReplacesTheOldFolderOnlyWhenTheNewOneIsComplete) {
  testing::ScratchDir dir("atomic");
  const fs::path out = dir.path() / "out";
  write_directory_atomically(out, [](const fs::path& tmp) { spit(tmp / "a.txt", "one"); });
  EXPECT_EQ(slurp(out / "a.txt"), "one");
  // A fill that fails leaves the old output and nothing else.
  EXPECT_THROW(write_directory_atomically(out,
                                          [](const fs::path& tmp) {
                                            spit(tmp / "a.txt", "half");
                                            throw InputError("failed half-way");
                                          }),
               InputError);
  EXPECT_EQ(slurp(out / "a.txt"), "one");
  EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"out"}));
  write_directory_atomically(out, [](const fs::path& tmp) { spit(tmp / "b.txt", "two"); });
  EXPECT_EQ(names_in(out), (std::set<std::string>{"b.txt"}));
  EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"out"}));
}

TEST(AtomicDirectory, AFailedRenameAtEitherStepKeepsThePreviousOutput) {
  testing::ScratchDir dir("atomic");
  const fs::path out = dir.path() / "out";
  write_directory_atomically(out, [](const fs::path& tmp) { spit(tmp / "a.txt", "old"); });
  FaultReset reset;
  for (int step : {1, 2}) {
    fault_injection::set_rename_fault([step](int s) {
      if (s == step)
        throw fs::filesystem_error("injected", std::error_code(EIO, std::generic_category()));
    });
    EXPECT_THROW(
        write_directory_atomically(out, [](const fs::path& tmp) { spit(tmp / "a.txt", "new"); }),
        fs::filesystem_error)
        << "step " << step;
    EXPECT_EQ(slurp(out / "a.txt"), "old") << "step " << step;
    EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"out"})) << "step " << step;
  }
  // A first output (nothing to replace) that fails to rename leaves nothing.
  fault_injection::set_rename_fault([](int) { throw std::runtime_error("injected"); });
  EXPECT_THROW(write_directory_atomically(dir.path() / "fresh", [](const fs::path&) {}),
               std::runtime_error);
  EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"out"}));
}

TEST(AtomicDirectory, ARunThatDiedMidSwapIsRepairedByTheNext) {
  testing::ScratchDir dir("atomic");
  const fs::path out = dir.path() / "out", previous = previous_output_name(out);
  EXPECT_EQ(previous.filename(), "out.echo4d-previous");
  // Died between the renames: only the previous output exists, under its visible name. The
  // next run restores it first, so even its own failure leaves the output in place.
  fs::create_directories(previous);
  spit(previous / "a.txt", "kept");
  EXPECT_THROW(write_directory_atomically(
                   out, [](const fs::path&) { throw InputError("this run fails too"); }),
               InputError);
  EXPECT_EQ(slurp(out / "a.txt"), "kept");
  EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"out"}));
  // Died after the swap, before removing the previous output: it is removed.
  fs::create_directories(previous);
  spit(previous / "a.txt", "stale");
  write_directory_atomically(out, [](const fs::path& tmp) { spit(tmp / "a.txt", "new"); });
  EXPECT_EQ(slurp(out / "a.txt"), "new");
  EXPECT_EQ(names_in(dir.path()), (std::set<std::string>{"out"}));
}

TEST(AtomicDirectory, TemporariesAreUniqueAndThoseOfDeadProcessesAreRemoved) {
  testing::ScratchDir dir("atomic");
  const fs::path out = dir.path() / "study";
  std::set<std::string> names;
  for (int i = 0; i < 1000; ++i) names.insert(temporary_sibling(out).filename().string());
  EXPECT_EQ(names.size(), 1000u);
  const std::string mine = temporary_sibling(out).filename().string();
  EXPECT_EQ(mine.rfind(".study.tmp" + std::to_string(::getpid()) + "-", 0), 0u) << mine;

  // Leftovers of a killed run (a folder with files, an old-style name without the random part,
  // a file temporary), one of a live process (this one), and look-alikes that are not ours.
  const std::string dead = std::to_string(dead_pid());
  fs::create_directories(dir.path() / (".study.tmp" + dead + "-3-9f2c"));
  spit(dir.path() / (".study.tmp" + dead + "-3-9f2c") / "phase_00.nrrd", "partial");
  fs::create_directories(dir.path() / (".study.tmp" + dead + "-7"));
  fs::create_directories(dir.path() / mine);
  fs::create_directories(dir.path() / (".studyx.tmp" + dead + "-1"));
  fs::create_directories(dir.path() / (".study.tmpabc-1"));
  spit(dir.path() / (".report.tmp" + dead + "-2-aa.json"), "{");
  EXPECT_EQ(remove_stale_temporaries(out), 2);
  EXPECT_EQ(remove_stale_temporaries(dir.path() / "report.json"), 1);
  EXPECT_EQ(names_in(dir.path()),
            (std::set<std::string>{mine, ".studyx.tmp" + dead + "-1", ".study.tmpabc-1"}));
  // Each write cleans its own target's stale temporaries before it starts.
  fs::create_directories(dir.path() / (".study.tmp" + dead + "-8-1"));
  write_directory_atomically(out, [](const fs::path& tmp) { spit(tmp / "x", "y"); });
  EXPECT_FALSE(fs::exists(dir.path() / (".study.tmp" + dead + "-8-1")));
}

TEST(OutputApart, AnOutputHoldingOrInsideAnInputIsRefused) {
  testing::ScratchDir dir("apart");
  fs::create_directories(dir.path() / "d" / "study" / "frames");
  spit(dir.path() / "d" / "study" / "frames" / "f0.png", "x");
  const fs::path study = dir.path() / "d" / "study";
  const auto refusal = [&](const fs::path& out, const fs::path& input) {
    const fs::path inputs[] = {input};
    try {
      check_output_apart(out, inputs);
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  // The output would replace the input, or the folder holding it.
  EXPECT_NE(refusal(dir.path() / "d", study).find("contains the input"), std::string::npos);
  EXPECT_NE(refusal(study, study).find("contains the input"), std::string::npos);
  EXPECT_NE(refusal(dir.path() / "d", study / "frames" / "f0.png").find("contains the input"),
            std::string::npos);
  // Spelled another way: "..", a trailing separator, a symbolic link to the folder.
  EXPECT_NE(refusal(study / ".." / ".", study).find("contains the input"), std::string::npos);
  EXPECT_NE(refusal(dir.path() / "d/", study).find("contains the input"), std::string::npos);
  fs::create_directory_symlink(dir.path() / "d", dir.path() / "link");
  EXPECT_NE(refusal(dir.path() / "link", study).find("contains the input"), std::string::npos);
  // The output inside an input folder.
  const std::string inside = refusal(study / "cmp", study);
  EXPECT_NE(inside.find("lies inside the input folder"), std::string::npos) << inside;
  EXPECT_NE(inside.find(study.string()), std::string::npos) << inside;
  // Apart: beside the input, or named like it.
  EXPECT_EQ(refusal(dir.path() / "cmp", study), "");
  EXPECT_EQ(refusal(dir.path() / "d" / "study2", study), "");
  EXPECT_EQ(refusal(dir.path() / "d" / "stud", study), "");
  // A file input: an output beside it is fine.
  EXPECT_EQ(refusal(study / "frames" / "out", study / "frames" / "f0.png"), "");
}

}  // namespace
}  // namespace echo4d
