// A sorted study: STUDY_DIR/study.json plus one cylindrical NRRD volume and coverage mask per
// cardiac phase (docs/formats.md). study.json carries the grid, the phase files, the probe
// geometry, provenance (every input file with its SHA-256) and the quality-control report.
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "acquisition/probe.h"
#include "recon/grid/cylindrical.h"
#include "recon/grid/nrrd_io.h"

namespace echo4d::acquisition {

inline constexpr const char* kStudyFormat = "echo4d-study";
inline constexpr int kStudyVersion = 1;

struct StudyPhase {
  int index = 0;
  std::string volume;                    // file name inside the study folder
  std::string coverage;                  // likewise
  std::optional<double> time_after_r_s;  // k·D when the phases were gated with an EKG
};

struct InputFile {
  std::string role;  // "manifest", "probe", "ekg", "frame", "video"
  std::string path;  // as given (frames: as written in the manifest)
  std::uintmax_t bytes = 0;
  std::string sha256;  // lowercase hex
};

// One manifest row and what the sort did with it (provenance and QC in one record).
struct FrameProvenance {
  int line = 0;
  std::string file;
  std::optional<int> frame;
  double angle_deg = 0.0;
  std::optional<int> manifest_phase;
  std::optional<double> time_s;
  std::vector<std::pair<std::string, std::string>> extra;  // unknown manifest columns
  int phase = -1;       // the phase it was sorted into (-1: none)
  int angle_slot = -1;  // index a of the uniform angle φ0 + a·180°/A it was placed at
  std::string status;   // "used", "rejected", "duplicate-skipped"
  std::string reason;   // why rejected or skipped
};

struct DuplicateCell {
  int angle_slot = 0;
  double angle_deg = 0.0;
  int phase = 0;
  std::vector<int> lines;  // manifest lines of the frames competing for the cell
};

struct GapCell {
  int angle_slot = 0;
  double angle_deg = 0.0;
  int phase = 0;
  std::string cause;    // "no frame listed" or the rejected frames
  bool filled = false;  // interpolated from neighbouring angles (--allow-gaps)
};

struct RejectedBeat {
  int index = 0;
  double start_s = 0.0;
  double rr_s = 0.0;
  int frames = 0;  // frames the beat held
};

struct AngleReport {
  int angle_count = 0;       // A: angles per half turn; nphi = 2A
  double spacing_deg = 0.0;  // 180°/A
  double phi0_deg = 0.0;
  double max_irregularity = 0.0;  // largest |angle − nearest uniform angle| / spacing
  bool resampled = false;         // some slices were resampled in φ
};

struct QcReport {
  int frames_listed = 0;
  int frames_read = 0;                    // decoded successfully
  int frames_used = 0;                    // placed into a volume
  std::vector<FrameProvenance> rejected;  // copies of the rejected rows, with reasons
  std::vector<DuplicateCell> duplicates;
  std::string duplicate_policy;
  std::vector<GapCell> gaps;
  std::vector<RejectedBeat> rejected_beats;
  std::optional<double> median_rr_s;
  AngleReport angles;
  std::vector<std::string> warnings;
  std::vector<std::string> notes;
};

struct Gating {
  std::string source;  // "manifest" (the phase column) or "ekg"
  std::optional<double> interval_s;
  std::optional<double> arrhythmia_tolerance;
  // EKG gating: the trace's R waves (ekg.csv's r_peak_s, strictly increasing), kept in the study
  // so the workstation's EKG strip can show where in the beat each phase lies; empty otherwise.
  std::vector<double> r_peaks_s;
};

struct StudyRecord {
  grid::CylindricalGrid grid;
  std::vector<std::string> fields;  // "intensity"
  std::string intensity_scale;      // what the values mean
  grid::NrrdEncoding encoding = grid::NrrdEncoding::raw;
  std::vector<StudyPhase> phases;
  Gating gating;
  ProbeGeometry probe;
  std::vector<std::string> command;  // the command line that made the study
  std::vector<InputFile> inputs;
  std::vector<FrameProvenance> frames;
  QcReport qc;
};

// The phase file names the sorter writes: phase_00.nrrd, phase_00_coverage.nrrd.
std::string phase_volume_name(int phase);
std::string phase_coverage_name(int phase);

// Writes study.json (atomically).
void write_study_json(const std::filesystem::path& path, const StudyRecord& study);

// Which folder a path named when a study was read (its device and inode). `echo4d sort --out`
// replaces a study by renaming a new folder over it, so a reader holding a path sees the new
// acquisition from then on; a changed identity is how it notices that the phases it has still to
// load are not the ones study.json described.
struct FolderIdentity {
  std::uint64_t device = 0;
  std::uint64_t inode = 0;
  bool operator==(const FolderIdentity&) const = default;
};

// A study as later stages use it: the folder, its grid, fields and phases, and the QC counts.
struct Study {
  std::filesystem::path dir;
  FolderIdentity identity;  // of `dir` while study.json was read
  StudyRecord record;       // frames and inputs are not read back (they are provenance only)
};

// Reads STUDY_DIR/study.json and checks it (format, version, grid, phase files present). Throws
// InputError naming the file and field, or if the folder was replaced while being read.
Study read_study(const std::filesystem::path& dir);

// Loads phase `index` of a study (its volume and coverage), checking that the NRRD grid matches
// study.json and that the folder is still the one read_study read: a study replaced in between
// (a concurrent `echo4d sort --out` into it) throws InputError instead of mixing two
// acquisitions.
grid::CylindricalNrrd load_phase(const Study& study, int index);

// Lowercase hex SHA-256 of bytes or of a file (Qt's QCryptographicHash). The file version throws
// InputError when it cannot be read.
std::string sha256_hex(const void* data, std::size_t size);
std::string sha256_file(const std::filesystem::path& path);

}  // namespace echo4d::acquisition
