#include "app/workstation/core/ekg_strip.h"

#include <algorithm>
#include <cmath>

#include "acquisition/study.h"

namespace echo4d::workstation {

double EkgStrip::start() const {
  return gated ? r_peaks_s.front() : 0.0;
}
double EkgStrip::end() const {
  return gated ? r_peaks_s.back() : 1.0;
}

int EkgStrip::phase_at(double t) const {
  if (!gated) {
    const double x = t * phases;
    const int k = static_cast<int>(std::lround(x - phases * std::floor(t)));
    return ((k % phases) + phases) % phases;
  }
  // The beat holding t: the last R wave at or before it.
  const auto after = std::upper_bound(r_peaks_s.begin(), r_peaks_s.end(), t);
  if (after == r_peaks_s.begin() || after == r_peaks_s.end()) return -1;
  const std::size_t beat = static_cast<std::size_t>(after - r_peaks_s.begin()) - 1;
  if (beat_rejected[beat]) return -1;
  const long k = std::lround((t - r_peaks_s[beat]) / interval_s);
  return k >= 0 && k < phases ? static_cast<int>(k) : -1;
}

std::vector<std::pair<double, double>> EkgStrip::windows(int phase) const {
  std::vector<std::pair<double, double>> out;
  if (!gated) {
    out.emplace_back((phase - 0.5) / phases, (phase + 0.5) / phases);
    return out;
  }
  for (std::size_t b = 0; b + 1 < r_peaks_s.size(); ++b) {
    if (beat_rejected[b]) continue;
    const double centre = r_peaks_s[b] + phase * interval_s;
    const double lo = std::max(r_peaks_s[b], centre - 0.5 * interval_s);
    const double hi = std::min(r_peaks_s[b + 1], centre + 0.5 * interval_s);
    if (lo < hi) out.emplace_back(lo, hi);
  }
  return out;
}

EkgStrip ekg_strip(const acquisition::StudyRecord& record, int phase_count) {
  EkgStrip strip;
  strip.phases = std::max(phase_count, 1);
  const auto& peaks = record.gating.r_peaks_s;
  if (record.gating.source != "ekg" || peaks.size() < 2 || !record.gating.interval_s ||
      !(*record.gating.interval_s > 0))
    return strip;  // manifest gating, or a study sorted before the trace was kept
  strip.gated = true;
  strip.interval_s = *record.gating.interval_s;
  strip.r_peaks_s = peaks;
  strip.beat_rejected.assign(peaks.size() - 1, false);
  // The QC report names rejected beats by index (beat b starts at R wave b).
  for (const acquisition::RejectedBeat& b : record.qc.rejected_beats)
    if (b.index >= 0 && static_cast<std::size_t>(b.index) < strip.beat_rejected.size())
      strip.beat_rejected[static_cast<std::size_t>(b.index)] = true;
  return strip;
}

}  // namespace echo4d::workstation
