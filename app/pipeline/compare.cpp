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
#include <map>
#include <numbers>
#include <sstream>

#include "acquisition/study.h"
#include "recon/cylindrical/cyl_aeb.h"
#include "recon/cylindrical/cyl_hierarchy.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/splat/cyl_splat.h"
#include "recon/rectilinear/rect_aeb.h"
#include "recon/rectilinear/rect_hierarchy.h"
#include "recon/rectilinear/rect_raycast.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "render/image_driver.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::app {
namespace fs = std::filesystem;

const std::vector<std::string>& known_methods() {
  static const std::vector<std::string> names = {"resample-cp", "resample-aeb", "resample-pc",
                                                 "splat",       "cylpc",        "cylcp",
                                                 "cylaeb",      "cylmip",       "cylmip-steps"};
  return names;
}

namespace {

// The knobs each family takes (see MethodSpec).
const std::vector<std::string>& knobs_of(const std::string& family) {
  static const std::vector<std::string> resample_cert = {"spacing", "rel-tol"};
  static const std::vector<std::string> resample_pc = {"spacing", "step"};
  static const std::vector<std::string> splat = {"overlap", "hierarchical", "merge"};
  static const std::vector<std::string> step = {"step"};
  static const std::vector<std::string> cylpc = {"step", "cutoff"};
  static const std::vector<std::string> tol = {"rel-tol"};
  if (family == "resample-cp" || family == "resample-aeb") return resample_cert;
  if (family == "resample-pc") return resample_pc;
  if (family == "splat") return splat;
  if (family == "cylpc") return cylpc;
  if (family == "cylmip-steps") return step;
  return tol;  // cylcp, cylaeb, cylmip
}

}  // namespace

double MethodSpec::knob(const std::string& key, double fallback) const {
  for (const auto& [k, v] : knobs)
    if (k == key) return v;
  return fallback;
}

std::string MethodSpec::file_stem() const {
  std::string stem = text;
  for (char& c : stem) {
    if (c == ':') c = '_';
    if (c == '=') c = '-';
  }
  return stem;
}

bool MethodSpec::certified() const {
  return family == "resample-cp" || family == "resample-aeb" || family == "cylcp" ||
         family == "cylaeb" || family == "cylmip";
}

bool MethodSpec::mip() const {
  return family == "cylmip" || family == "cylmip-steps";
}

