// echo4d ray: the emission-absorption integral along rays through a .vti volume, machine-
// readable (issue 4's contract). Each JSONL input line {"id", "origin": [3], "direction": [3]}
// gets one output line, in input order; a bad line gets {"id", "error"} and the exit status 2.
// Cylindrical volumes (issue 6): an echo4d NRRD fields file with `absorption,emission` and its
// coverage file, rendered natively by --method cylpc | cylcp with the same output contract.
#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonParseError>
#include <QStringList>
#include <cmath>
#include <cstdio>
#include <exception>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/json_lines.h"
#include "recon/grid/nrrd_io.h"
#include "recon/grid/rect_volume.h"
#include "recon/methods/registry.h"
#include "render/camera.h"

namespace echo4d::cli {
namespace {

struct RayRequest {
  QJsonValue id;  // null when the line could not be parsed
  std::optional<render::Ray> ray;
  std::string error;  // non-empty: a bad line
};

Eigen::Vector3d vec3_field(const QJsonObject& object, const char* name) {
  const QJsonValue v = object.value(name);
  if (v.isUndefined()) throw InputError(std::string("missing \"") + name + "\"");
  if (!v.isArray() || v.toArray().size() != 3)
    throw InputError(std::string("\"") + name + "\" must be an array of 3 numbers");
  Eigen::Vector3d out;
  for (int a = 0; a < 3; ++a) {
    const QJsonValue c = v.toArray().at(a);
    if (!c.isDouble() || !std::isfinite(c.toDouble()))
      throw InputError(std::string("\"") + name + "\"[" + std::to_string(a) +
                       "] must be a finite number");
    out[a] = c.toDouble();
  }
  return out;
}

RayRequest parse_line(const QByteArray& line, long line_number) {
  RayRequest request;
  const std::string where = "line " + std::to_string(line_number) + ": ";
  QJsonParseError parse_error;
  const QJsonDocument doc = QJsonDocument::fromJson(line, &parse_error);
  if (parse_error.error != QJsonParseError::NoError) {
    request.error = where + "not valid JSON (" + parse_error.errorString().toStdString() + ")";
    return request;
  }
  if (!doc.isObject()) {
    request.error = where + "expected a JSON object {\"id\", \"origin\", \"direction\"}";
    return request;
  }
  const QJsonObject object = doc.object();
  request.id = object.value("id").isUndefined() ? QJsonValue() : object.value("id");
  try {
    request.ray = methods::user_ray(vec3_field(object, "origin"), vec3_field(object, "direction"));
  } catch (const InputError& e) {
    request.error = where + e.what();
  }
  return request;
}

// What a method answers for one ray: the JSON fields after the id (json_lines.h).
using RayAnswerer = std::function<std::string(const render::Ray&)>;

// Answers every request in parallel and prints the lines in input order, each flushed as soon
// as it and every line before it are answered (a slow ray holds back only the lines after it,
// never the ones before); returns the exit status (2 if any line was bad).
int answer_batch(const std::vector<RayRequest>& requests, const RayAnswerer& answer) {
  std::vector<std::string> answers(requests.size());
  std::vector<char> done(requests.size(), 0);
  std::size_t printed = 0;            // lines [0, printed) are out; guarded by the critical section
  std::exception_ptr output_failure;  // likewise
  // An exception must not leave an OpenMP region: keep the first, rethrow after.
  std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 1)
  for (std::size_t n = 0; n < requests.size(); ++n) {
    try {
      const RayRequest& request = requests[n];
      std::string line = "{\"id\": " + json_text(request.id);
      line += request.error.empty() ? answer(*request.ray)
                                    : ", \"error\": " + json_string(request.error);
      line += "}\n";
#pragma omp critical(echo4d_ray_output)
      {
        answers[n] = std::move(line);
        done[n] = 1;
        std::string ready;
        for (; printed < requests.size() && done[printed]; ++printed) {
          ready += answers[printed];
          std::string().swap(answers[printed]);
        }
        // (Nothing may leave a critical section by an exception: kept, rethrown below.)
        try {
          if (!ready.empty() && !output_failure) write_stdout(ready);
        } catch (...) {
          output_failure = std::current_exception();
        }
      }
    } catch (...) {
#pragma omp critical(echo4d_ray_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  if (output_failure) std::rethrow_exception(output_failure);
  bool any_bad = false;
  for (const RayRequest& request : requests) any_bad = any_bad || !request.error.empty();
  return any_bad ? 2 : 0;
}

// The coverage file paired with a fields file by the study's naming (phase_03.nrrd ->
// phase_03_coverage.nrrd).
std::string default_coverage_path(const std::string& volume_path) {
  const std::string suffix = ".nrrd";
  if (volume_path.size() > suffix.size() &&
      volume_path.compare(volume_path.size() - suffix.size(), suffix.size(), suffix) == 0)
    return volume_path.substr(0, volume_path.size() - suffix.size()) + "_coverage.nrrd";
  return volume_path + "_coverage.nrrd";
}

}  // namespace

int run_ray(const QStringList& args) {
  CommandLine cl("ray",
                 "integrate along rays through a .vti volume (certified cp, aeb, ftb, or plain pc) "
                 "or a cylindrical .nrrd volume (certified cylcp, cylaeb, or plain cylpc)");
  cl.option(
      "volume",
      "VTK XML ImageData with point arrays 'absorption' and 'emission' (trilinear); for "
      "cylpc/cylcp/cylaeb an echo4d cylindrical NRRD file with echo4d_fields:=absorption,emission "
      "(trilinear in r, y, phi)",
      "V.vti|CYL.nrrd");
  cl.option("coverage",
            "cylpc/cylcp/cylaeb: the volume's coverage NRRD (default: the volume's name with "
            "'_coverage' before '.nrrd', as in a study)",
            "COV.nrrd");
  const methods::MethodRegistry& registry = methods::MethodRegistry::builtin();
  std::vector<std::string> names;
  std::string choices;
  for (const methods::Method* m : registry.methods())
    if (m->info().single_rays) {
      names.push_back(m->info().name);
      choices += (choices.empty() ? "" : "|") + m->info().name;
    }
  cl.option("method",
            "certified methods answer [lower, upper] with upper - lower <= --tol, uncertified "
            "ones an estimate and transparency at --step; the cyl* methods take a cylindrical "
            "volume. Output 'quadratures' counts rule applications (cylcp: pieces), "
            "'segments' cell segments (cp, cylcp) or refinements (aeb, ftb, cylaeb). Methods:\n" +
                registry.help(methods::GridKind::rectilinear) +
                registry.help(methods::GridKind::cylindrical),
            choices);
  cl.option("tol", "cp: absolute tolerance of each ray's intensity interval (> 0)", "T");
  cl.option("step", "pc: world step length (> 0; default half the smallest grid spacing)", "S");
  cl.option("rule", "cp: the rule for each cell segment", "pcb|trapezoid|simpson|power|auto",
            "auto");
  cl.option("batch",
            "JSONL file, one ray per line: {\"id\": ..., \"origin\": [x,y,z], \"direction\": "
            "[x,y,z]} (world coordinates; the ray is origin + t*direction/|direction|, t >= 0); "
            "'-' reads standard input. Output: one JSON line per input line, in order",
            "RAYS.jsonl");
  cl.option("origin", "one ray without --batch: its origin", "x,y,z");
  cl.option("direction", "one ray without --batch: its direction", "x,y,z");
  cl.clip_options();
  if (!cl.parse(args)) return 0;

  const std::string method_name = cl.choice("method", names);
  const methods::Method& method = *registry.find(method_name);
  const bool cylindrical = method.info().grid == methods::GridKind::cylindrical;
  const bool certified = method.info().certified;
  const auto usage = [&](const std::string& message) {
    throw UsageError(message + "\n(see 'echo4d ray --help')");
  };
  const render::ClipRegion clip = cl.clip_region();
  try {
    method.check_clip(clip);
  } catch (const InputError& e) {
    usage(e.what());
  }
  double tolerance = 0;
  render::Rule rule = render::Rule::automatic;
  if (certified) {
    if (cl.has("step")) usage("--step applies to --method pc; cp chooses its own steps");
    tolerance = cl.number("tol");
    if (!(tolerance > 0)) usage("--tol must be > 0");
    if (cylindrical && cl.has("rule"))
      usage("--rule does not apply to " + method_name + " (it chooses its own rules)");
    rule = render::parse_rule(cl.text("rule"));
  } else {
    if (cl.has("tol")) usage("--tol applies to --method cp; pc is uncertified (use --step)");
    if (cl.has("rule")) usage("--rule applies to --method cp");
  }
  if (cl.has("batch") == (cl.has("origin") || cl.has("direction")))
    usage("give either --batch RAYS.jsonl or --origin and --direction");

  // Rays are parsed before the volume is read so a bad invocation fails fast; the volume is
  // needed for any answer.
  std::vector<RayRequest> requests;
  if (cl.has("batch")) {
    long line_number = 0;
    for (const QByteArray& line : read_batch_lines(cl.required_text("batch"), "ray batch")) {
      ++line_number;
      if (line.trimmed().isEmpty()) continue;  // blank lines are not rays
      requests.push_back(parse_line(line, line_number));
    }
  } else {
    const auto o = cl.vec3("origin");
    const auto d = cl.vec3("direction");
    QJsonObject object{{"origin", QJsonArray{o[0], o[1], o[2]}},
                       {"direction", QJsonArray{d[0], d[1], d[2]}}};
    RayRequest r = parse_line(QJsonDocument(object).toJson(QJsonDocument::Compact), 1);
    if (!r.error.empty()) usage(r.error.substr(r.error.find(": ") + 2));
    requests.push_back(r);
  }
  if (cl.has("coverage") && !cylindrical)
    usage("--coverage applies to --method cylpc|cylcp|cylaeb");
  // One answer per ray, from the registry's caster.
  const auto answer = [&](const methods::Prepared& prepared) {
    return answer_batch(requests, [&](const render::Ray& ray) {
      const render::CertifiedRay r =
          render::honest(method.cast(prepared, ray, tolerance, rule, clip));
      if (!certified) return uncertified_ray_fields(r.intensity.estimate, r.transparency.estimate);
      // Each method counts its work in one of segments (cp, cylcp) and refinements (aeb,
      // ftb, cylaeb) and leaves the other 0.
      return certified_ray_fields(r.intensity, r.transparency, r.met, r.quadratures,
                                  r.segments + r.refinements);
    });
  };
  methods::MethodSpec spec;
  spec.family = spec.text = method_name;
  methods::MethodDefaults defaults;
  if (cylindrical) {
    const std::string volume_path = cl.required_text("volume");
    const std::string coverage_path =
        cl.has("coverage") ? cl.text("coverage") : default_coverage_path(volume_path);
    const grid::CylindricalNrrd cyl = grid::read_cylindrical_nrrd(volume_path, coverage_path);
    const methods::Scene scene(cyl.volume);
    scene.field();  // InputError unless absorption, emission >= 0, before any ray
    const grid::CylindricalGrid& g = cyl.volume.grid();
    defaults.step_world = cl.has("step") ? cl.number("step") : 0.5 * std::min(g.dr, g.dy);
    if (!certified && !(defaults.step_world > 0)) usage("--step must be > 0");
    return answer(*method.prepare(scene, spec, defaults));
  }
  const grid::RectVolume volume = grid::read_vti(cl.required_text("volume"));
  if (!certified) {
    const double step = cl.has("step") ? cl.number("step") : 0.5 * volume.spacing().minCoeff();
    if (!(step > 0)) usage("--step must be > 0");
    spec.knobs.emplace_back("step", step);
  }
  const methods::Scene scene(volume);
  return answer(*method.prepare(scene, spec, defaults));
}

}  // namespace echo4d::cli
