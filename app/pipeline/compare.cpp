#include "app/pipeline/compare.h"

#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <limits>
#include <map>
#include <numbers>
#include <sstream>

#include "acquisition/study.h"
#include "recon/cylindrical/cyl_field.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/methods/registry.h"
#include "render/image_driver.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::app {
namespace fs = std::filesystem;

ComparisonMethod parse_comparison_method(const std::string& text) {
  const methods::MethodRegistry& registry = methods::MethodRegistry::builtin();
  const std::string family = text.substr(0, text.find(':'));
  const methods::Method* found = registry.find(family == "resample" ? "resample-cp" : family);
  if (!found || found->info().grid != methods::GridKind::cylindrical)
    throw InputError("method '" + text + "': unknown method '" + family +
                     "' (known: " + methods::join_names(comparison_method_names()) + ")");
  auto [method, spec] = registry.parse(text);
  return {method, spec};
}

std::vector<std::string> comparison_method_names() {
  const methods::MethodRegistry& registry = methods::MethodRegistry::builtin();
  std::vector<std::string> names =
      registry.names(methods::GridKind::cylindrical, methods::Mode::composite);
  for (const std::string& m : registry.names(methods::GridKind::cylindrical, methods::Mode::mip))
    names.push_back(m);
  return names;
}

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

const std::vector<std::string>& cut_away_names() {
  static const std::vector<std::string> names = {"none", "open-apex"};
  return names;
}

std::optional<render::ClipPlane> cut_away_plane(const std::string& name,
                                                const render::Camera& camera) {
  if (name == "none") return std::nullopt;
  if (name == "open-apex") {
    // The probe axis is the y axis of the cylindrical frame (x = r cos φ, z = r sin φ).
    const Eigen::Vector3d on_axis(0, camera.at().y(), 0);
    return render::view_plane(camera, camera.forward().dot(on_axis - camera.eye()));
  }
  throw InputError("unknown cut-away '" + name + "' (known: none, open-apex)");
}

render::Camera comparison_camera(const std::string& spec, const Eigen::AlignedBox3d& box,
                                 double aspect) {
  return spec.empty() ? default_heart_camera(box, aspect)
                      : render::Camera::parse(spec, box, aspect);
}

grid::CylindricalVolume map_for_view(const grid::CylindricalVolume& echo, bool mip,
                                     const recon::EchoMapping& mapping,
                                     const render::Camera& camera,
                                     const render::RenderControl& control) {
  return mip ? recon::mip_volume(echo, mapping, control)
             : recon::map_echo(echo, mapping.for_view(camera), control);
}

bool mapping_depends_on_view(bool mip, const recon::EchoMapping& mapping) {
  // map_echo reads the view only for the specular term, and for_view turns only viewer lights.
  return !mip && (mapping.light_frame == recon::LightFrame::viewer || mapping.specular > 0);
}

double anchored_view_tolerance(const methods::Method& method, const methods::Prepared& prepared,
                               const methods::RenderRequest& request, double rel_tol) {
  const double tolerance = method.anchor_tolerance(prepared, request, rel_tol);
  if (tolerance > 0) return tolerance;
  // rel_tol × the brightest pixel underflowed (--rel-tol 5e-324): the tightest tolerance there
  // is, never the empty image's loose one; the pixels are then honestly unmet.
  if (method.anchor_tolerance(prepared, request, 1.0) > 0)
    return std::numeric_limits<double>::denorm_min();
  return 1e-9;  // an empty image: anything certifies it
}

namespace {

using Clock = std::chrono::steady_clock;

double seconds_since(Clock::time_point start) {
  return std::chrono::duration<double>(Clock::now() - start).count();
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
  const std::size_t k = std::min(
      errors.size() - 1, static_cast<std::size_t>(0.99 * static_cast<double>(errors.size())));
  std::nth_element(errors.begin(), errors.begin() + static_cast<std::ptrdiff_t>(k), errors.end());
  m.p99_error = errors[k];
  m.max_error_bound = bound;
}

// The absolute tolerance for a relative request on the cylindrical reference: δ = relative ·
// (a certified lower bound of the brightest pixel). A cylpc pass picks candidate pixels, cylcp at
// a coarse tolerance certifies a lower bound for each, the largest is used; δ is therefore never
// looser than asked (the true brightest pixel is at least that bright).
}  // namespace

