// A simulated rotating-probe acquisition of the analytic phantom (method notes §7): what a scanner
// and frame grabber deliver, so the whole pipeline runs without a scanner.
//
// Each slice is the scan plane at rotation angle θ through the probe axis, scan-converted into an
// 8-bit image: a data pixel (inside the fan) at plane point (s, y) shows the phantom at the
// Cartesian point (s·cos θ, y, s·sin θ) as
//     gain · echo_mean · speckle · exp(−attenuation·d)      (d = distance from the fan apex)
// rounded and clamped to [0, 255]; pixels outside the fan are exactly 0. Speckle is the unit-mean
// Rayleigh envelope of a complex Gaussian field blurred to the speckle cell size. Every random
// number is a counter-based hash of (seed, angle index, phase index, pixel, stream): frames can be
// made in any order, on any number of threads, and are always identical.
//
// Timing: angle a is recorded over heart beat 2a (every other beat is used to rotate the
// transducer), phase k at R_2a + k·interval_s with interval_s = R–R / phases. The heart's phase
// fraction of a frame is its time after the preceding R wave over that beat's R–R interval.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include "acquisition/phantom.h"
#include "acquisition/probe.h"

namespace echo4d::acquisition {

// How the echoes become grey levels.
struct ImagingParameters {
  double gain = 255.0;                // grey level of echo 1 at depth 0 with speckle 1
  double attenuation_per_mm = 0.004;  // residual after time-gain compensation
  double speckle_axial_mm = 0.35;     // σ of the speckle cell along the beam (rows)
  double speckle_lateral_mm = 0.7;    // σ across the beam (columns)
};

struct AcquisitionOptions {
  int image_size = 512;  // square slices, pixels per side
  int angles = 62;       // rotation angles, uniform over 180°
  int phases = 15;       // EKG phases per beat
  std::uint64_t seed = 1;
  // Off: every R–R interval is exactly rr_interval_s. On: ±3% beat-to-beat variability and one
  // premature beat (0.6 R–R, on the beat recording angle angles/2) followed by a compensatory
  // pause (1.35 R–R), so EKG gating and beat rejection have something to do.
  bool arrhythmia = false;
  double rr_interval_s = 0.8;
  double first_r_peak_s = 0.5;  // the recording starts before the first R wave
  ImagingParameters imaging;

  // Throws InputError naming the option if it is out of range.
  void validate() const;
};

// The probe of the bundled studies for square slices of `image_size` pixels: the image covers
// 115.2 mm in depth and width (0.9 mm pixels at 128), axis in the middle between two columns
// ((size − 1)/2), fan apex at the top row on the axis, half angle 40°, depth 2–110 mm.
ProbeGeometry default_probe_geometry(int image_size);

// One frame of the acquisition.
struct FrameRecord {
  int angle_index = 0;
  int phase_index = 0;
  double angle_deg = 0.0;    // θ = angle_index · 180° / angles
  double time_s = 0.0;       // since the start of the recording
  double heart_phase = 0.0;  // the phantom's phase fraction at time_s
  std::string file;          // relative to the study folder: frames/a{angle:03d}_p{phase:02d}.png
};

struct AcquisitionPlan {
  std::vector<double> r_peaks_s;    // every R wave, increasing (beats 0..2·angles)
  std::vector<FrameRecord> frames;  // in acquisition order: all phases of angle 0, then angle 1...
  double interval_s = 0.0;
};

AcquisitionPlan plan_acquisition(const AcquisitionOptions& options);

struct GreyImage {
  int columns = 0, rows = 0;
  std::vector<std::uint8_t> pixels;  // row-major
  std::uint8_t at(int column, int row) const {
    return pixels[static_cast<std::size_t>(row) * static_cast<std::size_t>(columns) +
                  static_cast<std::size_t>(column)];
  }
};

// Everything one slice depends on.
struct SliceRequest {
  double angle_rad = 0.0;
  double heart_phase = 0.0;
  std::uint64_t seed = 1;
  int angle_index = 0;  // with phase_index and seed, selects the speckle
  int phase_index = 0;
};

// One scan-converted slice. `data_mask` is probe.data_mask() (passed in so it is computed once).
GreyImage simulate_slice(const Phantom& phantom, const ProbeGeometry& probe,
                         const std::vector<std::uint8_t>& data_mask, const SliceRequest& request,
                         const ImagingParameters& imaging = {});

// Writes the raw study folder atomically (built under a temporary name, then renamed; an existing
// folder at `out` is replaced only once the new one is complete): frames/*.png, manifest.csv
// (file,frame,angle_deg,phase,time_s in acquisition order), ekg.csv (r_peak_s) and probe.json.
// Frames are made in parallel (OpenMP) and streamed to disk one at a time per thread.
void write_phantom_study(const std::filesystem::path& out, const Phantom& phantom,
                         const AcquisitionOptions& options);

// The 64-bit counter-based hash behind the speckle and the heart-rate variability (SplitMix64's
// finaliser applied along the key), and a uniform number in (0, 1) from it.
std::uint64_t counter_hash(std::uint64_t seed, std::uint64_t a, std::uint64_t b, std::uint64_t c,
                           std::uint64_t d);
double unit_uniform(std::uint64_t hash);

}  // namespace echo4d::acquisition
