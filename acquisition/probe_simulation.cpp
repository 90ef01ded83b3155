#include "acquisition/probe_simulation.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <exception>
#include <numbers>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "render/util/atomic_file.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::acquisition {
namespace {

constexpr double kPi = std::numbers::pi;
// The image of the bundled probe covers this many mm in depth and width whatever its pixel count.
constexpr double kImageExtentMm = 115.2;
// A key value no angle index reaches: keeps the beat-to-beat variability's random numbers apart
// from the speckle's.
constexpr std::uint64_t kBeatStream = 0xFFFFFFFFFFFFFFFFull;

constexpr double kHeartRateVariability = 0.03;
constexpr double kPrematureBeat = 0.6;
constexpr double kCompensatoryPause = 1.35;

std::uint64_t splitmix_finalise(std::uint64_t x) {
  x ^= x >> 30;
  x *= 0xBF58476D1CE4E5B9ull;
  x ^= x >> 27;
  x *= 0x94D049BB133111EBull;
  x ^= x >> 31;
  return x;
}

std::string shortest(double v) {
  char buffer[64];
  const auto result = std::to_chars(buffer, buffer + sizeof buffer, v);
  return std::string(buffer, result.ptr);
}

// Normalised 1D Gaussian weights w[-R..R] (stored from index 0) for σ in pixels; σ below a
// quarter pixel is no blur at all.
std::vector<double> gaussian_weights(double sigma_px) {
  if (sigma_px < 0.25) return {1.0};
  const int radius = static_cast<int>(std::ceil(3.0 * sigma_px));
  std::vector<double> w(static_cast<std::size_t>(2 * radius + 1));
  double sum = 0.0;
  for (int i = -radius; i <= radius; ++i) {
    const double z = i / sigma_px;
    w[static_cast<std::size_t>(i + radius)] = std::exp(-0.5 * z * z);
    sum += w[static_cast<std::size_t>(i + radius)];
  }
  for (double& x : w) x /= sum;
  return w;
}

double sum_of_squares(const std::vector<double>& w) {
  double s = 0.0;
  for (double x : w) s += x * x;
  return s;
}

// Separable convolution with edge replication, written out rather than taken from OpenCV on
// purpose: the committed sample study must be reproduced bit for bit, and OpenCV picks
// CPU-specific SIMD kernels at run time whose rounding may differ between machines. Here every
// output is 0 + w₀·x₀ + w₁·x₁ + ... in tap order (no contraction: -ffp-contract=off), whatever
// the compiler vectorises across pixels.
void blur_separable(std::vector<double>& field, int columns, int rows,
                    const std::vector<double>& along_columns,
                    const std::vector<double>& along_rows) {
  const int rc = static_cast<int>(along_columns.size()) / 2;
  const int rr = static_cast<int>(along_rows.size()) / 2;
  const std::size_t width = static_cast<std::size_t>(columns);
  std::vector<double> padded(width + 2 * static_cast<std::size_t>(rc));
  std::vector<double> tmp(field.size(), 0.0);
  for (int v = 0; v < rows; ++v) {
    const double* row = field.data() + static_cast<std::size_t>(v) * width;
    for (int c = -rc; c < columns + rc; ++c)
      padded[static_cast<std::size_t>(c + rc)] = row[std::clamp(c, 0, columns - 1)];
    double* out = tmp.data() + static_cast<std::size_t>(v) * width;
    for (std::size_t i = 0; i < along_columns.size(); ++i) {
      const double w = along_columns[i];
      const double* in = padded.data() + i;
      for (std::size_t c = 0; c < width; ++c) out[c] += w * in[c];
    }
  }
  std::fill(field.begin(), field.end(), 0.0);
  for (int v = 0; v < rows; ++v) {
    double* out = field.data() + static_cast<std::size_t>(v) * width;
    for (int i = -rr; i <= rr; ++i) {
      const double w = along_rows[static_cast<std::size_t>(i + rr)];
      const double* in =
          tmp.data() + static_cast<std::size_t>(std::clamp(v + i, 0, rows - 1)) * width;
      for (std::size_t c = 0; c < width; ++c) out[c] += w * in[c];
    }
  }
}

// Unit-mean Rayleigh speckle for every pixel: the envelope |Z| of a complex Gaussian field with
// independent N(0,1) parts per pixel, blurred to the speckle cell, divided by its mean σ·√(π/2).
std::vector<double> speckle_field(const ProbeGeometry& probe, const SliceRequest& request,
                                  const ImagingParameters& imaging) {
  const std::size_t n =
      static_cast<std::size_t>(probe.columns) * static_cast<std::size_t>(probe.rows);
  std::vector<double> re(n), im(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint64_t a = static_cast<std::uint64_t>(request.angle_index);
    const std::uint64_t b = static_cast<std::uint64_t>(request.phase_index);
    // Box–Muller: two uniforms give two independent standard normals.
    const double u1 = unit_uniform(counter_hash(request.seed, a, b, i, 0));
    const double u2 = unit_uniform(counter_hash(request.seed, a, b, i, 1));
    const double radius = std::sqrt(-2.0 * std::log(u1));
    re[i] = radius * std::cos(2.0 * kPi * u2);
    im[i] = radius * std::sin(2.0 * kPi * u2);
  }
  const auto w_columns = gaussian_weights(imaging.speckle_lateral_mm / probe.column_spacing_mm);
  const auto w_rows = gaussian_weights(imaging.speckle_axial_mm / probe.row_spacing_mm);
  blur_separable(re, probe.columns, probe.rows, w_columns, w_rows);
  blur_separable(im, probe.columns, probe.rows, w_columns, w_rows);
  // Away from the border each blurred part is N(0, σ²) with σ² = Σw_c²·Σw_r².
  const double sigma = std::sqrt(sum_of_squares(w_columns) * sum_of_squares(w_rows));
  const double rayleigh_mean = sigma * std::sqrt(0.5 * kPi);
  for (std::size_t i = 0; i < n; ++i) re[i] = std::hypot(re[i], im[i]) / rayleigh_mean;
  return re;
}

// R–R interval of beat b (between R wave b and b + 1).
double rr_interval(const AcquisitionOptions& o, int beat) {
  double rr = o.rr_interval_s;
  if (!o.arrhythmia) return rr;
  const double u =
      unit_uniform(counter_hash(o.seed, kBeatStream, static_cast<std::uint64_t>(beat), 0, 0));
  rr *= 1.0 + kHeartRateVariability * (2.0 * u - 1.0);
  const int premature = 2 * (o.angles / 2);
  if (beat == premature) rr *= kPrematureBeat;
  if (beat == premature + 1) rr *= kCompensatoryPause;
  return rr;
}

std::string frame_file(int angle, int phase) {
  char name[64];
  std::snprintf(name, sizeof name, "frames/a%03d_p%02d.png", angle, phase);
  return name;
}

std::string manifest_text(const AcquisitionPlan& plan) {
  std::string text = "file,frame,angle_deg,phase,time_s\n";
  for (const FrameRecord& f : plan.frames)
    text += f.file + ",," + shortest(f.angle_deg) + "," + std::to_string(f.phase_index) + "," +
            shortest(f.time_s) + "\n";
  return text;
}

std::string ekg_text(const AcquisitionPlan& plan) {
  std::string text = "r_peak_s\n";
  for (double t : plan.r_peaks_s) text += shortest(t) + "\n";
  return text;
}

void write_png(const std::filesystem::path& path, const GreyImage& image) {
  const cv::Mat mat(image.rows, image.columns, CV_8UC1,
                    const_cast<std::uint8_t*>(image.pixels.data()));
  // Fixed parameters: the bytes must not depend on OpenCV's defaults.
  const std::vector<int> params{cv::IMWRITE_PNG_COMPRESSION, 6, cv::IMWRITE_PNG_STRATEGY,
                                cv::IMWRITE_PNG_STRATEGY_DEFAULT};
  if (!cv::imwrite(path.string(), mat, params))
    throw InputError(path.string() + ": cannot write PNG frame");
}

}  // namespace

