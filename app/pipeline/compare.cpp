#include "app/pipeline/compare.h"

#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <sstream>

#include "recon/rect_aeb.h"
#include "recon/rect_hierarchy.h"
#include "recon/rect_raycast.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::app {
namespace fs = std::filesystem;

const std::vector<std::string>& known_methods() {
  static const std::vector<std::string> names = {"resample-cp", "resample-aeb", "resample-pc"};
  return names;
}

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
}

// A side view perpendicular to the probe axis, apex (depth 0) at the top as on the scanner's
// screen, a 30° perspective that holds the whole sampled cylinder.
render::Camera default_heart_camera(const Eigen::AlignedBox3d& box, double aspect) {
  const Eigen::Vector3d centre = box.center();
  const double radius = 0.5 * box.diagonal().norm();
  const double fov = 30.0;
  const double half = fov * std::numbers::pi / 360.0;
  const double fit = std::min(std::tan(half), std::tan(half) * aspect);
  const double distance = radius / std::sin(std::atan(fit));
  return render::Camera::perspective(centre + Eigen::Vector3d(0, 0, distance), centre,
                                     Eigen::Vector3d(0, -1, 0), fov);
}

void measure_errors(MethodOutcome& m, const render::Image& reference, double grey) {
  const auto& est = m.image.layer("estimate");
  const auto& ref = reference.layer("estimate");
  const auto& lo = reference.layer("lower");
  const auto& hi = reference.layer("upper");
  std::vector<double> errors(est.size());
  double sum = 0, bound = 0;
  for (std::size_t n = 0; n < est.size(); ++n) {
    errors[n] = std::fabs(static_cast<double>(est[n]) - ref[n]) / grey;
    sum += errors[n];
    bound = std::max({bound, std::fabs(static_cast<double>(est[n]) - lo[n]) / grey,
                      std::fabs(static_cast<double>(est[n]) - hi[n]) / grey});
  }
  m.max_error = *std::max_element(errors.begin(), errors.end());
  m.mean_error = sum / static_cast<double>(errors.size());
  const std::size_t k = std::min(errors.size() - 1, static_cast<std::size_t>(
                                                        0.99 * static_cast<double>(errors.size())));
  std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(k), errors.end());
  m.p99_error = errors[k];
  m.max_error_bound = bound;
}

}  // namespace

PhaseOutcome compare_phase(const grid::CylindricalVolume& echo, int phase,
                           const CompareOptions& options) {
  for (const std::string& m : options.methods)
    if (std::find(known_methods().begin(), known_methods().end(), m) == known_methods().end())
      throw InputError("unknown method '" + m + "'");
  PhaseOutcome out;
  out.phase = phase;
  out.reference = "resample-cp";

  auto start = Clock::now();
  const grid::CylindricalVolume mapped = recon::map_echo(echo, options.mapping);
  out.mapping_seconds = seconds_since(start);
  start = Clock::now();
  const grid::RectVolume rect = recon::resample_to_rectilinear(mapped, options.resample);
  out.resample_seconds = seconds_since(start);
  out.rect_samples = rect.sample_count();
  const std::size_t rect_bytes = rect.sample_count() * 2 * sizeof(double);

  const double aspect = static_cast<double>(options.width) / options.height;
  const render::Camera camera = options.camera.empty()
                                    ? default_heart_camera(rect.bounds(), aspect)
                                    : render::Camera::parse(options.camera, rect.bounds(), aspect);
  out.camera = camera.to_string();

  // The certified reference always runs: every other method is measured against it.
  MethodOutcome reference;
  reference.method = "resample-cp";
  reference.certified = true;
  reference.memory_bytes = rect_bytes;
  start = Clock::now();
  recon::CpOptions cp;
  cp.tolerance = recon::relative_tolerance(rect, camera, options.width, options.height,
                                           options.rel_tol, cp.rule);
  if (!(cp.tolerance > 0)) cp.tolerance = 1e-9;  // an empty image: any tolerance certifies it
  recon::RenderStats stats;
  reference.image = recon::render_cp(rect, camera, options.width, options.height, cp, &stats);
  reference.seconds = seconds_since(start);
  reference.unmet_pixels = stats.unmet_pixels;
  const double brightest = render::brightest(reference.image, "estimate");
  out.grey_level = brightest > 0 ? brightest / 255.0 : 1.0;
  reference.certified_width = stats.widest_error / out.grey_level;

  for (const std::string& name : options.methods) {
    if (name == "resample-cp") continue;  // added below, in its place
    MethodOutcome m;
    m.method = name;
    if (name == "resample-aeb") {
      // Adaptive error bracketing to the same absolute tolerance as the reference; the
      // hierarchy build is part of its time (it is built once per volume).
      m.certified = true;
      start = Clock::now();
      const recon::RectHierarchy hierarchy(rect);
      recon::AebOptions aeb;
      aeb.tolerance = cp.tolerance;
      recon::BracketStats bstats;
      m.image = recon::render_aeb(hierarchy, camera, options.width, options.height, aeb, &bstats);
      m.seconds = seconds_since(start);
      m.memory_bytes = rect_bytes + hierarchy.memory_bytes();
      m.unmet_pixels = bstats.unmet_pixels;
      m.certified_width = bstats.widest_error / out.grey_level;
    } else if (name == "resample-pc") {
      m.memory_bytes = rect_bytes;
      start = Clock::now();
      m.image = recon::render_pc(rect, camera, options.width, options.height,
                                 recon::PcOptions{options.pc_step * rect.spacing().minCoeff()});
      m.seconds = seconds_since(start);
    }
    measure_errors(m, reference.image, out.grey_level);
    out.methods.push_back(std::move(m));
  }
  measure_errors(reference, reference.image, out.grey_level);
  out.methods.insert(out.methods.begin(), std::move(reference));
  return out;
}

