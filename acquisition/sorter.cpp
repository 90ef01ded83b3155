#include "acquisition/sorter.h"

#include <algorithm>
#include <cmath>
#include <future>
#include <map>
#include <numbers>
#include <set>
#include <sstream>

#include "acquisition/frame_source.h"
#include "acquisition/manifest.h"
#include "acquisition/probe.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::acquisition {
namespace fs = std::filesystem;
using grid::CylindricalGrid;
using grid::CylindricalVolume;

DuplicatePolicy parse_duplicate_policy(const std::string& name) {
  if (name == "error") return DuplicatePolicy::error;
  if (name == "first") return DuplicatePolicy::first;
  if (name == "mean") return DuplicatePolicy::mean;
  throw InputError("--duplicates '" + name + "' is not one of error|first|mean");
}

std::string duplicate_policy_name(DuplicatePolicy p) {
  switch (p) {
    case DuplicatePolicy::error:
      return "error";
    case DuplicatePolicy::first:
      return "first";
    case DuplicatePolicy::mean:
      return "mean";
  }
  return "";
}

namespace {

constexpr double kDegPerRad = 180.0 / std::numbers::pi;
// Fractional pixel coordinates this close to a pixel centre are that centre: grid samples meant
// to land on pixels must not pick up a 1e-15 weight of a neighbour outside the sector.
constexpr double kPixelSnap = 1e-6;
constexpr std::size_t kListedInErrors = 20;
// Items one entry of such a list names before it counts the rest: a cell with a million
// duplicate rows is one short line, not megabytes.
constexpr std::size_t kListedPerEntry = 5;

// The first `most` of `total` items (of which `items` holds at least those first) joined by
// `separator`, then "... and N more[ what]" for the rest.
std::string first_few(const std::vector<std::string>& items, std::size_t total,
                      const std::string& separator, const std::string& what,
                      std::size_t most = kListedPerEntry) {
  std::string out;
  for (std::size_t i = 0; i < items.size() && i < most; ++i) {
    if (i > 0) out += separator;
    out += items[i];
  }
  if (total > most)
    out += separator + "... and " + std::to_string(total - most) + " more" +
           (what.empty() ? "" : " " + what);
  return out;
}

std::string fmt(double v, int precision = 6) {
  std::ostringstream os;
  os.precision(precision);
  os << v;
  return os.str();
}

int floor_mod(long a, long n) {
  const long m = a % n;
  return static_cast<int>(m < 0 ? m + n : m);
}

// ---------------------------------------------------------------------------------------------
// Angles: the uniform half-turn lattice θ_a = φ0 + a·Δ, Δ = 180°/A, fitted to the frame angles.

struct AngleLattice {
  int angle_count = 1;  // A
  double spacing_deg = 180.0;
  double phi0_deg = 0.0;

