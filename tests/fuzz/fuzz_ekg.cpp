// Fuzz target `ekg`: the input is ekg.csv.
#include <cstddef>
#include <cstdint>

#include "acquisition/ekg.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto p = fuzz::write_input("ekg.csv", data, size);
  fuzz::refusals_only("ekg", [&] { acquisition::read_ekg_csv(p); });
  return 0;
}
