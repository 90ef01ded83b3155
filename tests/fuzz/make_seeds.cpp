// make_fuzz_seeds OUT: writes the seed corpus of every fuzz target into OUT/<target>/seed-*
// (tests/data/fuzz/ is its committed output; scripts/fuzz.sh --seeds reruns it). Every seed is a
// valid input made by echo4d itself, so the fuzzer starts from the formats' real shapes.
#include <QStringList>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "acquisition/study.h"
#include "recon/grid/nrrd_io.h"
#include "recon/methods/registry.h"
#include "tests/fuzz/fuzz_support.h"

namespace fs = std::filesystem;
using namespace echo4d;

namespace {

void write_seed(const fs::path& out, const std::string& target, const std::string& name,
                const std::string& bytes) {
  fs::create_directories(out / target);
  std::ofstream f(out / target / ("seed-" + name), std::ios::binary | std::ios::trunc);
  f << bytes;
  if (!f) throw std::runtime_error("cannot write a seed of " + target);
}

std::string file_bytes(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A gzip-encoded copy of a study phase (the sorter writes raw by default).
void write_gzip_phase(const fs::path& study, const fs::path& scratch) {
  const grid::CylindricalNrrd phase = grid::read_cylindrical_nrrd(
      study / acquisition::phase_volume_name(0), study / acquisition::phase_coverage_name(0));
  grid::write_nrrd_fields(scratch / "gzip.nrrd", phase.volume, phase.phase,
                          grid::NrrdEncoding::gzip);
  grid::write_nrrd_coverage(scratch / "gzip_coverage.nrrd", phase.volume, phase.phase,
                            grid::NrrdEncoding::gzip);
}

std::string option_bytes(std::initializer_list<int> values) {
  std::string s;
  for (int v : values) s.push_back(static_cast<char>(v));
  return s;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: make_fuzz_seeds OUT\n");
    return 2;
  }
  const fs::path out = argv[1];
  try {
    const fs::path study = fuzz::valid_study();
    const fs::path acquisition = study.parent_path() / "acquisition";
    write_gzip_phase(study, fuzz::scratch_dir());
    write_seed(out, "nrrd_fields", "raw", file_bytes(study / acquisition::phase_volume_name(0)));
    write_seed(out, "nrrd_fields", "gzip", file_bytes(fuzz::scratch_dir() / "gzip.nrrd"));
    write_seed(out, "nrrd_coverage", "raw",
               file_bytes(study / acquisition::phase_coverage_name(0)));
    write_seed(out, "nrrd_coverage", "gzip",
               file_bytes(fuzz::scratch_dir() / "gzip_coverage.nrrd"));
    write_seed(out, "vti", "volume", file_bytes(fuzz::ray_volumes().rectilinear));
    write_seed(out, "manifest", "phantom", file_bytes(acquisition / "manifest.csv"));
    write_seed(out, "probe", "phantom", file_bytes(acquisition / "probe.json"));
    write_seed(out, "ekg", "phantom", file_bytes(acquisition / "ekg.csv"));
    write_seed(out, "study", "phantom", file_bytes(study / "study.json"));

    // integrate: byte 0 the rule, byte 1 the tolerance (fuzz_integrate.cpp), then cases of the
    // shapes the reference file holds: ordinary, dense, empty, along an edge, tiny.
    const std::string cases =
        "{\"id\": 0, \"sigma\": [0.1,0.3,0.2,0.8,0.1,0.01,0.06,0.1], \"emission\": "
        "[0.7,0.9,0.2,0.9,0.04,0.8,0.07,0.01], \"from\": [0.3,0,0.5], \"to\": [0.8,1,0.6]}\n"
        "{\"id\": \"dense\", \"sigma\": [40,30,20,35,10,25,40,5], \"emission\": "
        "[1,1,1,1,1,1,1,1], \"from\": [0,0,0], \"to\": [1,1,1]}\n"
        "{\"id\": [1], \"sigma\": [0,0,0,0,0,0,0,0], \"emission\": [1,2,3,4,5,6,7,8], "
        "\"from\": [0,0.5,0.5], \"to\": [1,0.5,0.5]}\n"
        "{\"id\": null, \"sigma\": [1,2,3,4,5,6,7,8], \"emission\": [8,7,6,5,4,3,2,1], "
        "\"from\": [0,0,0], \"to\": [1,0,0]}\n"
        "{\"id\": 4, \"sigma\": [1,1,1,1,1,1,1,1], \"emission\": [1,1,1,1,1,1,1,1], "
        "\"from\": [0.5,0.5,0.5], \"to\": [0.5,0.5,0.500000001]}\n";
    for (int rule = 0; rule < 5; ++rule)
      write_seed(out, "integrate", "rule" + std::to_string(rule), option_bytes({rule, 1}) + cases);

    // ray: byte 0 the method, byte 1 the tolerance, byte 2 cp's rule (fuzz_ray.cpp); rays
    // axis-aligned, diagonal, through the cylinder's axis, tangent to a face, from inside.
    const std::string rays =
        "{\"id\": 0, \"origin\": [0.2, -0.1, -5], \"direction\": [0, 0, 1]}\n"
        "{\"id\": 1, \"origin\": [-3, -4, -2], \"direction\": [1, 1, 1]}\n"
        "{\"id\": 2, \"origin\": [-9, 0.2, 0], \"direction\": [1, 0, 0]}\n"
        "{\"id\": 3, \"origin\": [1.5, -2, -9], \"direction\": [0, 0, 1]}\n"
        "{\"id\": 4, \"origin\": [0.1, 0, 1], \"direction\": [-0.3, 0.2, -1]}\n";
    int index = 0;
    for (const methods::Method* m : methods::MethodRegistry::builtin().methods())
      if (m->info().single_rays) {
        write_seed(out, "ray", m->info().name, option_bytes({index, 1, 4}) + rays);
        ++index;
      }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "make_fuzz_seeds: %s\n", e.what());
    return 1;
  }
  return 0;
}