  // Index of the half-plane (0..2A-1) that a slice at angle θ fills with its s >= 0 side, and the
  // deviation of θ from that half-plane's uniform angle, in spacings (in [-0.5, 0.5]).
  std::pair<int, double> half_plane(double theta_deg) const {
    const double u = (theta_deg - phi0_deg) / spacing_deg;
    const double nearest = std::round(u);
    return {floor_mod(static_cast<long>(nearest), 2L * angle_count), u - nearest};
  }
};

double reduce_deg(double a, double period) {
  double r = std::fmod(a, period);
  if (r < 0) r += period;
  if (r >= period) r -= period;
  return r;
}

// The lattice of `count` angles per half turn that fits the plane angles (in [0°, 180°)) best:
// φ0 from the circular mean of their offsets from the lattice, at the lattice point nearest the
// smallest angle, or that angle itself when the angles are uniform to within `tolerance`
// (so a study acquired at exactly uniform angles has no rounding residue in its grid).
AngleLattice lattice_for(int count, const std::vector<double>& planes, double tolerance) {
  AngleLattice L;
  L.angle_count = count;
  L.spacing_deg = 180.0 / count;
  double c = 0, s = 0;
  for (double p : planes) {
    const double frac = reduce_deg(p, L.spacing_deg) / L.spacing_deg;
    c += std::cos(2 * std::numbers::pi * frac);
    s += std::sin(2 * std::numbers::pi * frac);
  }
  const double offset =
      reduce_deg(std::atan2(s, c) / (2 * std::numbers::pi) * L.spacing_deg, L.spacing_deg);
  const double lowest = planes.front();
  L.phi0_deg =
      reduce_deg(offset + L.spacing_deg * std::round((lowest - offset) / L.spacing_deg), 360.0);
  AngleLattice exact = L;
  exact.phi0_deg = lowest;
  double worst = 0;
  for (double p : planes) worst = std::max(worst, std::fabs(exact.half_plane(p).second));
  return worst <= tolerance ? exact : L;
}

double max_deviation(const AngleLattice& L, const std::vector<double>& planes) {
  double worst = 0;
  for (double p : planes) worst = std::max(worst, std::fabs(L.half_plane(p).second));
  return worst;
}

// Whether two different plane angles fall on the same lattice angle.
bool collides(const AngleLattice& L, const std::vector<double>& planes) {
  std::set<int> slots;
  for (double p : planes)
    if (!slots.insert(L.half_plane(p).first % L.angle_count).second) return true;
  return false;
}

AngleLattice fit_angle_lattice(const std::vector<double>& thetas, double tolerance,
                               double max_irregularity, std::vector<std::string>& warnings,
                               const ProbeGeometry& probe) {
  // Planes repeat every 180° (θ + 180° is the same plane, mirrored).
  std::vector<double> planes;
  for (double t : thetas) planes.push_back(reduce_deg(t, 180.0));
  std::sort(planes.begin(), planes.end());
  std::vector<double> distinct;
  for (double p : planes)
    if (distinct.empty() || p - distinct.back() > 1e-9) distinct.push_back(p);
  if (distinct.size() > 1 && distinct.front() + 180.0 - distinct.back() <= 1e-9)
    distinct.pop_back();

  // Candidate angle counts: one per distinct angle (uniform, possibly jittered angles), the
  // median spacing (whole angles missing), and what probe.json says. The smallest count whose
  // lattice holds every angle within the irregularity limit, one angle per lattice point, wins.
  std::set<int> candidates{static_cast<int>(distinct.size())};
  if (distinct.size() > 1) {
    std::vector<double> gaps;
    for (std::size_t i = 0; i + 1 < distinct.size(); ++i)
      gaps.push_back(distinct[i + 1] - distinct[i]);
    gaps.push_back(distinct.front() + 180.0 - distinct.back());
    std::nth_element(gaps.begin(), gaps.begin() + gaps.size() / 2, gaps.end());
    candidates.insert(std::max(1, static_cast<int>(std::lround(180.0 / gaps[gaps.size() / 2]))));
  }
  if (probe.acquisition) candidates.insert(probe.acquisition->angles);
  std::optional<AngleLattice> best;
  double best_deviation = 1e300;
  for (int count : candidates) {
    if (count < 1 || count > 4096) continue;
    const AngleLattice L = lattice_for(count, distinct, tolerance);
    const double deviation = max_deviation(L, distinct);
    if (deviation <= max_irregularity && !collides(L, distinct)) {
      best = L;
      break;
    }
    if (deviation < best_deviation) best_deviation = deviation, best = L;
  }
  if (!best)
    throw InputError("the frame angles imply more than 4096 angles per half turn (" +
                     std::to_string(distinct.size()) +
                     " distinct angles): that is not a rotating-probe acquisition");
  if (probe.acquisition && probe.acquisition->angles != best->angle_count)
    warnings.push_back("probe.json says " + std::to_string(probe.acquisition->angles) +
                       " angles, but the frame angles are spaced for " +
                       std::to_string(best->angle_count) + " per half turn (" +
                       fmt(best->spacing_deg) + "° apart); the frame angles win");
  return *best;
}

// ---------------------------------------------------------------------------------------------
// Slice sampling: where each grid sample (r_i, y_j) of either half of a slice falls in the image.

struct Tap {
  int lo = 0, hi = 0;  // pixel indices (equal when the sample is on a pixel centre)
  float w = 0;         // weight of hi
  bool inside = false;
};

Tap tap_at(double x, int n) {
  Tap t;
  const double nearest = std::round(x);
  if (std::fabs(x - nearest) <= kPixelSnap) x = nearest;
  if (x < 0 || x > n - 1) return t;
  t.inside = true;
  t.lo = static_cast<int>(std::floor(x));
  t.w = static_cast<float>(x - t.lo);
  t.hi = t.w > 0 ? t.lo + 1 : t.lo;
  return t;
}

class SliceSampler {
 public:
  // Sides: 0 is s >= 0 (φ = θ), 1 is s < 0 (φ = θ + 180°).
  SliceSampler(const ProbeGeometry& probe, const CylindricalGrid& g) : g_(g) {
    const std::vector<std::uint8_t> mask = probe.data_mask();
    for (int side = 0; side < 2; ++side) {
      const double sign = side == 0 ? 1.0 : -1.0;
      for (int i = 0; i < g.nr; ++i)
        cols_[side].push_back(tap_at(probe.column_of_radius(sign * g.r(i)), probe.columns));
    }
    for (int j = 0; j < g.ny; ++j) rows_.push_back(tap_at(probe.row_of_depth(g.y(j)), probe.rows));
    auto data = [&](int c, int v) {
      return mask[static_cast<std::size_t>(v) * probe.columns + c] != 0;
    };
    for (int side = 0; side < 2; ++side) {
      data_[side].assign(static_cast<std::size_t>(g.nr) * g.ny, 0);
      for (int j = 0; j < g.ny; ++j) {
        const Tap& rv = rows_[j];
        for (int i = 0; i < g.nr; ++i) {
          const Tap& cv = cols_[side][i];
          const bool ok = rv.inside && cv.inside && data(cv.lo, rv.lo) && data(cv.hi, rv.lo) &&
                          data(cv.lo, rv.hi) && data(cv.hi, rv.hi);
          data_[side][static_cast<std::size_t>(j) * g.nr + i] = ok;
        }
      }
    }
  }

  bool is_data(int side, int i, int j) const {
    return data_[side][static_cast<std::size_t>(j) * g_.nr + i] != 0;
  }

  // Adds weight · (the slice's value at sample (i, j) of `side`) into half-plane k of `field`, and
  // marks data samples measured.
  void splat(const cv::Mat& image, int side, int k, float weight, std::span<float> field,
             std::span<std::uint8_t> coverage) const {
    for (int j = 0; j < g_.ny; ++j) {
      const Tap& rv = rows_[j];
      if (!rv.inside) continue;
      const float* row_lo = image.ptr<float>(rv.lo);
      const float* row_hi = image.ptr<float>(rv.hi);
      const std::size_t base = g_.index(0, j, k);
      const std::uint8_t* ok = &data_[side][static_cast<std::size_t>(j) * g_.nr];
      for (int i = 0; i < g_.nr; ++i) {
        if (!ok[i]) continue;
        const Tap& cv = cols_[side][i];
        const float top = row_lo[cv.lo] + cv.w * (row_lo[cv.hi] - row_lo[cv.lo]);
        const float bottom = row_hi[cv.lo] + cv.w * (row_hi[cv.hi] - row_hi[cv.lo]);
        field[base + i] += weight * (top + rv.w * (bottom - top));
        coverage[base + i] = grid::kMeasured;
      }
    }
  }

