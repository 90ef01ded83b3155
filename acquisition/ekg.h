// EKG gating: which cardiac phase a frame time belongs to (docs/formats.md, ekg.csv).
//
// A beat runs from one R wave to the next. A frame at time t in beat b belongs to phase
// k = round((t − R_b) / D) when 0 <= k < P (D: the gating interval, P: the phase count), i.e. when
// its time after the R wave is within ±D/2 of k·D. The method assumes a cyclic heart, so beats
// whose R–R interval differs from the median by more than the arrhythmia tolerance are rejected
// with all their frames; so are frames before the first or after the last R wave, whose beat
// length is unknown.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace echo4d::acquisition {

struct EkgTrace {
  std::filesystem::path path;
  std::vector<double> r_peaks_s;  // strictly increasing
};

// Reads ekg.csv (header `r_peak_s`, one time per line). Throws InputError naming the file and
// line for a missing column, a non-number, or times that do not increase; needs >= 2 R waves.
EkgTrace read_ekg_csv(const std::filesystem::path& path);

struct GatingOptions {
  int phases = 0;
  double interval_s = 0.0;
  double arrhythmia_tolerance = 0.2;  // fraction of the median R–R interval
  // Throws InputError for phases < 1, a non-positive interval or a tolerance outside [0, 1).
  void validate() const;
};

struct Beat {
  int index = 0;  // 0-based: the beat starting at R wave `index`
  double start_s = 0.0, end_s = 0.0;
  bool rejected = false;
  double rr_s() const { return end_s - start_s; }
};

struct GateResult {
  enum class Status {
    accepted,
    before_first_r_wave,
    after_last_r_wave,
    arrhythmic_beat,
    beyond_last_phase
  };
  Status status = Status::accepted;
  int phase = -1;              // when accepted
  // The phase the time after its R wave gives, whether or not the frame was accepted (-1
  // before the first R wave or beyond the last phase): which (angle, phase) cell a rejected
  // frame would have filled, so a gap there can say why it has no frame.
  int nearest_phase = -1;
  int beat = -1;               // the beat the time falls in (-1 outside every beat)
  double after_r_s = 0.0;      // time after the preceding R wave
  std::string reason() const;  // why not accepted, for the QC report ("" when accepted)
};

class EkgGate {
 public:
  EkgGate(const EkgTrace& trace, const GatingOptions& options);

  GateResult gate(double time_s) const;

  const std::vector<Beat>& beats() const { return beats_; }
  double median_rr_s() const { return median_rr_s_; }
  const GatingOptions& options() const { return options_; }

 private:
  GatingOptions options_;
  std::vector<Beat> beats_;
  double median_rr_s_ = 0.0;
};

}  // namespace echo4d::acquisition