namespace {

// Renders one method of the comparison at `tolerance` (certified methods), timed as the
// comparison always reported it: `seconds` is the method's own preparation (hierarchy,
// occupancy: once per volume) plus its render; resampling is `setup_seconds`.
MethodOutcome render_method(const ComparisonMethod& m, const methods::Prepared& prepared,
                            const methods::RenderRequest& request) {
  const methods::MethodInfo& info = m.method->info();
  MethodOutcome out;
  out.method = m.spec.text;
  out.file_stem = m.spec.file_stem();
  out.certified = info.certified;
  out.certified_for = info.certified_for;
  methods::MethodImage image = m.method->render(prepared, request);
  out.image = std::move(image.image);
  out.seconds = prepared.seconds + image.seconds;
  out.setup_seconds = prepared.setup_seconds;
  out.memory_bytes = prepared.memory_bytes;
  if (info.certified) {
    out.unmet_pixels = image.stats.unmet_pixels;
    out.certified_width = image.stats.widest_error;
  }
  return out;
}

}  // namespace

PhaseOutcome compare_phase(const grid::CylindricalVolume& echo, int phase,
                           const CompareOptions& options, const render::RenderControl& control) {
  const bool mip = options.mode == "mip";
  if (!mip && options.mode != "composite")
    throw InputError("unknown mode '" + options.mode + "' (composite or mip)");
  const ComparisonMethod reference = parse_comparison_method(options.reference);
  const std::string& ref_name = reference.method->info().name;
  if (mip ? ref_name != "cylmip"
          : ref_name != "cylcp" && ref_name != "cylaeb" && ref_name != "resample-cp")
    throw InputError(std::string("the reference must be certified: ") +
                     (mip ? "cylmip" : "cylaeb, cylcp or resample-cp") + ", not '" +
                     options.reference + "'");
  // The reference first, then the other methods in the order asked (the reference's own spec
  // is not rendered twice).
  std::vector<ComparisonMethod> methods = {reference};
  for (const std::string& m : options.methods)
    if (m != options.reference) methods.push_back(parse_comparison_method(m));
  for (const ComparisonMethod& m : methods)
    if (m.mip() != mip)
      throw InputError("method '" + m.spec.text + "' does not belong to the " + options.mode +
                       " mode (mip: cylmip, cylmip-steps; composite: the others)");

  PhaseOutcome out;
  out.phase = phase;
  out.reference = options.reference;

  // One camera for every method, framed on the sampled cylinder.
  const double aspect = static_cast<double>(options.width) / options.height;
  const Eigen::AlignedBox3d box = recon::cylindrical_bounds(echo.grid());
  const render::Camera camera = comparison_camera(options.camera, box, aspect);
  out.camera = camera.to_string();

  // Shading for this view (viewer-fixed lights turn with the camera; the specular half vector
  // follows the view either way).
  auto start = Clock::now();
  const grid::CylindricalVolume mapped = map_for_view(echo, mip, options.mapping, camera);
  out.mapping_seconds = seconds_since(start);
  control.check();

  const methods::Scene scene(mapped);
  methods::MethodDefaults defaults;
  defaults.step_fraction = options.pc_step;
  defaults.resample_spacing_mm = options.resample.spacing_mm;
  for (const ComparisonMethod& m : methods)
    if (m.method->info().family == "resampling") {
      const methods::Scene::Resampled r =
          scene.resampled(m.spec.knob("spacing", defaults.resample_spacing_mm));
      out.resample_seconds = r.seconds;
      out.rect_samples = r.volume->sample_count();
      out.samples_per_cell = recon::samples_per_cell_histogram(mapped.grid(), *r.volume, 16);
      break;
    }

  methods::RenderRequest request(camera, options.width, options.height);
  request.control = control;
  request.clip = options.clip;
  if (const auto plane = cut_away_plane(options.cut_away, camera)) request.clip.plane = plane;
  out.clip = request.clip;
  // One absolute tolerance for every certified method: the relative request anchored on a
  // certified lower bound of the reference's brightest pixel (the reference's own rule:
  // recon::cylcp_relative_tolerance, cylmip_relative_tolerance or relative_tolerance on the
  // resampled grid).
  const double rel_tol = reference.spec.knob("rel-tol", options.rel_tol);
  std::unique_ptr<methods::Prepared> prepared =
      reference.method->prepare(scene, reference.spec, defaults);
  out.tolerance = anchored_view_tolerance(*reference.method, *prepared, request, rel_tol);

  for (const ComparisonMethod& m : methods) {
    // Each method's data is prepared just before its render and dropped after it (the
    // reference's was prepared for the anchoring).
    if (!prepared) prepared = m.method->prepare(scene, m.spec, defaults);
    // A certified method's own rel-tol scales the shared absolute tolerance (same anchor).
    // (The ratio first: out.tolerance × rel_tol could underflow to 0 for a tiny --rel-tol.)
    request.tolerance = out.tolerance * (m.spec.knob("rel-tol", rel_tol) / rel_tol);
    out.methods.push_back(render_method(m, *prepared, request));
    prepared.reset();
  }
  const render::Image& reference_image = out.methods.front().image;
  const double brightest = render::brightest(reference_image, "estimate");
  out.grey_level = brightest > 0 ? brightest / 255.0 : 1.0;
  for (MethodOutcome& m : out.methods) {
    m.certified_width /= out.grey_level;
    measure_errors(m, reference_image, out.grey_level);
  }
  return out;
}