 private:
  CylindricalGrid g_;
  std::vector<Tap> cols_[2];
  std::vector<Tap> rows_;
  std::vector<std::uint8_t> data_[2];
};

// The grid: Δr, Δy from the probe (or the request), trimmed to the samples some slice covers.
CylindricalGrid choose_grid(const ProbeGeometry& probe, const AngleLattice& lattice, double dr,
                            double dy) {
  CylindricalGrid g;
  g.dr = dr > 0 ? dr : probe.column_spacing_mm;
  g.dy = dy > 0 ? dy : probe.row_spacing_mm;
  g.nphi = 2 * lattice.angle_count;
  g.phi0 = lattice.phi0_deg / kDegPerRad;
  const double widest =
      std::max(probe.axis_column, probe.columns - 1 - probe.axis_column) * probe.column_spacing_mm;
  g.nr = static_cast<int>(std::floor(widest / g.dr + 1e-9)) + 1;
  g.y0 = (0.0 - probe.apex_row) * probe.row_spacing_mm;
  g.ny = static_cast<int>(std::floor((probe.rows - 1) * probe.row_spacing_mm / g.dy + 1e-9)) + 1;

  const SliceSampler all(probe, g);
  int last_i = -1, first_j = g.ny, last_j = -1;
  for (int side = 0; side < 2; ++side)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i)
        if (all.is_data(side, i, j)) {
          last_i = std::max(last_i, i);
          first_j = std::min(first_j, j);
          last_j = std::max(last_j, j);
        }
  if (last_i < 0)
    throw InputError(
        "probe.json: the sector covers no grid sample (check image_size, apex_row, "
        "sector.depth_range_mm and pixel_spacing_mm)");
  g.nr = last_i + 1;
  g.y0 += first_j * g.dy;
  g.ny = last_j - first_j + 1;
  return g;
}

// ---------------------------------------------------------------------------------------------
// The plan: every manifest row gated and placed, before any frame is decoded.

struct PlacedFrame {
  int row = 0;  // index into manifest.rows
  int phase = 0;
  int half_plane = 0;    // k filled by the slice's s >= 0 side
  double deviation = 0;  // from the uniform angle, in spacings
};

struct Plan {
  Manifest manifest;
  ProbeGeometry probe;
  AngleLattice lattice;
  CylindricalGrid grid;
  int phases = 0;
  std::vector<PlacedFrame> placed;
  // cells[phase·A + slot]: indices into `placed`, in manifest order.
  std::vector<std::vector<int>> cells;
  StudyRecord record;  // filled as the sort goes
  std::optional<EkgGate> gate;
  // Rows the EKG gating rejected, with the phase their time would have given (-1: none).
  std::vector<std::pair<int, int>> gated_out;
  // gated_out_cells[phase·A + slot]: rows gated out that would have filled that cell.
  std::vector<std::vector<int>> gated_out_cells;

  int slot_of(const PlacedFrame& f) const { return f.half_plane % lattice.angle_count; }
  double slot_angle_deg(int slot) const { return lattice.phi0_deg + slot * lattice.spacing_deg; }
};

FrameProvenance provenance_of(const ManifestRow& row) {
  FrameProvenance r;
  r.line = row.line;
  r.file = row.file;
  r.frame = row.frame;
  r.angle_deg = row.angle_deg;
  r.manifest_phase = row.phase;
  r.time_s = row.time_s;
  r.extra = row.extra;
  return r;
}

std::string cell_name(const Plan& plan, int slot, int phase) {
  return "(angle " + fmt(reduce_deg(plan.slot_angle_deg(slot), 360.0)) + "°, phase " +
         std::to_string(phase) + ")";
}

void reject(Plan& plan, int row, const std::string& reason) {
  FrameProvenance& f = plan.record.frames[row];
  f.status = "rejected";
  f.reason = reason;
}

