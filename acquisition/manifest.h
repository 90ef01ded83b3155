// manifest.csv: the list of digitized frames of a study, in acquisition order (docs/formats.md).
//
// A header row names the columns: `file` (image or video, relative to the manifest), `frame`
// (index inside a video; empty for still images), `angle_deg` (rotation angle of the scan plane),
// and `phase` (EKG time index) and/or `time_s` (frame time, gated with an EKG trace). Any other
// column is kept, by name, as provenance. Fields may be double-quoted ("a,b", "say ""hi""").
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace echo4d::acquisition {

// Which column gives a frame's cardiac phase: `phase` directly, or `time_s` gated with the EKG.
enum class PhaseColumn { phase, time_s };

struct ManifestRow {
  int line = 0;                // 1-based line in the manifest (the header is line 1)
  std::string file;            // as written in the manifest
  std::filesystem::path path;  // resolved against the manifest's folder
  std::optional<int> frame;    // index inside a video; empty for a still image
  double angle_deg = 0.0;
  std::optional<int> phase;      // when the column exists and the field is not empty
  std::optional<double> time_s;  // likewise
  std::vector<std::pair<std::string, std::string>> extra;  // unknown columns (provenance)
};

struct Manifest {
  std::filesystem::path path;
  std::vector<std::string> columns;        // header, in file order
  std::vector<std::string> extra_columns;  // the columns echo4d does not interpret
  std::vector<ManifestRow> rows;
};

// Reads and validates manifest.csv. `need` names the column that must be present and filled in
// every row. Every problem throws InputError "<path> line N: ..." (missing column, wrong field
// count, empty file name, non-numeric angle or time, non-integer or negative phase or frame,
// unterminated quote, no frames at all).
Manifest read_manifest(const std::filesystem::path& path, PhaseColumn need);

// Splits one CSV line into fields (RFC 4180 quoting, no embedded line breaks). Throws
// InputError "<where>: ..." for an unterminated quote or text after a closing quote.
std::vector<std::string> split_csv_line(const std::string& line, const std::string& where);

// A CSV field as a finite number / an integer; throws InputError "<where>: <what> '<text>' ...".
double parse_csv_number(const std::string& text, const std::string& where, const std::string& what);
long parse_csv_integer(const std::string& text, const std::string& where, const std::string& what);

}  // namespace echo4d::acquisition
