// Where in the beat a phase lies (issue 16): what the EKG strip under the timeline shows, from
// the study's gating. An EKG-gated study (study.json gating.r_peaks_s) has its recording's R
// waves, each beat b from R_b to R_{b+1}, some rejected as arrhythmic; phase k is the frames
// taken k·D ± D/2 after an R wave (acquisition/ekg.h), so it has one window in every accepted
// beat. A manifest-gated study has no trace: one cycle of P phases, k at k/P of it.
#pragma once

#include <utility>
#include <vector>

namespace echo4d::acquisition {
struct StudyRecord;
}

namespace echo4d::workstation {

struct EkgStrip {
  bool gated = false;
  int phases = 1;
  double interval_s = 0;  // D (gated)
  // Gated: the R waves, and per beat whether it was rejected (size r_peaks − 1).
  std::vector<double> r_peaks_s;
  std::vector<bool> beat_rejected;

  // The time span drawn: the recording's first to last R wave (gated), else one cycle [0, 1).
  double start() const;
  double end() const;
  // The phase the strip shows at time t: gated, round((t − R_b)/D) in the accepted beat holding
  // t when it is in [0, P) (a time in a rejected beat, outside every beat or past the last
  // phase's window: -1); manifest, the phase whose tick is nearest (k/P, cyclic).
  int phase_at(double t) const;
  // Gated: the windows [R_b + k·D − D/2, R_b + k·D + D/2] of phase k in every accepted beat
  // (clipped to the beat); manifest: the one interval [(k − ½)/P, (k + ½)/P] (cyclic: it may
  // start below 0).
  std::vector<std::pair<double, double>> windows(int phase) const;
};

// The strip of a study's record with `phase_count` phases.
EkgStrip ekg_strip(const acquisition::StudyRecord& record, int phase_count);

}  // namespace echo4d::workstation