// Phases: from the manifest's phase column, or its times gated with the EKG.
void assign_phases(Plan& plan, const SortRequest& req, std::vector<int>& phase_of_row) {
  const auto& rows = plan.manifest.rows;
  phase_of_row.assign(rows.size(), -1);
  QcReport& qc = plan.record.qc;
  if (!plan.gate) {
    int max_phase = 0;
    std::size_t max_row = 0;
    for (std::size_t r = 0; r < rows.size(); ++r) {
      phase_of_row[r] = *rows[r].phase;
      if (*rows[r].phase > max_phase) {
        max_phase = *rows[r].phase;
        max_row = r;
      }
    }
    // Each phase is one volume to sort and write: a phase index beyond what the frames could
    // fill (more phases than frames) or beyond any gated cycle is a typo, refused before minutes
    // of work and gigabytes of empty phases.
    const long allowed = std::min<long>(
        kMaxPhases, std::max<long>(static_cast<long>(rows.size()),
                                   plan.probe.acquisition ? plan.probe.acquisition->phases : 0));
    if (max_phase >= allowed)
      throw InputError(plan.manifest.path.string() + " line " + std::to_string(rows[max_row].line) +
                       ": phase " + std::to_string(max_phase) + " would make " +
                       std::to_string(max_phase + 1L) + " phases, more than " +
                       (allowed == kMaxPhases ? "echo4d sorts (" + std::to_string(kMaxPhases) + ")"
                                              : "the manifest's " + std::to_string(rows.size()) +
                                                    " frames can fill"));
    plan.phases = max_phase + 1;
    if (plan.probe.acquisition && plan.probe.acquisition->phases > plan.phases) {
      qc.warnings.push_back("probe.json says " + std::to_string(plan.probe.acquisition->phases) +
                            " phases but the manifest's highest phase is " +
                            std::to_string(max_phase) + "; the missing phases are gaps");
      plan.phases = plan.probe.acquisition->phases;
    }
    return;
  }
  plan.phases = req.gating.phases;
  const EkgGate& gate = *plan.gate;
  std::vector<int> frames_in_beat(gate.beats().size(), 0);
  int disagree = 0;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const GateResult g = gate.gate(*rows[r].time_s);
    if (g.beat >= 0) ++frames_in_beat[g.beat];
    if (g.status != GateResult::Status::accepted) {
      reject(plan, static_cast<int>(r), g.reason());
      plan.gated_out.emplace_back(static_cast<int>(r), g.nearest_phase);
      continue;
    }
    phase_of_row[r] = g.phase;
    if (rows[r].phase && *rows[r].phase != g.phase) ++disagree;
  }
  for (const Beat& b : gate.beats())
    if (b.rejected)
      qc.rejected_beats.push_back({b.index, b.start_s, b.rr_s(), frames_in_beat[b.index]});
  qc.median_rr_s = gate.median_rr_s();
  qc.notes.push_back(
      "EKG gating assumes a cyclic heart: every beat is taken to repeat the same motion, so beats "
      "whose R-R interval differs from the median (" +
      fmt(gate.median_rr_s()) + " s) by more than " + fmt(100 * req.gating.arrhythmia_tolerance) +
      "% are rejected with all their frames (" + std::to_string(qc.rejected_beats.size()) +
      " rejected)");
  if (disagree > 0)
    qc.warnings.push_back(std::to_string(disagree) +
                          " frames have a manifest 'phase' that differs from their EKG-gated phase "
                          "(the EKG wins; the manifest value is kept as provenance)");
  if ((req.gating.phases - 0.5) * req.gating.interval_s > gate.median_rr_s())
    qc.warnings.push_back("--phases × --interval-s spans more than the median R-R interval (" +
                          fmt(gate.median_rr_s()) + " s): the last phases fall in the next beat");
}

void check_angles(const Plan& plan, const SortRequest& req) {
  const auto& rows = plan.manifest.rows;
  int worst = -1;
  double worst_dev = 0;
  for (const PlacedFrame& f : plan.placed)
    if (std::fabs(f.deviation) > worst_dev) {
      worst_dev = std::fabs(f.deviation);
      worst = f.row;
    }
  if (worst_dev <= req.max_angle_irregularity) return;
  const ManifestRow& r = rows[worst];
  throw InputError(plan.manifest.path.string() + " line " + std::to_string(r.line) +
                   ": angle_deg " + fmt(r.angle_deg) + " is " + fmt(worst_dev, 3) +
                   " of the angle spacing (" + fmt(plan.lattice.spacing_deg) +
                   "°) away from the nearest uniform angle: the angles are not uniformly spaced "
                   "over 180° (at most " +
                   fmt(req.max_angle_irregularity) +
                   " of a spacing is resampled; see --max-angle-irregularity)");
}

void check_duplicates(Plan& plan, const SortRequest& req) {
  QcReport& qc = plan.record.qc;
  const int A = plan.lattice.angle_count;
  for (int p = 0; p < plan.phases; ++p)
    for (int a = 0; a < A; ++a) {
      const auto& cell = plan.cells[static_cast<std::size_t>(p) * A + a];
      if (cell.size() < 2) continue;
      DuplicateCell d{a, reduce_deg(plan.slot_angle_deg(a), 360.0), p, {}};
      for (int f : cell) d.lines.push_back(plan.manifest.rows[plan.placed[f].row].line);
      qc.duplicates.push_back(d);
    }
  qc.duplicate_policy = duplicate_policy_name(req.duplicates);
  if (qc.duplicates.empty() || req.duplicates != DuplicatePolicy::error) return;
  std::vector<std::string> cells;
  for (std::size_t i = 0; i < qc.duplicates.size() && i < kListedInErrors; ++i) {
    const DuplicateCell& d = qc.duplicates[i];
    std::vector<std::string> lines;
    for (std::size_t l = 0; l < d.lines.size() && l < kListedPerEntry; ++l)
      lines.push_back(std::to_string(d.lines[l]));
    // Appends, not a chained operator+: GCC 12 reports a false -Wrestrict for the chain.
    std::string entry = cell_name(plan, d.angle_slot, d.phase);
    entry += ": lines ";
    entry += first_few(lines, d.lines.size(), " ", "lines");
    cells.push_back(entry);
  }
  throw InputError(plan.manifest.path.string() + ": " + std::to_string(qc.duplicates.size()) +
                   " (angle, phase) cells have more than one frame:\n  " +
                   first_few(cells, qc.duplicates.size(), "\n  ", "", kListedInErrors) +
                   "\nuse --duplicates first (keep the first) or --duplicates mean (average them)");
}

// The size of the manifest's first frame, from its header (a still image) or its stream (a
// video), for a probe.json without image_size.
std::array<int, 2> first_frame_size(const Manifest& manifest, const fs::path& probe) {
  if (manifest.rows.empty())
    throw InputError(probe.string() +
                     ": field 'image_size' is missing and the manifest lists no "
                     "frame to take it from");
  const ManifestRow& row = manifest.rows.front();
  try {
    VideoFrameReader video;
    const ImageSize size =
        row.frame ? video.size(row.path) : still_image_size(read_file_bytes(row.path));
    return {size.columns, size.rows};
  } catch (const FrameError& e) {
    throw InputError(probe.string() + ": field 'image_size' is missing, and the first frame (" +
                     manifest.path.string() + " line " + std::to_string(row.line) + ", " +
                     row.file + ") cannot give it: " + e.what());
  }
}