std::uint64_t counter_hash(std::uint64_t seed, std::uint64_t a, std::uint64_t b, std::uint64_t c,
                           std::uint64_t d) {
  constexpr std::uint64_t kGolden = 0x9E3779B97F4A7C15ull;
  std::uint64_t h = splitmix_finalise(seed + kGolden);
  for (std::uint64_t key : {a, b, c, d}) h = splitmix_finalise(h ^ (key + kGolden));
  return h;
}

double unit_uniform(std::uint64_t hash) {
  // The top 53 bits, centred in their cell: never 0 or 1, so log(u) is always finite.
  return (static_cast<double>(hash >> 11) + 0.5) * 0x1.0p-53;
}

void AcquisitionOptions::validate() const {
  const auto fail = [](const std::string& what) { throw InputError("acquisition: " + what); };
  if (image_size < 16 || image_size > 8192)
    fail("image size must be between 16 and 8192 pixels, got " + std::to_string(image_size));
  if (angles < 2 || angles > 3600)
    fail("the number of angles must be between 2 and 3600, got " + std::to_string(angles));
  if (phases < 1 || phases > 1000)
    fail("the number of phases must be between 1 and 1000, got " + std::to_string(phases));
  if (!(std::isfinite(rr_interval_s) && rr_interval_s > 0.0))
    fail("the R-R interval must be positive");
  if (!(std::isfinite(first_r_peak_s) && first_r_peak_s >= 0.0))
    fail("the first R wave time must be finite and >= 0");
  const ImagingParameters& m = imaging;
  if (!(std::isfinite(m.gain) && m.gain > 0.0)) fail("gain must be positive");
  if (!(std::isfinite(m.attenuation_per_mm) && m.attenuation_per_mm >= 0.0))
    fail("attenuation must be >= 0");
  if (!(std::isfinite(m.speckle_axial_mm) && m.speckle_axial_mm >= 0.0 &&
        std::isfinite(m.speckle_lateral_mm) && m.speckle_lateral_mm >= 0.0))
    fail("speckle sizes must be >= 0");
}

