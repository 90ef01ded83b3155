// Fuzz target `probe`: the input is probe.json.
#include <cstddef>
#include <cstdint>

#include "acquisition/probe.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto p = fuzz::write_input("probe.json", data, size);
  fuzz::refusals_only("probe", [&] { acquisition::read_probe_json(p); });
  return 0;
}
