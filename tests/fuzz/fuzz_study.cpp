// Fuzz target `study`: the input is study.json, in a folder that also holds copies of the two
// valid phases of fuzz::valid_study(); read_study, then load_phase for every phase it names.
#include <cstddef>
#include <cstdint>
#include <filesystem>

#include "acquisition/study.h"
#include "tests/fuzz/fuzz_support.h"

namespace fs = std::filesystem;
using namespace echo4d;

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  // A copy, so that no fuzzed study.json is ever written into the source tree.
  const fs::path dir = fuzz::scratch_dir() / "study";
  fs::create_directories(dir);
  for (const auto& entry : fs::directory_iterator(fuzz::valid_study()))
    if (entry.path().extension() == ".nrrd")
      fs::copy_file(entry.path(), dir / entry.path().filename(),
                    fs::copy_options::overwrite_existing);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  fuzz::write_input("study/study.json", data, size);
  fuzz::refusals_only("study", [&] {
    const acquisition::Study study = acquisition::read_study(fuzz::scratch_dir() / "study");
    for (int k = 0; k < int(study.record.phases.size()); ++k) acquisition::load_phase(study, k);
  });
  return 0;
}
