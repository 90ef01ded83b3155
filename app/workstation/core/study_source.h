// What the window has open: one volume per cardiac phase, loaded once and shared by every panel
// and render job. Four kinds of PATH open: a sorted study folder (study.json), a raw acquisition
// folder (manifest.csv + probe.json; sorted on opening, as `echo4d demo` does), a cylindrical
// NRRD with its coverage file beside it (one phase), and a .vti volume that already holds σ and
// ε (no echo mapping; the rectilinear methods).
#pragma once

#include <Eigen/Geometry>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/workstation/core/ekg_strip.h"
#include "recon/grid/cylindrical.h"
#include "recon/grid/rect_volume.h"
#include "recon/methods/registry.h"

namespace echo4d::acquisition {
struct StudyRecord;
}

namespace echo4d::workstation {

class StudySource {
 public:
  enum class Kind { study, raw, nrrd, vti };

  // Opens and checks everything (every phase is read now, so a broken file fails here, not in
  // the middle of playback). A raw acquisition is sorted in memory (acquisition::sort_frames;
  // nothing is written). Throws InputError naming the file and the problem, with the text the
  // command line prints for it.
  static std::shared_ptr<const StudySource> open(const std::filesystem::path& path);

  Kind kind() const { return kind_; }
  // Unique to this opening (never reused in a run): caches key on it, so nothing derived from
  // one study can be served for another, even one opened from the same path.
  std::uint64_t id() const { return id_; }
  const std::filesystem::path& path() const { return path_; }
  std::string name() const;  // the folder's or file's name
  methods::GridKind grid_kind() const {
    return kind_ == Kind::vti ? methods::GridKind::rectilinear : methods::GridKind::cylindrical;
  }
  int phase_count() const;
  // Time of phase k after the R wave (EKG-gated studies; else k times the acquisition's phase
  // interval when probe.json gives it), or nothing.
  std::optional<double> phase_time_s(int k) const;
  // Where in the beat each phase lies (the EKG strip): the recording's R waves for an EKG-gated
  // study, else one cycle of phase ticks.
  const EkgStrip& ekg() const { return ekg_; }
  // Phases per second of the acquisition (1 / the gating interval), when the study knows it.
  std::optional<double> frame_rate() const { return frame_rate_; }
  std::string grid_text() const;  // "64 x 120 x 48 (r, y, phi)" or "96 x 96 x 64 voxels"
  Eigen::AlignedBox3d bounds() const;
  std::size_t bytes() const;  // the volumes held

  // Cylindrical kinds: the echo volume of phase k (field "intensity").
  const grid::CylindricalVolume& echo(int k) const;
  // .vti: the volume (fields absorption, emission).
  const grid::RectVolume& rectilinear() const;

 private:
  StudySource() = default;
  void set_timing(const acquisition::StudyRecord& record);
  Kind kind_ = Kind::study;
  std::uint64_t id_ = 0;
  std::filesystem::path path_;
  std::vector<grid::CylindricalVolume> phases_;
  std::vector<std::optional<double>> phase_times_;
  std::optional<double> frame_rate_;
  EkgStrip ekg_;
  std::unique_ptr<grid::RectVolume> rect_;
};

}  // namespace echo4d::workstation