void write_phase_images(const fs::path& dir, const PhaseOutcome& outcome) {
  char name[32];
  std::snprintf(name, sizeof name, "phase_%02d", outcome.phase);
  const fs::path phase_dir = dir / name;
  fs::create_directories(phase_dir);
  for (const MethodOutcome& m : outcome.methods) {
    render::write_exr(phase_dir / (m.file_stem + ".exr"), m.image);
    render::write_png(phase_dir / (m.file_stem + ".png"), m.image, "estimate",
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
      differences.push_back(
          render::absolute_difference(p.methods[n].image, "estimate", ref, "estimate"));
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

std::vector<PhaseOutcome> compare_study(const fs::path& study_dir, const std::vector<int>& phases,
                                        const CompareOptions& options, const fs::path& dir,
                                        const std::string& progress_label) {
  const acquisition::Study study = acquisition::read_study(study_dir);
  std::vector<PhaseOutcome> outcomes;
  Progress progress(progress_label, phases.size());
  for (int k : phases) {
    const grid::CylindricalNrrd phase = acquisition::load_phase(study, k);
    outcomes.push_back(compare_phase(phase.volume, k, options));
    write_phase_images(dir, outcomes.back());
    progress.advance();
  }
  progress.finish();
  write_comparison_montage(dir / "montage.png", outcomes);
  write_report(dir, outcomes, options);
  return outcomes;
}

void write_report(const fs::path& dir, const std::vector<PhaseOutcome>& phases,
                  const CompareOptions& options) {
  QJsonArray rows;
  std::ostringstream csv;
  csv << "phase,method,certified,seconds,setup_seconds,memory_bytes,max_error_grey,"
         "mean_error_grey,p99_error_grey,max_error_bound_grey,certified_width_grey,"
         "unmet_pixels\n";
  for (const PhaseOutcome& p : phases) {
    QJsonArray methods;
    for (const MethodOutcome& m : p.methods) {
      QJsonObject o;
      o["method"] = QString::fromStdString(m.method);
      o["certified"] = m.certified;
      if (m.certified) o["certified_for"] = QString::fromStdString(m.certified_for);
      o["file"] = QString::fromStdString(m.file_stem);
      o["seconds"] = m.seconds;
      o["setup_seconds"] = m.setup_seconds;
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
      std::snprintf(line, sizeof line, "%d,%s,%d,%.6g,%.6g,%zu,%.6g,%.6g,%.6g,%.6g,%.6g,%ld\n",
                    p.phase, m.method.c_str(), m.certified ? 1 : 0, m.seconds, m.setup_seconds,
                    m.memory_bytes, m.max_error, m.mean_error, m.p99_error, m.max_error_bound,
                    m.certified ? m.certified_width : 0.0, m.unmet_pixels);
      csv << line;
    }
    QJsonObject phase;
    phase["phase"] = p.phase;
    phase["camera"] = QString::fromStdString(p.camera);
    // The cut-away used, as --crop and --clip values (absent when none).
    if (p.clip.crop) {
      const Eigen::AlignedBox3d& c = *p.clip.crop;
      phase["crop"] =
          QJsonArray{c.min().x(), c.max().x(), c.min().y(), c.max().y(), c.min().z(), c.max().z()};
    }
    if (p.clip.plane) {
      const render::ClipPlane& c = *p.clip.plane;
      phase["clip"] = QJsonArray{c.normal.x(), c.normal.y(), c.normal.z(), c.offset};
    }
    phase["reference"] = QString::fromStdString(p.reference);
    phase["grey_level"] = p.grey_level;
    phase["tolerance"] = p.tolerance;
    phase["mapping_seconds"] = p.mapping_seconds;
    phase["resample_seconds"] = p.resample_seconds;
    phase["rect_samples"] = static_cast<double>(p.rect_samples);
    QJsonArray histogram;
    for (std::size_t n : p.samples_per_cell) histogram.append(static_cast<double>(n));
    phase["rect_cells_by_cylindrical_samples"] = histogram;
    phase["methods"] = methods;
    rows.append(phase);
  }
  QJsonObject root;
  root["format"] = "echo4d-comparison-report";
  root["version"] = 2;
  root["image_size"] = QJsonArray{options.width, options.height};
  root["reference"] = QString::fromStdString(options.reference);
  root["mode"] = QString::fromStdString(options.mode);
  root["reference_rel_tol"] = options.rel_tol;
  root["pc_step_fraction"] = options.pc_step;
  if (options.cut_away != "none") root["cut_away"] = QString::fromStdString(options.cut_away);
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
