// Fuzz target `nrrd_fields`: the input is a phase's fields NRRD, read with the valid coverage file
// of fuzz::valid_study().
#include <cstddef>
#include <cstdint>

#include "acquisition/study.h"
#include "recon/grid/nrrd_io.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto p = fuzz::write_input("fields.nrrd", data, size);
  fuzz::refusals_only("nrrd_fields", [&] {
    grid::read_cylindrical_nrrd(p, fuzz::valid_study() / acquisition::phase_coverage_name(0));
  });
  return 0;
}
