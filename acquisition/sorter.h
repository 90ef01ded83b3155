// Sorting digitized EKG-gated slices into one cylindrical (r, y, φ) volume per cardiac phase
// (method notes §7; geometry in docs/formats.md).
//
// Each slice, taken at rotation angle θ, is a plane through the probe axis: its columns right of
// the axis (s >= 0) are the half-plane φ = θ, the others the half-plane φ = θ + 180° (r = |s|).
// Angles uniform over 180° (θ_a = φ0 + a·180°/A) give nphi = 2A half-planes, so slice a fills
// φ index k = a and k = a + A exactly. Within a slice, grid samples (r_i, y_j) that fall between
// pixel centres are interpolated bilinearly; samples whose pixels are not all inside the probe's
// sector are not data (coverage 0). The r = 0 samples are the average of all slices' axis values.
//
// Frames are streamed: one phase volume is built at a time, its frames decoded in parallel
// (OpenMP) and dropped once placed, so memory stays near one output volume (two while sort_study
// writes one phase to disk as it builds the next).
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "acquisition/ekg.h"
#include "acquisition/study.h"
#include "recon/grid/cylindrical.h"
#include "recon/grid/nrrd_io.h"

namespace echo4d::acquisition {

enum class DuplicatePolicy { error, first, mean };

// Parses "error|first|mean"; throws InputError otherwise.
DuplicatePolicy parse_duplicate_policy(const std::string& name);
std::string duplicate_policy_name(DuplicatePolicy policy);

// The most phases one study may have (a gated cycle has tens; docs/formats.md).
inline constexpr int kMaxPhases = 1024;

struct SortRequest {
  std::filesystem::path manifest;
  std::filesystem::path probe;
  std::optional<std::filesystem::path> ekg;  // phases from time_s gated with this trace
  GatingOptions gating;                      // used only with ekg
  DuplicatePolicy duplicates = DuplicatePolicy::error;
  bool allow_gaps = false;
  // Angles off the uniform grid by at most exact_angle_tolerance of the spacing are placed at
  // their uniform angle (that is the rounding of angles written with a few decimals); up to
  // max_angle_irregularity they are resampled in φ with a warning; beyond, the sort fails.
  double exact_angle_tolerance = 0.01;
  double max_angle_irregularity = 0.25;
  double dr_mm = 0.0;  // 0: the probe's column spacing
  double dy_mm = 0.0;  // 0: the probe's row spacing
  grid::NrrdEncoding encoding = grid::NrrdEncoding::raw;
  bool threaded = true;              // false: one thread (results are identical either way)
  std::vector<std::string> command;  // recorded in the provenance
};

// Receives each finished phase volume, in phase order, and may keep it (the sorter is done with
// it). It may return a volume it no longer needs (an earlier phase's), which the sorter reuses
// for a later phase instead of allocating fresh memory.
using PhaseSink = std::function<std::optional<grid::CylindricalVolume>(
    int phase, grid::CylindricalVolume&& volume)>;

// Reads, validates, gates and sorts the frames, handing each phase volume to `sink`. Returns the
// study record (grid, QC report, provenance) with empty phase file names. Throws InputError for
// bad input, naming the file, the manifest line and the problem; when some (angle, phase) cells
// have no usable frame and allow_gaps is false it throws after examining every frame (so the
// message lists all of them) and stops calling `sink` at the first such phase.
StudyRecord sort_frames(const SortRequest& request, const PhaseSink& sink);

// sort_frames, writing STUDY_DIR atomically: volumes, coverage masks, study.json and a copy of
// the probe geometry appear together or not at all. An existing folder is replaced only if it is
// an echo4d study (never a folder of something else, and never one holding the inputs).
StudyRecord sort_study(const SortRequest& request, const std::filesystem::path& study_dir);

}  // namespace echo4d::acquisition