Plan make_plan(const SortRequest& req) {
  Plan plan;
  plan.manifest = read_manifest(req.manifest, req.ekg ? PhaseColumn::time_s : PhaseColumn::phase);
  plan.probe =
      read_probe_json(req.probe, [&] { return first_frame_size(plan.manifest, req.probe); });
  if (req.ekg) {
    req.gating.validate();
    plan.gate.emplace(read_ekg_csv(*req.ekg), req.gating);
  }
  if (!(req.max_angle_irregularity >= req.exact_angle_tolerance &&
        req.max_angle_irregularity <= 0.5))
    throw InputError("--max-angle-irregularity must be between " + fmt(req.exact_angle_tolerance) +
                     " and 0.5 (a fraction of the angle spacing)");
  const auto& rows = plan.manifest.rows;
  for (const auto& row : rows) plan.record.frames.push_back(provenance_of(row));
  plan.record.qc.frames_listed = static_cast<int>(rows.size());

  std::vector<int> phase_of_row;
  assign_phases(plan, req, phase_of_row);
  std::vector<double> thetas;
  for (std::size_t r = 0; r < rows.size(); ++r)
    if (phase_of_row[r] >= 0) thetas.push_back(rows[r].angle_deg);
  if (thetas.empty())
    throw InputError(req.manifest.string() + ": no frame is left after EKG gating (all " +
                     std::to_string(rows.size()) +
                     " were rejected; first reason: " + plan.record.frames.front().reason + ")");
  plan.lattice = fit_angle_lattice(thetas, req.exact_angle_tolerance, req.max_angle_irregularity,
                                   plan.record.qc.warnings, plan.probe);
  plan.grid = choose_grid(plan.probe, plan.lattice, req.dr_mm, req.dy_mm);

  const int A = plan.lattice.angle_count;
  plan.cells.assign(static_cast<std::size_t>(plan.phases) * A, {});
  for (std::size_t r = 0; r < rows.size(); ++r) {
    if (phase_of_row[r] < 0) continue;
    const auto [k, dev] = plan.lattice.half_plane(rows[r].angle_deg);
    PlacedFrame f{static_cast<int>(r), phase_of_row[r], k, dev};
    plan.record.frames[r].phase = f.phase;
    plan.record.frames[r].angle_slot = plan.slot_of(f);
    plan.cells[static_cast<std::size_t>(f.phase) * A + plan.slot_of(f)].push_back(
        static_cast<int>(plan.placed.size()));
    plan.placed.push_back(f);
  }
  plan.gated_out_cells.assign(plan.cells.size(), {});
  for (const auto& [r, phase] : plan.gated_out) {
    const auto [k, dev] = plan.lattice.half_plane(rows[r].angle_deg);
    if (phase < 0 || std::fabs(dev) > req.max_angle_irregularity) continue;
    plan.gated_out_cells[static_cast<std::size_t>(phase) * A + k % A].push_back(r);
  }
  check_angles(plan, req);
  check_duplicates(plan, req);

  AngleReport& ar = plan.record.qc.angles;
  ar.angle_count = A;
  ar.spacing_deg = plan.lattice.spacing_deg;
  ar.phi0_deg = plan.lattice.phi0_deg;
  for (const PlacedFrame& f : plan.placed)
    ar.max_irregularity = std::max(ar.max_irregularity, std::fabs(f.deviation));
  ar.resampled = ar.max_irregularity > req.exact_angle_tolerance;
  if (ar.resampled)
    plan.record.qc.warnings.push_back(
        "the angles are not exactly uniform (largest deviation " + fmt(ar.max_irregularity, 3) +
        " of the " + fmt(ar.spacing_deg) +
        "° spacing): slices were resampled in φ onto the "
        "uniform grid by linear interpolation between neighbouring angles");
  return plan;
}

// ---------------------------------------------------------------------------------------------
// One phase: decode its frames in parallel, place them, then fill gaps / resample in φ.

struct CellOutcome {
  std::vector<int> used;                            // indices into plan.placed
  std::vector<std::pair<int, std::string>> failed;  // (placed index, reason)
  std::vector<int> skipped;  // duplicates not decoded under --duplicates first
  double deviation = 0;      // mean deviation of the used frames, in spacings
};

// A frame of another size than probe.json's image_size is refused: from its header or stream
// before it is decoded (a small file declaring 30000 x 30000 pixels would take gigabytes), and
// again once decoded (a decoder may disagree with the header).
void check_frame_size(const Plan& plan, const ImageSize& size, const char* seen) {
  if (size.columns != plan.probe.columns || size.rows != plan.probe.rows)
    throw FrameError("frame is " + std::to_string(size.columns) + "x" + std::to_string(size.rows) +
                     " pixels" + seen + ", but probe.json's image_size is " +
                     std::to_string(plan.probe.columns) + "x" + std::to_string(plan.probe.rows));
}

