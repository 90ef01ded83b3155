// Fuzz target `vti`: the input is a rectilinear volume (.vti, VTK XML ImageData).
#include <cstddef>
#include <cstdint>

#include "recon/grid/rect_volume.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto p = fuzz::write_input("volume.vti", data, size);
  fuzz::refusals_only("vti", [&] { grid::read_vti(p); });
  return 0;
}
