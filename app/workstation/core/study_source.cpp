#include "app/workstation/core/study_source.h"

#include <atomic>
#include <cstdio>

#include "acquisition/sorter.h"
#include "acquisition/study.h"
#include "recon/cylindrical/cyl_field.h"
#include "recon/grid/nrrd_io.h"
#include "render/util/error.h"

namespace echo4d::workstation {
namespace fs = std::filesystem;

namespace {

std::string lower_extension(const fs::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

}  // namespace

std::shared_ptr<const StudySource> StudySource::open(const fs::path& path) {
  if (!fs::exists(path)) throw InputError(path.string() + ": no such file or folder");
  static std::atomic<std::uint64_t> next_id{1};
  std::shared_ptr<StudySource> source(new StudySource());
  source->id_ = next_id++;
  source->path_ = path;
  if (fs::is_directory(path)) {
    if (fs::exists(path / "study.json")) {
      source->kind_ = Kind::study;
      const acquisition::Study study = acquisition::read_study(path);
      for (std::size_t k = 0; k < study.record.phases.size(); ++k) {
        source->phases_.push_back(acquisition::load_phase(study, static_cast<int>(k)).volume);
        source->phase_times_.push_back(study.record.phases[k].time_after_r_s);
      }
      source->set_timing(study.record);
    } else if (fs::exists(path / "manifest.csv")) {
      source->kind_ = Kind::raw;
      acquisition::SortRequest request;
      request.manifest = path / "manifest.csv";
      request.probe = path / "probe.json";
      std::vector<grid::CylindricalVolume>& phases = source->phases_;
      const acquisition::StudyRecord record =
          acquisition::sort_frames(request, [&phases](int, grid::CylindricalVolume&& volume) {
            phases.push_back(std::move(volume));
            return std::optional<grid::CylindricalVolume>();
          });
      for (const acquisition::StudyPhase& p : record.phases)
        source->phase_times_.push_back(p.time_after_r_s);
      source->phase_times_.resize(phases.size());
      source->set_timing(record);
    } else {
      throw InputError(path.string() +
                       ": not a study (no study.json: a sorted study) and not an acquisition (no "
                       "manifest.csv: a raw study)");
    }
  } else if (lower_extension(path) == ".vti") {
    source->kind_ = Kind::vti;
    source->rect_ = std::make_unique<grid::RectVolume>(grid::read_vti(path));
  } else if (lower_extension(path) == ".nrrd") {
    source->kind_ = Kind::nrrd;
    fs::path coverage = path;
    coverage.replace_filename(path.stem().string() + "_coverage.nrrd");
    if (!fs::exists(coverage))
      throw InputError(path.string() + ": its coverage file " + coverage.filename().string() +
                       " is missing (a cylindrical NRRD is opened with the coverage mask the "
                       "sort writes beside it)");
    source->phases_.push_back(grid::read_cylindrical_nrrd(path, coverage).volume);
    source->phase_times_.emplace_back();
  } else {
    throw InputError(path.string() + ": not a study folder, a cylindrical .nrrd or a .vti volume");
  }
  if (source->kind_ != Kind::vti) {
    if (source->phases_.empty()) throw InputError(path.string() + ": the study has no phases");
    for (const grid::CylindricalVolume& v : source->phases_) {
      try {
        (void)v.field_index("intensity");
      } catch (const InputError& e) {
        throw InputError(path.string() + ": " + e.what());
      }
    }
  }
  return source;
}

void StudySource::set_timing(const acquisition::StudyRecord& record) {
  ekg_ = ekg_strip(record, static_cast<int>(record.phases.size()));
  // The phase interval: the EKG gating's, else the acquisition's (probe.json): successive
  // phases are that far apart in the cycle, phase 0 at the R wave.
  std::optional<double> interval = record.gating.interval_s;
  if (!interval && record.probe.acquisition && record.probe.acquisition->interval_s > 0)
    interval = record.probe.acquisition->interval_s;
  if (!interval || !(*interval > 0)) return;
  frame_rate_ = 1.0 / *interval;
  for (std::size_t k = 0; k < phase_times_.size(); ++k)
    if (!phase_times_[k]) phase_times_[k] = static_cast<double>(k) * *interval;
}

std::string StudySource::name() const {
  const fs::path p = path_.filename().empty() ? path_.parent_path() : path_;
  return p.filename().string();
}

int StudySource::phase_count() const {
  return kind_ == Kind::vti ? 1 : static_cast<int>(phases_.size());
}

std::optional<double> StudySource::phase_time_s(int k) const {
  if (k < 0 || k >= static_cast<int>(phase_times_.size())) return {};
  return phase_times_[static_cast<std::size_t>(k)];
}

std::string StudySource::grid_text() const {
  char text[96];
  if (kind_ == Kind::vti) {
    const auto& d = rect_->dims();
    std::snprintf(text, sizeof text, "%d x %d x %d voxels", d[0], d[1], d[2]);
  } else {
    const grid::CylindricalGrid& g = phases_.front().grid();
    std::snprintf(text, sizeof text, "%d x %d x %d (r, y, phi)", g.nr, g.ny, g.nphi);
  }
  return text;
}

Eigen::AlignedBox3d StudySource::bounds() const {
  return kind_ == Kind::vti ? rect_->bounds() : recon::cylindrical_bounds(phases_.front().grid());
}

std::size_t StudySource::bytes() const {
  if (kind_ == Kind::vti) return rect_->sample_count() * 2 * sizeof(float);
  std::size_t n = 0;
  for (const grid::CylindricalVolume& v : phases_)
    n += v.grid().sample_count() * (static_cast<std::size_t>(v.field_count()) * sizeof(float) + 1);
  return n;
}

const grid::CylindricalVolume& StudySource::echo(int k) const {
  ECHO4D_CHECK(kind_ != Kind::vti && k >= 0 && k < static_cast<int>(phases_.size()));
  return phases_[static_cast<std::size_t>(k)];
}

const grid::RectVolume& StudySource::rectilinear() const {
  ECHO4D_CHECK(kind_ == Kind::vti);
  return *rect_;
}

}  // namespace echo4d::workstation