cv::Mat load_frame(const Plan& plan, const ManifestRow& row, VideoFrameReader& video,
                   std::string& sha256) {
  cv::Mat image;
  if (row.frame) {
    check_frame_size(plan, video.size(row.path), " (as its video stream declares)");
    image = video.read(row.path, *row.frame);
  } else {
    const std::vector<std::uint8_t> bytes = read_file_bytes(row.path);
    sha256 = sha256_hex(bytes.data(), bytes.size());
    check_frame_size(plan, still_image_size(bytes), " (as its header declares; not decoded)");
    image = decode_still_image(bytes);
  }
  check_frame_size(plan, {image.cols, image.rows}, "");
  return image;
}

CellOutcome place_cell(const Plan& plan, const std::vector<int>& cell, DuplicatePolicy policy,
                       const SliceSampler& sampler, VideoFrameReader& video,
                       std::vector<std::string>& row_sha, CylindricalVolume& volume) {
  CellOutcome out;
  std::vector<cv::Mat> images;
  for (int f : cell) {
    if (policy == DuplicatePolicy::first && !images.empty()) {
      out.skipped.push_back(f);
      continue;
    }
    const ManifestRow& row = plan.manifest.rows[plan.placed[f].row];
    try {
      images.push_back(load_frame(plan, row, video, row_sha[plan.placed[f].row]));
      out.used.push_back(f);
    } catch (const FrameError& e) {
      out.failed.emplace_back(f, e.what());
    } catch (const cv::Exception& e) {
      out.failed.emplace_back(f, std::string("OpenCV could not read it: ") + e.what());
    }
  }
  if (images.empty()) return out;
  const float weight = 1.0f / static_cast<float>(images.size());
  const int A = plan.lattice.angle_count;
  for (std::size_t n = 0; n < images.size(); ++n) {
    const PlacedFrame& f = plan.placed[out.used[n]];
    out.deviation += f.deviation / static_cast<double>(images.size());
    sampler.splat(images[n], 0, f.half_plane, weight, volume.field(0), volume.coverage());
    sampler.splat(images[n], 1, (f.half_plane + A) % (2 * A), weight, volume.field(0),
                  volume.coverage());
  }
  return out;
}

// Interpolates, for every half-plane k that is missing or off its uniform angle, between the
// nearest measured half-planes on either side (same phase), linear in angle. The axis (i = 0) is
// left alone: it is already the mean of all slices' axis values.
void resample_in_phi(CylindricalVolume& volume, const std::vector<char>& measured,
                     const std::vector<double>& deviation, double exact_tolerance) {
  const CylindricalGrid& g = volume.grid();
  const int n = g.nphi;
  std::vector<int> todo;
  for (int k = 0; k < n; ++k)
    if (!measured[k] || std::fabs(deviation[k]) > exact_tolerance) todo.push_back(k);
  if (todo.empty()) return;
  const std::vector<float> src(volume.field(0).begin(), volume.field(0).end());
  const std::vector<std::uint8_t> src_cov(volume.coverage().begin(), volume.coverage().end());
  auto field = volume.field(0);
  auto cov = volume.coverage();
  for (int k : todo) {
    // Signed angular distance (in spacings, within half a turn) of each measured half-plane.
    int lo = -1, hi = -1;
    double d_lo = -1e300, d_hi = 1e300;
    for (int m = 0; m < n; ++m) {
      if (!measured[m]) continue;
      double d = m + deviation[m] - k;
      d -= n * std::round(d / n);
      if (d <= 0 && d > d_lo) d_lo = d, lo = m;
      if (d > 0 && d < d_hi) d_hi = d, hi = m;
    }
    ECHO4D_CHECK_MSG(lo >= 0 && hi >= 0, "half-plane " << k << " has no measured neighbours");
    const double w = -d_lo / (d_hi - d_lo);  // weight of hi
    const std::uint8_t filled =
        measured[k] ? std::uint8_t{grid::kMeasured} : std::uint8_t{grid::kGapFilled};
    for (int j = 0; j < g.ny; ++j)
      for (int i = 1; i < g.nr; ++i) {
        const std::size_t a = g.index(i, j, lo), b = g.index(i, j, hi), t = g.index(i, j, k);
        const bool data = src_cov[a] != grid::kNotData && (w == 0 || src_cov[b] != grid::kNotData);
        field[t] = static_cast<float>((1 - w) * src[a] + w * src[b]);
        cov[t] = data ? filled : std::uint8_t{grid::kNotData};
      }
  }
}

struct PhaseResult {
  std::vector<GapCell> gaps;
};

