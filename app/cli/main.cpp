// echo4d: the command line. A thin dispatcher: each subcommand lives in app/commands/ and calls
// the libraries, so the workstation can call the same code.
#include <QString>
#include <QStringList>
#include <cstdio>
#include <exception>
#include <string>

#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/cli/third_party_log.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace {

void print_help(std::FILE* out) {
  std::fprintf(out,
               "echo4d %s: 4D cardiac ultrasound with controlled-precision volume rendering\n\n"
               "usage: echo4d SUBCOMMAND [OPTIONS]   (echo4d SUBCOMMAND --help for its options)\n\n"
               "subcommands:\n",
               ECHO4D_VERSION);
  for (const auto& c : echo4d::cli::commands())
    std::fprintf(out, "  %-10s %s\n", c.name, c.summary);
  std::fprintf(out,
               "\nexit status: 0 success, 2 bad input or arguments, 1 internal failure\n"
               "options: --help, --version\n");
}

// What the libraries said, after echo4d's own message, for the reader who wants the details.
void print_third_party_log() {
  const std::string log = echo4d::cli::take_third_party_log();
  if (!log.empty()) std::fprintf(stderr, "details from VTK:\n%s", log.c_str());
}

}  // namespace

int main(int argc, char** argv) {
  QStringList args;
  for (int i = 1; i < argc; ++i) args << QString::fromLocal8Bit(argv[i]);
  if (args.isEmpty()) {
    print_help(stderr);
    return 2;
  }
  const std::string first = args.first().toStdString();
  if (first == "--help" || first == "-h" || first == "help") {
    print_help(stdout);
    return 0;
  }
  if (first == "--version") {
    std::printf("echo4d %s\n", ECHO4D_VERSION);
    return 0;
  }
  // An interrupted sort, compare or demo leaves no temporary folder behind.
  echo4d::remove_temporaries_on_signal();
  echo4d::cli::route_third_party_logs();
  for (const auto& c : echo4d::cli::commands()) {
    if (first != c.name) continue;
    try {
      return c.run(args);
    } catch (const echo4d::InputError& e) {
      std::fprintf(stderr, "echo4d %s: error: %s\n", c.name, e.what());
      print_third_party_log();
      return 2;
    } catch (const echo4d::OutputError& e) {
      std::fprintf(stderr, "echo4d %s: error: %s\n", c.name, e.what());
      return 1;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "echo4d %s: internal error: %s\n", c.name, e.what());
      print_third_party_log();
      return 1;
    }
  }
  std::fprintf(stderr, "echo4d: unknown subcommand '%s' (see 'echo4d --help')\n", first.c_str());
  return 2;
}
