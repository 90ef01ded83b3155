// The command fuzz targets (integrate, ray) drive the real subcommand, as `echo4d` would, with
// the fuzzed bytes as its --batch file and a few leading bytes choosing its options.
#pragma once

#include <QStringList>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace echo4d::fuzz {

// The leading option bytes of an input and the batch text after them.
struct CommandInput {
  std::vector<std::uint8_t> options;
  const std::uint8_t* batch = nullptr;
  std::size_t batch_size = 0;
};
// Splits off `option_count` leading bytes (missing ones read as 0).
CommandInput split_options(const std::uint8_t* data, std::size_t size, std::size_t option_count);

// Runs `run(args)` (a cli::run_* function) under the command line's contract: exit status 0 or
// 2, or InputError; anything else aborts with the arguments printed.
void run_command(int (*run)(const QStringList&), const QStringList& args, const char* target);

}  // namespace echo4d::fuzz