void write_phase_images(const fs::path& dir, const PhaseOutcome& outcome) {
  char name[32];
  std::snprintf(name, sizeof name, "phase_%02d", outcome.phase);
  const fs::path phase_dir = dir / name;
  fs::create_directories(phase_dir);
  for (const MethodOutcome& m : outcome.methods) {
    render::write_exr(phase_dir / (m.method + ".exr"), m.image);
    render::write_png(phase_dir / (m.method + ".png"), m.image, "estimate",
                      outcome.grey_level * 255.0);
  }
}

void write_comparison_montage(const fs::path& path, const std::vector<PhaseOutcome>& phases) {
  ECHO4D_CHECK(!phases.empty());
  std::vector<render::Image> differences;  // kept alive for the tiles
  differences.reserve(phases.size() * phases.front().methods.size());
  std::vector<render::MontageTile> tiles;
  int columns = 0;
  for (const PhaseOutcome& p : phases) {
    const render::Image& ref = p.methods.front().image;
    int row = 0;
    for (const MethodOutcome& m : p.methods) {
      char sub[96];
      std::snprintf(sub, sizeof sub, "%.2fs max %.1f grey", m.seconds, m.max_error);
      tiles.push_back({&m.image, "estimate", p.grey_level * 255.0,
                       "phase " + std::to_string(p.phase) + " " + m.method, sub});
      ++row;
    }
    for (std::size_t n = 1; n < p.methods.size(); ++n) {
      differences.push_back(render::absolute_difference(p.methods[n].image, "estimate", ref,
                                                        "estimate"));
      // Each difference is stretched so its largest value is white, and says what white is.
      const double white_grey = std::max(p.methods[n].max_error, 1.0 / 255.0);
      char sub[96];
      std::snprintf(sub, sizeof sub, "white = %.2f grey levels", white_grey);
      tiles.push_back({&differences.back(), "difference", white_grey * p.grey_level,
                       "|" + p.methods[n].method + " - ref|", sub});
      ++row;
    }
    columns = std::max(columns, row);
  }
  write_montage(path, tiles, columns, "reference: " + phases.front().reference + " (certified)");
}

void write_report(const fs::path& dir, const std::vector<PhaseOutcome>& phases,
                  const CompareOptions& options) {
  QJsonArray rows;
  std::ostringstream csv;
  csv << "phase,method,certified,seconds,memory_bytes,max_error_grey,mean_error_grey,"
         "p99_error_grey,max_error_bound_grey,certified_width_grey,unmet_pixels\n";
  for (const PhaseOutcome& p : phases) {
    QJsonArray methods;
    for (const MethodOutcome& m : p.methods) {
      QJsonObject o;
      o["method"] = QString::fromStdString(m.method);
      o["certified"] = m.certified;
      o["seconds"] = m.seconds;
      o["memory_bytes"] = static_cast<double>(m.memory_bytes);
      o["max_error_grey"] = m.max_error;
      o["mean_error_grey"] = m.mean_error;
      o["p99_error_grey"] = m.p99_error;
      o["max_error_bound_grey"] = m.max_error_bound;
      if (m.certified) {
        o["certified_width_grey"] = m.certified_width;
        o["unmet_pixels"] = static_cast<double>(m.unmet_pixels);
      }
      methods.append(o);
      char line[512];
      std::snprintf(line, sizeof line, "%d,%s,%d,%.6g,%zu,%.6g,%.6g,%.6g,%.6g,%.6g,%ld\n", p.phase,
                    m.method.c_str(), m.certified ? 1 : 0, m.seconds, m.memory_bytes, m.max_error,
                    m.mean_error, m.p99_error, m.max_error_bound,
                    m.certified ? m.certified_width : 0.0, m.unmet_pixels);
      csv << line;
    }
    QJsonObject phase;
    phase["phase"] = p.phase;
    phase["camera"] = QString::fromStdString(p.camera);
    phase["reference"] = QString::fromStdString(p.reference);
    phase["grey_level"] = p.grey_level;
    phase["mapping_seconds"] = p.mapping_seconds;
    phase["resample_seconds"] = p.resample_seconds;
    phase["rect_samples"] = static_cast<double>(p.rect_samples);
    phase["methods"] = methods;
    rows.append(phase);
  }
  QJsonObject root;
  root["format"] = "echo4d-comparison-report";
  root["version"] = 1;
  root["image_size"] = QJsonArray{options.width, options.height};
  root["reference_rel_tol"] = options.rel_tol;
  root["pc_step_fraction"] = options.pc_step;
  root["mapping"] = QString::fromStdString(options.mapping.to_string());
  root["error_unit"] =
      "grey levels: 1 = the reference's brightest pixel / 255; max_error_bound_grey bounds "
      "|estimate - exact| using the reference's certified interval";
  root["phases"] = rows;
  write_text_atomically(dir / "report.json",
                        QJsonDocument(root).toJson(QJsonDocument::Indented).toStdString());
  write_text_atomically(dir / "report.csv", csv.str());
}

}  // namespace echo4d::app
