// The dispatcher's contract: --help lists every subcommand, each subcommand answers --help,
// unknown subcommands and missing arguments exit with status 2 and a message on stderr.
#include <gtest/gtest.h>

#include "app/cli/commands.h"
#include "tests/app/cli_harness.h"

namespace echo4d::testing {
namespace {

TEST(MainCli, HelpListsEverySubcommandAndExitsZero) {
  ScratchDir dir("main");
  const CliRun r = run_echo4d("--help", dir.path());
  EXPECT_EQ(r.status, 0) << r.err;
  for (const auto& c : cli::commands())
    EXPECT_NE(r.out.find(std::string("  ") + c.name + " "), std::string::npos)
        << c.name << " missing from:\n"
        << r.out;
}

TEST(MainCli, EverySubcommandAnswersHelp) {
  ScratchDir dir("main");
  for (const auto& c : cli::commands()) {
    const CliRun r = run_echo4d(std::string(c.name) + " --help", dir.path());
    EXPECT_EQ(r.status, 0) << c.name << ": " << r.err;
    EXPECT_NE(r.out.find(std::string("echo4d ") + c.name), std::string::npos) << r.out;
    EXPECT_NE(r.out.find("--help"), std::string::npos) << r.out;
    // The usage line names the command as it is typed (Qt alone writes "<executable_name>").
    EXPECT_EQ(r.out.substr(0, r.out.find('\n')),
              std::string("Usage: echo4d ") + c.name + " [options]")
        << r.out;
  }
}

TEST(MainCli, VersionPrintsTheProjectVersion) {
  ScratchDir dir("main");
  const CliRun r = run_echo4d("--version", dir.path());
  EXPECT_EQ(r.status, 0);
  EXPECT_EQ(r.out, std::string("echo4d ") + ECHO4D_VERSION + "\n");
}

TEST(MainCli, NoArgumentsOrUnknownSubcommandExitTwoWithAMessage) {
  ScratchDir dir("main");
  CliRun r = run_echo4d("", dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("usage: echo4d SUBCOMMAND"), std::string::npos) << r.err;
  r = run_echo4d("frobnicate", dir.path());
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("unknown subcommand 'frobnicate'"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty());
}

TEST(MainCli, UnknownOptionOfASubcommandExitsTwoPointingToHelp) {
  ScratchDir dir("main");
  for (const auto& c : cli::commands()) {
    const CliRun r = run_echo4d(std::string(c.name) + " --no-such-option 1", dir.path());
    EXPECT_EQ(r.status, 2) << c.name;
    EXPECT_NE(r.err.find("no-such-option"), std::string::npos) << c.name << ": " << r.err;
    EXPECT_NE(r.err.find(std::string("echo4d ") + c.name + " --help"), std::string::npos) << r.err;
  }
}

}  // namespace
}  // namespace echo4d::testing
