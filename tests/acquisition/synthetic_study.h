// Test helper: writes a raw study (frames, manifest.csv, probe.json) by sampling a known
// Cartesian field into slices exactly as a rotating probe would, independently of the sorter:
// pixel (c, v) of the slice at angle θ shows f(s·cos θ, y, s·sin θ) with s = (c − axis)·sc,
// y = (v − apex_row)·sv, and pixels outside the sector show a garbage value, so a sorter that
// ignored the sector would be caught.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <Eigen/Core>
#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <numbers>
#include <opencv2/imgcodecs.hpp>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "acquisition/probe.h"
#include "tests/scratch_dir.h"

namespace echo4d::acquisition::testing {

namespace fs = std::filesystem;
inline constexpr double kPi = std::numbers::pi;
using echo4d::testing::ScratchDir;

// A small probe: 64 x 48 pixels of 0.5 x 0.6 mm, fan apex at the top row on the axis.
inline ProbeGeometry small_probe(double axis_column = 31.5) {
  ProbeGeometry p;
  p.columns = 64;
  p.rows = 48;
  p.column_spacing_mm = 0.5;
  p.row_spacing_mm = 0.6;
  p.axis_column = axis_column;
  p.apex_row = 0.0;
  p.sector.apex_column = axis_column;
  p.sector.apex_row = 0.0;
  p.sector.half_angle_deg = 70.0;
  p.sector.min_depth_mm = 1.0;
  p.sector.max_depth_mm = 27.0;
  return p;
}

// A smooth field with bounded second derivatives (see the bounds below), different per phase.
struct SmoothField {
  double lx = 6.0, ly = 9.0, lz = 16.0;
  double a0 = 0.5, a1 = 0.3, a2 = 0.1;
  double operator()(const Eigen::Vector3d& p, int phase) const {
    return a0 + a1 * std::sin(p.x() / lx + 0.4 * phase) * std::cos(p.y() / ly) + a2 * p.z() / lz;
  }
  // max |d²f/ds²| along any horizontal line (x, z) = (s cos θ, s sin θ).
  double max_second_along_s() const { return a1 / (lx * lx); }
  // max |d²f/dφ²| on the circle of radius r (at fixed y): f_xx·x'² + f_x·x'' + f_z·z''.
  double max_second_along_phi(double r) const {
    return a1 / (lx * lx) * r * r + a1 / lx * r + a2 / lz * r;
  }
};

struct Frame {
  int angle = 0;
  int phase = 0;
  double angle_deg = 0.0;
  double offset = 0.0;  // added to every data pixel (to tell duplicates apart)
  std::string file;
};

struct StudySpec {
  ProbeGeometry probe = small_probe();
  int angles = 8;
  int phases = 3;
  std::vector<double> angle_deg;  // per angle index; default a·180°/angles
  std::function<double(const Eigen::Vector3d&, int)> field = SmoothField{};
  int bit_depth = 16;
  double outside_value = 1.0;  // shown outside the sector
  bool shuffle = true;
  unsigned seed = 11;
  std::set<std::pair<int, int>> skip;                    // (angle, phase) cells not acquired
  std::vector<std::tuple<int, int, double>> duplicates;  // extra frames (angle, phase, offset)
  std::string extension = ".png";
};

inline double default_angle(const StudySpec& spec, int a) {
  return spec.angle_deg.empty() ? a * 180.0 / spec.angles : spec.angle_deg[a];
}

// The slice at angle θ as 8- or 16-bit grey.
inline cv::Mat render_slice(const StudySpec& spec, double theta_deg, int phase, double offset) {
  const ProbeGeometry& p = spec.probe;
  const double maxv = spec.bit_depth == 16 ? 65535.0 : 255.0;
  cv::Mat img(p.rows, p.columns, spec.bit_depth == 16 ? CV_16U : CV_8U);
  const double th = theta_deg * kPi / 180.0;
  for (int v = 0; v < p.rows; ++v)
    for (int c = 0; c < p.columns; ++c) {
      double value = spec.outside_value;
      if (p.is_data_pixel(c, v)) {
        const double s = (c - p.axis_column) * p.column_spacing_mm;
        const double y = (v - p.apex_row) * p.row_spacing_mm;
        value = spec.field(Eigen::Vector3d(s * std::cos(th), y, s * std::sin(th)), phase) + offset;
      }
      const double q = std::clamp(std::round(value * maxv), 0.0, maxv);
      if (spec.bit_depth == 16)
        img.at<std::uint16_t>(v, c) = static_cast<std::uint16_t>(q);
      else
        img.at<std::uint8_t>(v, c) = static_cast<std::uint8_t>(q);
    }
  return img;
}

// Writes dir/frames/*, dir/manifest.csv (file,angle_deg,phase,note), dir/probe.json.
inline std::vector<Frame> write_study(const fs::path& dir, const StudySpec& spec) {
  fs::create_directories(dir / "frames");
  std::vector<Frame> frames;
  for (int a = 0; a < spec.angles; ++a)
    for (int k = 0; k < spec.phases; ++k)
      if (!spec.skip.count({a, k})) frames.push_back({a, k, default_angle(spec, a), 0.0, ""});
  for (const auto& [a, k, off] : spec.duplicates)
    frames.push_back({a, k, default_angle(spec, a), off, ""});
  for (std::size_t n = 0; n < frames.size(); ++n) {
    Frame& f = frames[n];
    f.file = "frames/f" + std::to_string(n) + "_a" + std::to_string(f.angle) + "_p" +
             std::to_string(f.phase) + spec.extension;
    if (!cv::imwrite((dir / f.file).string(), render_slice(spec, f.angle_deg, f.phase, f.offset)))
      throw std::runtime_error("cannot write " + f.file);
  }
  std::vector<Frame> order = frames;
  if (spec.shuffle) std::shuffle(order.begin(), order.end(), std::mt19937(spec.seed));
  std::ofstream m(dir / "manifest.csv");
  m << "file,angle_deg,phase,note\n";
  for (const Frame& f : order) {
    char angle[64];
    std::snprintf(angle, sizeof angle, "%.17g", f.angle_deg);
    m << f.file << "," << angle << "," << f.phase << ",\"scan " << f.angle << ", beat " << f.phase
      << "\"\n";
  }
  write_probe_json(dir / "probe.json", spec.probe);
  return order;
}

inline std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

inline void spit(const fs::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary) << s;
}

// Every entry of a folder, recursively (to prove that nothing was written).
inline std::set<std::string> listing(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    out.insert(fs::relative(e.path(), dir).string());
  return out;
}

}  // namespace echo4d::acquisition::testing
