// Fuzz target `integrate`: `echo4d integrate --batch` on the input's JSON Lines. Byte 0 picks the
// rule, byte 1 the tolerance; the rest is the batch file, of which the first kMaxCases lines are
// used. Hangs (a case that never meets its tolerance) show as libFuzzer timeouts. A case may
// legitimately take up to the rules' cap of 2^22 evaluations per segment (0.3 s in Release,
// seconds under the fuzz build's sanitizers), so an input is held to a few cases: a long batch
// of slow but bounded cases would otherwise read as a hang.
#include <QStringList>
#include <array>
#include <cstddef>
#include <cstdint>

#include "app/cli/commands.h"
#include "tests/fuzz/fuzz_commands.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  fuzz::silence_stdout();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::array<const char*, 5> kRules = {"pcb", "trapezoid", "simpson", "power", "auto"};
  static const std::array<const char*, 4> kTolerances = {"1e-3", "1e-6", "1e-9", "1e-13"};
  constexpr int kMaxCases = 4;
  const fuzz::CommandInput in = fuzz::split_options(data, size, 2);
  std::size_t used = 0;
  for (int lines = 0; used < in.batch_size && lines < kMaxCases; ++used)
    if (in.batch[used] == '\n') ++lines;
  const auto batch = fuzz::write_input("cases.jsonl", in.batch, used);
  const QStringList args = {"integrate",
                            "--rule",
                            kRules[in.options[0] % kRules.size()],
                            "--tol",
                            kTolerances[in.options[1] % kTolerances.size()],
                            "--batch",
                            QString::fromStdString(batch.string())};
  fuzz::run_command(cli::run_integrate, args, "integrate");
  return 0;
}