ProbeGeometry default_probe_geometry(int image_size) {
  ProbeGeometry probe;
  probe.columns = probe.rows = image_size;
  probe.column_spacing_mm = probe.row_spacing_mm = kImageExtentMm / image_size;
  probe.axis_column = 0.5 * (image_size - 1);
  probe.apex_row = 0.0;
  probe.sector.apex_column = probe.axis_column;
  probe.sector.apex_row = 0.0;
  probe.sector.half_angle_deg = 40.0;
  probe.sector.min_depth_mm = 2.0;
  probe.sector.max_depth_mm = 110.0;
  return probe;
}

AcquisitionPlan plan_acquisition(const AcquisitionOptions& o) {
  o.validate();
  AcquisitionPlan plan;
  plan.interval_s = o.rr_interval_s / o.phases;
  const int beats = 2 * o.angles;  // one recorded and one rotation beat per angle
  plan.r_peaks_s.reserve(static_cast<std::size_t>(beats) + 1);
  plan.r_peaks_s.push_back(o.first_r_peak_s);
  for (int b = 0; b < beats; ++b)
    plan.r_peaks_s.push_back(plan.r_peaks_s.back() + rr_interval(o, b));

  plan.frames.reserve(static_cast<std::size_t>(o.angles) * static_cast<std::size_t>(o.phases));
  for (int a = 0; a < o.angles; ++a) {
    const int recorded_beat = 2 * a;
    for (int k = 0; k < o.phases; ++k) {
      FrameRecord f;
      f.angle_index = a;
      f.phase_index = k;
      f.angle_deg = a * 180.0 / o.angles;
      f.time_s = plan.r_peaks_s[recorded_beat] + k * plan.interval_s;
      // A short beat ends before the late phases: those frames fall into the next beat(s).
      int beat = recorded_beat;
      while (beat + 1 < beats && f.time_s >= plan.r_peaks_s[beat + 1]) ++beat;
      const double rr = plan.r_peaks_s[beat + 1] - plan.r_peaks_s[beat];
      if (beat == recorded_beat) {
        // k·interval/RR written so a regular beat gives exactly k/phases.
        f.heart_phase =
            static_cast<double>(k) / o.phases * (o.rr_interval_s / rr_interval(o, beat));
      } else {
        f.heart_phase = (f.time_s - plan.r_peaks_s[beat]) / rr;
      }
      f.file = frame_file(a, k);
      plan.frames.push_back(f);
    }
  }
  return plan;
}