MethodSpec parse_method_spec(const std::string& text) {
  MethodSpec spec;
  spec.text = text;
  std::stringstream parts(text);
  std::getline(parts, spec.family, ':');
  // `resample` alone (as the and the thesis's name for method 1) means resampling then
  // the certified rectilinear caster; the spec keeps its text for labels and file names.
  if (spec.family == "resample") spec.family = "resample-cp";
  const auto& known = known_methods();
  if (std::find(known.begin(), known.end(), spec.family) == known.end()) {
    std::string list;
    for (const std::string& m : known) list += (list.empty() ? "" : ", ") + m;
    throw InputError("method '" + text + "': unknown method '" + spec.family + "' (known: " + list +
                     ")");
  }
  const auto& allowed = knobs_of(spec.family);
  for (std::string pair; std::getline(parts, pair, ':');) {
    const std::size_t eq = pair.find('=');
    const std::string key = pair.substr(0, eq);
    if (eq == std::string::npos ||
        std::find(allowed.begin(), allowed.end(), key) == allowed.end()) {
      std::string list;
      for (const std::string& k : allowed) list += (list.empty() ? "" : ", ") + k + "=VALUE";
      throw InputError("method '" + text + "': '" + pair + "' is not a knob of " + spec.family +
                       " (it takes " + list + ")");
    }
    const std::string value = pair.substr(eq + 1);
    char* end = nullptr;
    const double v = std::strtod(value.c_str(), &end);
    bool ok = !value.empty() && end == value.c_str() + value.size() && std::isfinite(v);
    if (key == "hierarchical")
      ok = ok && (v == 0 || v == 1);
    else if (key == "overlap")
      ok = ok && v >= 0 && v <= 0.95;
    else if (key == "rel-tol")
      ok = ok && v > 0 && v < 1;
    else if (key == "cutoff")
      ok = ok && v >= 0 && v < 1;
    else
      ok = ok && v > 0;
    if (!ok)
      throw InputError("method '" + text + "': bad value '" + value + "' for " + key +
                       (key == "hierarchical" ? " (0 or 1)"
                        : key == "overlap"    ? " (0 to 0.95)"
                        : key == "rel-tol"    ? " (in (0, 1))"
                        : key == "cutoff"     ? " (in [0, 1))"
                                              : " (a number > 0)"));
    spec.knobs.emplace_back(key, v);
  }
  return spec;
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

// Everything the methods of one phase share.
struct PhaseScene {
  const grid::CylindricalVolume* mapped = nullptr;
  const recon::CylField* field = nullptr;
  const render::Camera* camera = nullptr;
  int width = 0, height = 0;
  double tolerance = 0;  // absolute, for every certified method (at the reference's rel-tol)
  double rel_tol = 0;    // the relative request `tolerance` answers
  double pc_step = 0.5;
  // Resampled grids by spacing (mm), made on first use, with the time each took.
  struct Resampled {
    grid::RectVolume volume;
    double seconds = 0;
  };
  std::map<double, Resampled>* resampled = nullptr;
  double default_spacing = 0;  // CompareOptions::resample.spacing_mm (0: the radial spacing)

  const Resampled& rect(double spacing_mm) const {
    auto it = resampled->find(spacing_mm);
    if (it == resampled->end()) {
      const auto start = Clock::now();
      Resampled r;
      r.volume = recon::resample_to_rectilinear(*mapped, recon::ResampleOptions{spacing_mm});
      r.seconds = seconds_since(start);
      it = resampled->emplace(spacing_mm, std::move(r)).first;
    }
    return it->second;
  }
};

MethodOutcome render_method(const MethodSpec& spec, const PhaseScene& scene) {
  const grid::CylindricalGrid& g = scene.mapped->grid();
  const std::size_t cyl_bytes = g.sample_count() * 2 * sizeof(float);
  const int w = scene.width, h = scene.height;
  MethodOutcome m;
  m.method = spec.text;
  m.file_stem = spec.file_stem();
  m.certified = spec.certified();
  // A certified method's own rel-tol scales the shared absolute tolerance (same anchor).
  const double tolerance = scene.tolerance * spec.knob("rel-tol", scene.rel_tol) / scene.rel_tol;
  const grid::RectVolume* rect = nullptr;
  if (spec.family.rfind("resample-", 0) == 0) {
    const auto& r = scene.rect(spec.knob("spacing", scene.default_spacing));
    rect = &r.volume;
    m.setup_seconds = r.seconds;
    m.memory_bytes = rect->sample_count() * 2 * sizeof(double);
  }
  // render::RenderStats and render::RenderStats both say how many pixels missed and the widest interval.
  auto take_stats = [&m](const auto& s) {
    m.unmet_pixels = s.unmet_pixels;
    m.certified_width = s.widest_error;
  };
  const auto start = Clock::now();
  if (spec.family == "cylcp") {
    m.certified_for = "cylindrical";
    m.memory_bytes = cyl_bytes;
    recon::CylCpOptions o;
    o.tolerance = tolerance;
    render::RenderStats s;
    m.image = recon::render_cylcp(*scene.field, *scene.camera, w, h, o, &s);
    take_stats(s);
  } else if (spec.family == "cylaeb") {
    // The hierarchy build (once per volume) is part of the time.
    m.certified_for = "cylindrical";
    const recon::CylHierarchy hierarchy(*scene.mapped);
    recon::CylAebOptions o;
    o.tolerance = tolerance;
    render::RenderStats s;
    m.image = recon::render_cylaeb(*scene.field, hierarchy, *scene.camera, w, h, o, &s);
    m.memory_bytes = cyl_bytes + hierarchy.memory_bytes();
    take_stats(s);
  } else if (spec.family == "resample-cp") {
    m.certified_for = "resampled";
    recon::CpOptions o;
    o.tolerance = tolerance;
    render::RenderStats s;
    m.image = recon::render_cp(*rect, *scene.camera, w, h, o, &s);
    take_stats(s);
  } else if (spec.family == "resample-aeb") {
    // The hierarchy build (once per volume) is part of the time.
    m.certified_for = "resampled";
    const recon::RectHierarchy hierarchy(*rect);
    recon::AebOptions o;
    o.tolerance = tolerance;
    render::RenderStats s;
    m.image = recon::render_aeb(hierarchy, *scene.camera, w, h, o, &s);
    m.memory_bytes += hierarchy.memory_bytes();
    take_stats(s);
  } else if (spec.family == "resample-pc") {
    const double step = spec.knob("step", scene.pc_step) * rect->spacing().minCoeff();
    m.image = recon::render_pc(*rect, *scene.camera, w, h, recon::PcOptions{step});
  } else if (spec.family == "splat") {
    m.memory_bytes = cyl_bytes;
    recon::SplatOptions o;
    o.overlap = spec.knob("overlap", o.overlap);
    o.hierarchical = spec.knob("hierarchical", o.hierarchical ? 1 : 0) != 0;
    o.merge_sd_px = spec.knob("merge", o.merge_sd_px);
    m.image = recon::render_splat(*scene.mapped, *scene.camera, w, h, o);
  } else if (spec.family == "cylmip") {
    m.certified_for = "cylindrical";
    m.memory_bytes = cyl_bytes;
    recon::CylMipOptions o;
    o.tolerance = tolerance;
    render::RenderStats s;
    m.image = recon::render_cylmip(*scene.field, *scene.camera, w, h, o, &s);
    take_stats(s);
  } else if (spec.family == "cylmip-steps") {
    m.memory_bytes = cyl_bytes;
    const double step = spec.knob("step", scene.pc_step) * std::min(g.dr, g.dy);
    m.image = recon::render_cylmip_steps(*scene.field, *scene.camera, w, h, step);
  } else if (spec.family == "cylpc") {
    m.memory_bytes = cyl_bytes;
    recon::PcOptions o;
    o.step = spec.knob("step", scene.pc_step) * std::min(g.dr, g.dy);
    o.cutoff = spec.knob("cutoff", o.cutoff);
    m.image = recon::render_cylpc(*scene.field, *scene.camera, w, h, o);
  } else {
    throw InternalError("render_method: no method " + spec.family);
  }
  m.seconds = seconds_since(start);
  return m;
}

}  // namespace

