#include "tests/fuzz/fuzz_commands.h"

#include <algorithm>
#include <cstdio>
#include <string>

#include "tests/fuzz/fuzz_support.h"

namespace echo4d::fuzz {

CommandInput split_options(const std::uint8_t* data, std::size_t size, std::size_t option_count) {
  CommandInput in;
  in.options.assign(option_count, 0);
  const std::size_t n = std::min(size, option_count);
  std::copy(data, data + n, in.options.begin());
  in.batch = data + n;
  in.batch_size = size - n;
  return in;
}

void run_command(int (*run)(const QStringList&), const QStringList& args, const char* target) {
  int status = 0;
  refusals_only(target, [&] { status = run(args); });
  if (status != 0 && status != 2) {
    const std::string why =
        "exit status " + std::to_string(status) + " for echo4d " + args.join(' ').toStdString();
    report_unexpected(target, why.c_str());
  }
}

}  // namespace echo4d::fuzz