GreyImage simulate_slice(const Phantom& phantom, const ProbeGeometry& probe,
                         const std::vector<std::uint8_t>& data_mask, const SliceRequest& request,
                         const ImagingParameters& imaging) {
  ECHO4D_CHECK(data_mask.size() ==
               static_cast<std::size_t>(probe.columns) * static_cast<std::size_t>(probe.rows));
  GreyImage image{probe.columns, probe.rows, std::vector<std::uint8_t>(data_mask.size(), 0)};
  const std::vector<double> speckle = speckle_field(probe, request, imaging);
  const PhaseState state = phantom.state(request.heart_phase);
  const double cos_t = std::cos(request.angle_rad);
  const double sin_t = std::sin(request.angle_rad);
  for (int v = 0; v < probe.rows; ++v)
    for (int c = 0; c < probe.columns; ++c) {
      const std::size_t i = static_cast<std::size_t>(v) * static_cast<std::size_t>(probe.columns) +
                            static_cast<std::size_t>(c);
      if (!data_mask[i]) continue;
      const PlanePoint q = probe.plane_point(c, v);
      const Eigen::Vector3d point(q.s_mm * cos_t, q.y_mm, q.s_mm * sin_t);
      const double depth = std::hypot((c - probe.sector.apex_column) * probe.column_spacing_mm,
                                      (v - probe.sector.apex_row) * probe.row_spacing_mm);
      const double value = imaging.gain * phantom.echo_mean(point, state) * speckle[i] *
                           std::exp(-imaging.attenuation_per_mm * depth);
      image.pixels[i] = static_cast<std::uint8_t>(std::min(255.0, std::round(value)));
    }
  return image;
}

void write_phantom_study(const std::filesystem::path& out, const Phantom& phantom,
                         const AcquisitionOptions& options) {
  const AcquisitionPlan plan = plan_acquisition(options);
  ProbeGeometry probe = default_probe_geometry(options.image_size);
  probe.acquisition = AcquisitionInfo{options.phases, options.angles, plan.interval_s};
  const std::vector<std::uint8_t> mask = probe.data_mask();

  write_directory_atomically(out, [&](const std::filesystem::path& tmp) {
    std::filesystem::create_directories(tmp / "frames");
    Progress progress("phantom", plan.frames.size());
    std::exception_ptr first_error;
    const long frame_count = static_cast<long>(plan.frames.size());
    // Each frame is independent and seeded by its own indices, so the schedule cannot change
    // a single byte; each thread holds only the frame it is making.
#pragma omp parallel for schedule(dynamic, 1)
    for (long i = 0; i < frame_count; ++i) {
      try {
        const FrameRecord& f = plan.frames[static_cast<std::size_t>(i)];
        const SliceRequest request{f.angle_index * kPi / options.angles, f.heart_phase,
                                   options.seed, f.angle_index, f.phase_index};
        write_png(tmp / f.file, simulate_slice(phantom, probe, mask, request, options.imaging));
        progress.advance();
      } catch (...) {
#pragma omp critical(echo4d_phantom_error)
        if (!first_error) first_error = std::current_exception();
      }
    }
    if (first_error) std::rethrow_exception(first_error);
    progress.finish();
    write_text_atomically(tmp / "manifest.csv", manifest_text(plan));
    write_text_atomically(tmp / "ekg.csv", ekg_text(plan));
    write_probe_json(tmp / "probe.json", probe);
  });
}

}  // namespace echo4d::acquisition