PhaseOutcome compare_phase(const grid::CylindricalVolume& echo, int phase,
                           const CompareOptions& options) {
  const bool mip = options.mode == "mip";
  if (!mip && options.mode != "composite")
    throw InputError("unknown mode '" + options.mode + "' (composite or mip)");
  const MethodSpec reference = parse_method_spec(options.reference);
  if (mip ? reference.family != "cylmip"
          : reference.family != "cylcp" && reference.family != "cylaeb" &&
                reference.family != "resample-cp")
    throw InputError(std::string("the reference must be certified: ") +
                     (mip ? "cylmip" : "cylaeb, cylcp or resample-cp") + ", not '" +
                     options.reference + "'");
  // The reference first, then the other methods in the order asked (the reference's own spec
  // is not rendered twice).
  std::vector<MethodSpec> methods = {reference};
  for (const std::string& m : options.methods)
    if (m != options.reference) methods.push_back(parse_method_spec(m));
  for (const MethodSpec& m : methods)
    if (m.mip() != mip)
      throw InputError("method '" + m.text + "' does not belong to the " + options.mode +
                       " mode (mip: cylmip, cylmip-steps; composite: the others)");

  PhaseOutcome out;
  out.phase = phase;
  out.reference = options.reference;

  // One camera for every method, framed on the sampled cylinder.
  const double aspect = static_cast<double>(options.width) / options.height;
  const Eigen::AlignedBox3d box = recon::cylindrical_bounds(echo.grid());
  const render::Camera camera = options.camera.empty()
                                    ? default_heart_camera(box, aspect)
                                    : render::Camera::parse(options.camera, box, aspect);
  out.camera = camera.to_string();

  // Shading for this view (viewer-fixed lights turn with the camera; the specular half vector
  // follows the view either way).
  auto start = Clock::now();
  const grid::CylindricalVolume mapped =
      mip ? recon::mip_volume(echo, options.mapping)
          : recon::map_echo(echo, options.mapping.for_view(camera));
  out.mapping_seconds = seconds_since(start);
  const recon::CylField field(mapped);

  std::map<double, PhaseScene::Resampled> resampled;
  PhaseScene scene;
  scene.mapped = &mapped;
  scene.field = &field;
  scene.camera = &camera;
  scene.width = options.width;
  scene.height = options.height;
  scene.pc_step = options.pc_step;
  scene.resampled = &resampled;
  scene.default_spacing = options.resample.spacing_mm;
  scene.rel_tol = reference.knob("rel-tol", options.rel_tol);
  for (const MethodSpec& m : methods)
    if (m.family.rfind("resample-", 0) == 0) {
      const auto& r = scene.rect(m.knob("spacing", scene.default_spacing));
      out.resample_seconds = r.seconds;
      out.rect_samples = r.volume.sample_count();
      out.samples_per_cell = recon::samples_per_cell_histogram(mapped.grid(), r.volume, 16);
      break;
    }

  // One absolute tolerance for every certified method: the relative request anchored on a
  // certified lower bound of the reference's brightest pixel.
  const grid::CylindricalGrid& g = mapped.grid();
  const double step = std::min(g.dr, g.dy);
  if (mip) {
    const render::Image quick =
        recon::render_cylmip_steps(field, camera, options.width, options.height, step);
    scene.tolerance = render::anchored_tolerance(
        quick, camera, scene.rel_tol, [&](const render::Ray& ray, double quick_value) {
          return recon::cast_cylmip(field, ray, recon::CylMipOptions{0.01 * quick_value})
              .intensity.lower;
        });
  } else if (reference.family == "cylcp" || reference.family == "cylaeb") {
    const render::Image quick =
        recon::render_cylpc(field, camera, options.width, options.height, recon::PcOptions{step});
    scene.tolerance = render::anchored_tolerance(
        quick, camera, scene.rel_tol, [&](const render::Ray& ray, double quick_value) {
          // A coarse tolerance: 1% of the candidate's own brightness is enough to anchor on.
          return recon::cast_cylcp(field, ray, recon::CylCpOptions{0.01 * quick_value})
              .intensity.lower;
        });
  } else {
    scene.tolerance = recon::relative_tolerance(
        scene.rect(reference.knob("spacing", scene.default_spacing)).volume, camera, options.width,
        options.height, scene.rel_tol, render::Rule::automatic);
  }
  if (!(scene.tolerance > 0)) scene.tolerance = 1e-9;  // an empty image: anything certifies it

  for (const MethodSpec& m : methods) out.methods.push_back(render_method(m, scene));
  const render::Image& reference_image = out.methods.front().image;
  const double brightest = render::brightest(reference_image, "estimate");
  out.grey_level = brightest > 0 ? brightest / 255.0 : 1.0;
  out.tolerance = scene.tolerance;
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
