// Fuzz target `manifest`: the input is manifest.csv, read once for the phase column and once for
// the time column.
#include <cstddef>
#include <cstdint>

#include "acquisition/manifest.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using acquisition::PhaseColumn;
  const auto p = fuzz::write_input("manifest.csv", data, size);
  fuzz::refusals_only("manifest", [&] { acquisition::read_manifest(p, PhaseColumn::phase); });
  fuzz::refusals_only("manifest", [&] { acquisition::read_manifest(p, PhaseColumn::time_s); });
  return 0;
}
