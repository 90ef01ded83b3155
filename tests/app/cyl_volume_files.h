// Cylindrical NRRD inputs for the command-line suites: one way to write a test volume as the
// study names its files.
#pragma once

#include <filesystem>
#include <string>

#include "recon/grid/cylindrical.h"
#include "recon/grid/nrrd_io.h"

namespace echo4d::testing {

// Marks every sample of `volume` measured and writes it as NAME.nrrd and NAME_coverage.nrrd
// (raw, phase 0) in `dir`; returns the fields file.
inline std::filesystem::path write_measured_volume(const std::filesystem::path& dir,
                                                   const std::string& name,
                                                   echo4d::grid::CylindricalVolume& volume) {
  for (auto& c : volume.coverage()) c = echo4d::grid::kMeasured;
  const std::filesystem::path fields = dir / (name + ".nrrd");
  echo4d::grid::write_nrrd_fields(fields, volume, 0, echo4d::grid::NrrdEncoding::raw);
  echo4d::grid::write_nrrd_coverage(dir / (name + "_coverage.nrrd"), volume, 0,
                                    echo4d::grid::NrrdEncoding::raw);
  return fields;
}

}  // namespace echo4d::testing
