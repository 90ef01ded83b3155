// The echo4d NRRD dialect for cylindrical volumes (docs/formats.md): an attached header, raw or
// gzip data, axis order r fastest, then y, then φ, and key/value fields carrying the cylindrical
// geometry so other tools (3D Slicer, teem, VTK's vtkNrrdReader) can read both arrays and grid.
//
// A volume's float fields go in one file (one field: a 3D array; several: a leading axis of size
// field_count, fields interleaved per sample); its coverage mask goes in a second, uchar file with
// the same grid and `echo4d_fields:=coverage`.
#pragma once

#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include "recon/grid/cylindrical.h"

namespace echo4d::grid {

enum class NrrdEncoding { raw, gzip };

// Parses "raw" or "gzip"; throws InputError otherwise.
NrrdEncoding parse_nrrd_encoding(const std::string& name);

// Writes the fields of `volume` (atomically) with `echo4d_phase:=phase`.
void write_nrrd_fields(const std::filesystem::path& path, const CylindricalVolume& volume,
                       int phase, NrrdEncoding encoding);
// Writes the coverage mask of `volume` (atomically).
void write_nrrd_coverage(const std::filesystem::path& path, const CylindricalVolume& volume,
                         int phase, NrrdEncoding encoding);

// A parsed NRRD header: standard fields ("sizes") and key/value pairs ("echo4d_nphi").
struct NrrdHeader {
  std::string magic;  // "NRRD0004"
  std::map<std::string, std::string> fields;
  std::map<std::string, std::string> keys;
  std::size_t data_offset = 0;  // byte offset of the data after the blank line
};

// Reads and checks the header only; throws InputError naming the file and the problem.
NrrdHeader read_nrrd_header(const std::filesystem::path& path);

struct CylindricalNrrd {
  CylindricalVolume volume;
  int phase = 0;
};

// Reads a fields file and its coverage file and checks that they describe the same grid and
// phase. Every problem (not NRRD, detached data, wrong type, missing echo4d_* key, sizes that
// disagree, truncated or overlong data, corrupt gzip) throws InputError naming the file.
CylindricalNrrd read_cylindrical_nrrd(const std::filesystem::path& fields_path,
                                      const std::filesystem::path& coverage_path);

}  // namespace echo4d::grid
