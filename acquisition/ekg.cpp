#include "acquisition/ekg.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "acquisition/manifest.h"
#include "render/util/error.h"

namespace echo4d::acquisition {

namespace {
std::string seconds(double s) {
  std::ostringstream os;
  os.precision(6);
  os << s << " s";
  return os.str();
}
}  // namespace

EkgTrace read_ekg_csv(const std::filesystem::path& path) {
  require_regular_file(path, "the EKG file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path.string() + ": cannot open the EKG file");
  EkgTrace trace;
  trace.path = path;
  std::string line;
  int number = 0;
  int column = -1;
  std::size_t columns = 0;
  while (std::getline(in, line)) {
    ++number;
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line.erase(0, 3);
    const std::string at = path.string() + " line " + std::to_string(number);
    if (line.find_first_not_of(" \t") == std::string::npos) continue;
    const auto f = split_csv_line(line, at);
    if (column < 0) {
      const auto it = std::find(f.begin(), f.end(), "r_peak_s");
      if (it == f.end()) throw InputError(at + ": missing column 'r_peak_s' in the header");
      column = static_cast<int>(it - f.begin());
      columns = f.size();
      continue;
    }
    if (f.size() != columns)
      throw InputError(at + ": " + std::to_string(f.size()) + " fields, but the header has " +
                       std::to_string(columns) + " columns");
    const double t = parse_csv_number(f[column], at, "r_peak_s");
    if (!trace.r_peaks_s.empty() && !(t > trace.r_peaks_s.back()))
      throw InputError(at + ": R wave at " + seconds(t) +
                       " does not come after the previous one (" + seconds(trace.r_peaks_s.back()) +
                       ")");
    trace.r_peaks_s.push_back(t);
  }
  if (column < 0) throw InputError(path.string() + ": empty EKG file (no header row)");
  if (trace.r_peaks_s.size() < 2)
    throw InputError(path.string() + ": needs at least two R waves to delimit a beat, found " +
                     std::to_string(trace.r_peaks_s.size()));
  return trace;
}

void GatingOptions::validate() const {
  if (phases < 1) throw InputError("--phases must be at least 1, got " + std::to_string(phases));
  if (!(std::isfinite(interval_s) && interval_s > 0))
    throw InputError("--interval-s must be a positive number of seconds");
  if (!(std::isfinite(arrhythmia_tolerance) && arrhythmia_tolerance >= 0 &&
        arrhythmia_tolerance < 1))
    throw InputError("--arrhythmia-tolerance must be a fraction in [0, 1), e.g. 0.2 for 20%");
}

std::string GateResult::reason() const {
  switch (status) {
    case Status::accepted:
      return "";
    case Status::before_first_r_wave:
      return "frame time is before the first R wave";
    case Status::after_last_r_wave:
      return "frame time is after the last R wave (the beat's length is unknown)";
    case Status::arrhythmic_beat:
      return "frame is in arrhythmic beat " + std::to_string(beat) +
             " (rejected: its R-R interval is off the median)";
    case Status::beyond_last_phase:
      return "frame is " + seconds(after_r_s) + " after its R wave, beyond the last phase";
  }
  return "";
}

EkgGate::EkgGate(const EkgTrace& trace, const GatingOptions& options) : options_(options) {
  options_.validate();
  ECHO4D_CHECK(trace.r_peaks_s.size() >= 2);
  std::vector<double> rr;
  for (std::size_t b = 0; b + 1 < trace.r_peaks_s.size(); ++b) {
    beats_.push_back({static_cast<int>(b), trace.r_peaks_s[b], trace.r_peaks_s[b + 1], false});
    rr.push_back(beats_.back().rr_s());
  }
  std::sort(rr.begin(), rr.end());
  const std::size_t n = rr.size();
  median_rr_s_ = n % 2 ? rr[n / 2] : 0.5 * (rr[n / 2 - 1] + rr[n / 2]);
  for (Beat& b : beats_)
    b.rejected = std::fabs(b.rr_s() - median_rr_s_) > options_.arrhythmia_tolerance * median_rr_s_;
}

GateResult EkgGate::gate(double t) const {
  GateResult g;
  if (t < beats_.front().start_s) {
    g.status = GateResult::Status::before_first_r_wave;
    return g;
  }
  const auto phase_after_r = [&](double after_r_s) {
    const double k = std::floor(after_r_s / options_.interval_s + 0.5);
    return k < options_.phases ? static_cast<int>(k) : -1;
  };
  if (t >= beats_.back().end_s) {
    g.status = GateResult::Status::after_last_r_wave;
    g.after_r_s = t - beats_.back().end_s;
    g.nearest_phase = phase_after_r(g.after_r_s);
    return g;
  }
  // The beat whose start is the last R wave at or before t.
  const auto it = std::upper_bound(beats_.begin(), beats_.end(), t,
                                   [](double time, const Beat& b) { return time < b.start_s; });
  const Beat& beat = *(it - 1);
  g.beat = beat.index;
  g.after_r_s = t - beat.start_s;
  g.nearest_phase = phase_after_r(g.after_r_s);
  if (beat.rejected) {
    g.status = GateResult::Status::arrhythmic_beat;
    return g;
  }
  if (g.nearest_phase < 0) {
    g.status = GateResult::Status::beyond_last_phase;
    return g;
  }
  g.phase = g.nearest_phase;
  return g;
}

}  // namespace echo4d::acquisition