PhaseResult build_phase(Plan& plan, const SortRequest& req, int phase, const SliceSampler& sampler,
                        std::vector<std::string>& row_sha, CylindricalVolume& volume,
                        Progress& progress) {
  const int A = plan.lattice.angle_count;
  std::vector<CellOutcome> outcomes(A);
  std::vector<std::string> internal(A);
#pragma omp parallel if (req.threaded)
  {
    VideoFrameReader video;
#pragma omp for schedule(dynamic)
    for (int a = 0; a < A; ++a) {
      // Exceptions must not leave an OpenMP region: keep them and rethrow after it.
      try {
        const auto& cell = plan.cells[static_cast<std::size_t>(phase) * A + a];
        outcomes[a] = place_cell(plan, cell, req.duplicates, sampler, video, row_sha, volume);
        progress.advance(cell.size());
      } catch (const std::exception& e) {
        internal[a] = e.what();
      }
    }
  }
  for (const auto& e : internal)
    if (!e.empty()) throw InternalError("sorting phase " + std::to_string(phase) + ": " + e);

  PhaseResult result;
  std::vector<char> measured(2 * A, 0);
  std::vector<double> deviation(2 * A, 0.0);
  QcReport& qc = plan.record.qc;
  const auto frame_problem = [&](int row, const std::string& reason) {
    return "line " + std::to_string(plan.record.frames[row].line) + " " +
           plan.record.frames[row].file + ": " + reason;
  };
  for (int a = 0; a < A; ++a) {
    const CellOutcome& o = outcomes[a];
    std::vector<std::string> problems;
    for (const auto& [f, reason] : o.failed) {
      const int row = plan.placed[f].row;
      reject(plan, row, reason);
      qc.rejected.push_back(plan.record.frames[row]);
      problems.push_back(frame_problem(row, reason));
    }
    std::string cause = first_few(problems, problems.size(), "; ", "frames");
    for (int f : o.skipped) {
      FrameProvenance& r = plan.record.frames[plan.placed[f].row];
      r.status = "duplicate-skipped";
      r.reason = "--duplicates first kept an earlier frame of this (angle, phase)";
    }
    for (int f : o.used) plan.record.frames[plan.placed[f].row].status = "used";
    qc.frames_read += static_cast<int>(o.used.size());
    qc.frames_used += static_cast<int>(o.used.size());
    if (o.used.empty()) {
      // A cell the EKG gating emptied says so: its frames were listed, then rejected.
      const auto& gated = plan.gated_out_cells[static_cast<std::size_t>(phase) * A + a];
      if (cause.empty() && !gated.empty()) {
        std::vector<std::string> rejected;
        for (int row : gated)
          rejected.push_back(
              frame_problem(row, "rejected by the EKG gating: " + plan.record.frames[row].reason));
        cause = first_few(rejected, rejected.size(), "; ", "frames");
      }
      if (cause.empty()) cause = "no frame listed";
      result.gaps.push_back(
          {a, reduce_deg(plan.slot_angle_deg(a), 360.0), phase, cause, req.allow_gaps});
      continue;
    }
    // Which half-planes the cell's frames filled (a slice at θ + 180° fills them mirrored).
    const int k = plan.placed[o.used.front()].half_plane;
    measured[k] = measured[(k + A) % (2 * A)] = 1;
    deviation[k] = deviation[(k + A) % (2 * A)] = o.deviation;
  }
  if (!result.gaps.empty() && !req.allow_gaps) return result;
  if (std::find(measured.begin(), measured.end(), 1) == measured.end())
    throw InputError(req.manifest.string() + ": phase " + std::to_string(phase) +
                     " has no usable frame at any angle, so --allow-gaps cannot fill it");
  volume.unify_axis();
  resample_in_phi(volume, measured, deviation, req.exact_angle_tolerance);
  return result;
}

std::string gap_message(const Plan& plan, const std::vector<GapCell>& gaps) {
  std::vector<std::string> cells;
  for (std::size_t i = 0; i < gaps.size() && i < kListedInErrors; ++i)
    cells.push_back(cell_name(plan, gaps[i].angle_slot, gaps[i].phase) + ": " + gaps[i].cause);
  return plan.manifest.path.string() + ": " + std::to_string(gaps.size()) +
         " (angle, phase) cells have no usable frame:\n  " +
         first_few(cells, gaps.size(), "\n  ", "", kListedInErrors) +
         "\nrerun with --allow-gaps to fill them from the neighbouring angles of the same phase";
}

// Checksums of every input, reusing the hashes of frames already read.
void record_inputs(Plan& plan, const SortRequest& req, const std::vector<std::string>& row_sha) {
  auto input = [](const std::string& role, const fs::path& path, const std::string& shown,
                  const std::string& known_sha) {
    std::error_code ec;
    InputFile in{role, shown, fs::file_size(path, ec), known_sha};
    if (ec) throw InputError(path.string() + ": cannot read its size for the provenance record");
    if (in.sha256.empty()) in.sha256 = sha256_file(path);
    return in;
  };
  auto& inputs = plan.record.inputs;
  inputs.push_back(input("manifest", req.manifest, req.manifest.string(), ""));
  inputs.push_back(input("probe", req.probe, req.probe.string(), ""));
  if (req.ekg) inputs.push_back(input("ekg", *req.ekg, req.ekg->string(), ""));
  // Distinct frame files in manifest order; files never decoded are hashed here, in parallel.
  const auto& rows = plan.manifest.rows;
  std::vector<int> first_row;
  std::set<fs::path> seen;
  for (std::size_t r = 0; r < rows.size(); ++r)
    if (seen.insert(rows[r].path).second) first_row.push_back(static_cast<int>(r));
  std::map<fs::path, std::string> known;
  for (std::size_t r = 0; r < rows.size(); ++r)
    if (!row_sha[r].empty()) known[rows[r].path] = row_sha[r];
  std::vector<InputFile> files(first_row.size());
  std::vector<std::string> missing(first_row.size());
#pragma omp parallel for schedule(dynamic) if (req.threaded)
  for (std::size_t n = 0; n < first_row.size(); ++n) {
    const ManifestRow& row = rows[first_row[n]];
    std::error_code ec;
    if (!fs::is_regular_file(row.path, ec)) {
      missing[n] = "missing";
      continue;
    }
    try {
      const auto it = known.find(row.path);
      files[n] = input(row.frame ? "video" : "frame", row.path, row.file,
                       it == known.end() ? "" : it->second);
    } catch (const std::exception& e) {
      missing[n] = e.what();
    }
  }
  for (std::size_t n = 0; n < first_row.size(); ++n)
    if (missing[n].empty()) inputs.push_back(files[n]);
}

}  // namespace

