// Killed at random points, `sort` and `compare` never lose the previous output: after SIGINT or
// SIGTERM no temporary folder is left; after SIGKILL (which no program can catch) the next run
// removes the dead run's temporaries. Each run is killed after a delay drawn from a seeded
// generator over the length of an uninterrupted run, so the kill points cover the whole run:
// planning, sorting, writing phases, the final swap.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <functional>
#include <random>
#include <thread>

#include "acquisition/study.h"
#include "tests/app/cli_harness.h"

extern char** environ;

namespace echo4d::testing {
namespace {

const fs::path kSample = fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";

// Starts echo4d with `args` (stdout and stderr to /dev/null), returns its PID.
pid_t spawn_echo4d(const std::vector<std::string>& args) {
  std::vector<std::string> all = {ECHO4D_BINARY};
  all.insert(all.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (std::string& a : all) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t files;
  posix_spawn_file_actions_init(&files);
  posix_spawn_file_actions_addopen(&files, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&files, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = 0;
  const int error = posix_spawn(&pid, argv[0], &files, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&files);
  EXPECT_EQ(error, 0) << "cannot start " << argv[0];
  return pid;
}

int wait_for(pid_t pid) {
  int status = 0;
  waitpid(pid, &status, 0);
  return status;
}

// The names in `dir` that are temporaries (hidden, ".NAME.tmpPID-..."), of process `pid` only
// if it is not 0.
std::vector<std::string> temporaries_in(const fs::path& dir, pid_t pid = 0) {
  const std::string mark = pid ? ".tmp" + std::to_string(pid) + "-" : ".tmp";
  std::vector<std::string> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    const std::string name = e.path().filename().string();
    if (name.find(mark) != std::string::npos) out.push_back(name);
  }
  return out;
}

double seconds_of(const std::vector<std::string>& args) {
  const auto start = std::chrono::steady_clock::now();
  EXPECT_EQ(wait_for(spawn_echo4d(args)), 0);
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

// Runs `args` `runs` times, each killed after a random delay by SIGINT, SIGTERM or SIGKILL in
// turn; after each, `intact()` must hold (the output folder is a complete earlier or new
// output) and, but after SIGKILL, the run left no temporary in `parent`.
void kill_at_random_points(const std::vector<std::string>& args, const fs::path& parent,
                           const std::function<void()>& intact, int runs, unsigned seed) {
  const double full = seconds_of(args);
  std::mt19937 random(seed);
  std::uniform_real_distribution<double> when(0.0, 1.2 * full);
  const int kill_signals[] = {SIGINT, SIGTERM, SIGKILL};
  for (int run = 0; run < runs; ++run) {
    const int sig = kill_signals[run % 3];
    const double delay = when(random);
    SCOPED_TRACE("seed " + std::to_string(seed) + ", run " + std::to_string(run) + ", signal " +
                 std::to_string(sig) + " after " + std::to_string(delay) +
                 " s (replay: " + "ECHO4D_KILL_SEED=" + std::to_string(seed) + ")");
    const pid_t pid = spawn_echo4d(args);
    // The delay is the kill point under test, not a wait for a condition.
    std::this_thread::sleep_for(std::chrono::duration<double>(delay));
    kill(pid, sig);
    const int status = wait_for(pid);
    // Either it finished first (exit 0) or the signal ended it (its default action).
    EXPECT_TRUE((WIFEXITED(status) && WEXITSTATUS(status) == 0) ||
                (WIFSIGNALED(status) && WTERMSIG(status) == sig))
        << "status " << status;
    intact();
    // (A SIGKILLed run's temporaries stay until a later run of the same output gets far
    // enough to remove them; this run's own are gone.)
    if (sig != SIGKILL) {
      EXPECT_EQ(temporaries_in(parent, pid), std::vector<std::string>{});
    }
  }
  // The next uninterrupted run leaves the output and nothing else.
  EXPECT_EQ(wait_for(spawn_echo4d(args)), 0);
  intact();
  EXPECT_EQ(temporaries_in(parent), std::vector<std::string>{});
}

unsigned seed_from_environment() {
  const char* text = std::getenv("ECHO4D_KILL_SEED");
  return text ? static_cast<unsigned>(std::stoul(text)) : 20261221u;
}

TEST(InterruptCli, SortAndCompareKilledAnywhereKeepThePreviousOutputAndLeaveNoTemporaries) {
  ScratchDir dir("interrupt");
  const fs::path study = dir / "study", cmp = dir / "cmp";
  const std::vector<std::string> sort = {"sort",
                                         "--manifest",
                                         (kSample / "manifest.csv").string(),
                                         "--probe",
                                         (kSample / "probe.json").string(),
                                         "--out",
                                         study.string()};
  ASSERT_EQ(wait_for(spawn_echo4d(sort)), 0);
  const auto study_intact = [&] {
    const acquisition::Study s = acquisition::read_study(study);  // every phase file present
    EXPECT_EQ(s.record.phases.size(), 8u);
  };
  const unsigned seed = seed_from_environment();
  kill_at_random_points(sort, dir.path(), study_intact, 20, seed);

  const std::vector<std::string> compare = {"compare",     "--study", study.string(),
                                            "--size",      "24x24",   "--methods",
                                            "cylpc,splat", "--out",   cmp.string()};
  ASSERT_EQ(wait_for(spawn_echo4d(compare)), 0);
  const auto compare_intact = [&] {
    EXPECT_TRUE(fs::exists(cmp / "report.json"));
    EXPECT_TRUE(fs::exists(cmp / "montage.png"));
  };
  kill_at_random_points(compare, dir.path(), compare_intact, 20, seed + 1);
}

}  // namespace
}  // namespace echo4d::testing
