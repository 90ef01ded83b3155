// Fuzz target `nrrd_coverage`: the input is a phase's coverage NRRD, read with the valid fields
// file of fuzz::valid_study().
#include <cstddef>
#include <cstdint>

#include "acquisition/study.h"
#include "recon/grid/nrrd_io.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  const auto p = fuzz::write_input("coverage.nrrd", data, size);
  fuzz::refusals_only("nrrd_coverage", [&] {
    grid::read_cylindrical_nrrd(fuzz::valid_study() / acquisition::phase_volume_name(0), p);
  });
  return 0;
}