StudyRecord sort_frames(const SortRequest& req, const PhaseSink& sink) {
  Plan plan = make_plan(req);
  StudyRecord& record = plan.record;
  record.grid = plan.grid;
  record.fields = {"intensity"};
  record.intensity_scale =
      "frame pixel value divided by the largest value of its bit depth (255 or 65535): 0..1";
  record.encoding = req.encoding;
  record.probe = plan.probe;
  record.command = req.command;
  record.gating.source = plan.gate ? "ekg" : "manifest";
  if (plan.gate) {
    record.gating.interval_s = req.gating.interval_s;
    record.gating.arrhythmia_tolerance = req.gating.arrhythmia_tolerance;
    // Beat b runs from R wave b to R wave b + 1: the starts and the last end are the trace.
    for (const Beat& b : plan.gate->beats()) record.gating.r_peaks_s.push_back(b.start_s);
    if (!plan.gate->beats().empty())
      record.gating.r_peaks_s.push_back(plan.gate->beats().back().end_s);
  }

  const SliceSampler sampler(plan.probe, plan.grid);
  std::vector<std::string> row_sha(plan.manifest.rows.size());
  std::vector<GapCell> gaps;
  Progress progress("sort", plan.placed.size());
  std::optional<CylindricalVolume> spare;
  for (int p = 0; p < plan.phases; ++p) {
    CylindricalVolume volume;
    if (spare && spare->grid() == plan.grid && spare->field_names() == record.fields) {
      volume = std::move(*spare);
      std::fill(volume.field(0).begin(), volume.field(0).end(), 0.0f);
      std::fill(volume.coverage().begin(), volume.coverage().end(), grid::kNotData);
    } else {
      volume = CylindricalVolume(plan.grid, record.fields);
    }
    spare.reset();
    const PhaseResult r = build_phase(plan, req, p, sampler, row_sha, volume, progress);
    gaps.insert(gaps.end(), r.gaps.begin(), r.gaps.end());
    if (gaps.empty() || req.allow_gaps) spare = sink(p, std::move(volume));
    StudyPhase phase;
    phase.index = p;
    if (plan.gate) phase.time_after_r_s = p * req.gating.interval_s;
    record.phases.push_back(phase);
  }
  progress.finish();
  record.qc.gaps = gaps;
  if (!gaps.empty() && !req.allow_gaps) throw InputError(gap_message(plan, gaps));
  if (!gaps.empty())
    record.qc.warnings.push_back(std::to_string(gaps.size()) +
                                 " (angle, phase) cells had no usable frame and were filled from "
                                 "the neighbouring angles of the same phase (coverage value 2)");
  for (FrameProvenance& f : record.frames)
    if (f.status.empty()) f.status = "rejected";  // gated out before placement
  for (const FrameProvenance& f : record.frames)
    if (f.status == "rejected" && f.phase < 0) record.qc.rejected.push_back(f);
  std::sort(record.qc.rejected.begin(), record.qc.rejected.end(),
            [](const FrameProvenance& a, const FrameProvenance& b) { return a.line < b.line; });
  record_inputs(plan, req, row_sha);
  return record;
}

namespace {

void check_output_folder(const SortRequest& req, const fs::path& dir) {
  // Every input: the manifest, the probe, the EKG and each frame the manifest names (frames
  // may live anywhere, not only beside the manifest). The manifest is read here once more, before
  // anything is written; sort_frames reads it again (a CSV pass, small beside the sort).
  std::vector<fs::path> inputs = {req.manifest, req.probe};
  if (req.ekg) inputs.push_back(*req.ekg);
  for (const ManifestRow& row :
       read_manifest(req.manifest, req.ekg ? PhaseColumn::time_s : PhaseColumn::phase).rows)
    inputs.push_back(row.path);
  check_output_apart(dir, inputs);
  std::error_code ec;
  if (!fs::exists(dir, ec)) return;
  if (!fs::is_directory(dir, ec) || !fs::exists(dir / "study.json", ec))
    throw InputError(dir.string() +
                     ": exists and is not an echo4d study; refusing to replace it "
                     "(choose a new --out, or remove it yourself)");
}

}  // namespace

StudyRecord sort_study(const SortRequest& req, const fs::path& study_dir_given) {
  // "out/study/" names the same folder as "out/study"; the atomic writer needs the latter (a
  // trailing separator would put its temporary folder inside the target).
  fs::path study_dir = study_dir_given.lexically_normal();
  if (study_dir.filename().empty() && study_dir.has_parent_path())
    study_dir = study_dir.parent_path();
  check_output_folder(req, study_dir);
  StudyRecord record;
  write_directory_atomically(study_dir, [&](const fs::path& tmp) {
    // Each phase is written by a second thread while the next one is sorted: writing a volume
    // is mostly waiting for the disk, which would otherwise idle both cores.
    // The writer returns the volume it wrote, which the sorter then refills (fresh 100 MB
    // allocations would cost a page fault per 4 KiB).
    std::future<CylindricalVolume> writing;
    record = sort_frames(req, [&](int phase, CylindricalVolume&& volume) {
      std::optional<CylindricalVolume> done;
      if (writing.valid()) done = writing.get();  // rethrows a failed write
      writing =
          std::async(std::launch::async, [&tmp, &req, phase, v = std::move(volume)]() mutable {
            grid::write_nrrd_fields(tmp / phase_volume_name(phase), v, phase, req.encoding);
            grid::write_nrrd_coverage(tmp / phase_coverage_name(phase), v, phase, req.encoding);
            return std::move(v);
          });
      return done;
    });
    if (writing.valid()) writing.get();
    for (StudyPhase& p : record.phases) {
      p.volume = phase_volume_name(p.index);
      p.coverage = phase_coverage_name(p.index);
    }
    write_study_json(tmp / "study.json", record);
  });
  return record;
}

}  // namespace echo4d::acquisition
