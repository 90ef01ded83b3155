// echo4d ray: the emission-absorption integral along rays through a .vti volume, machine-
// readable (issue 4's contract). Each JSONL input line {"id", "origin": [3], "direction": [3]}
// gets one output line, in input order; a bad line gets {"id", "error"} and the exit status 2.
// Cylindrical volumes (issue 6): an echo4d NRRD fields file with `absorption,emission` and its
// coverage file, rendered natively by --method cylpc | cylcp with the same output contract.
#include <QByteArray>
#include <QFile>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonParseError>
#include <QStringList>
#include <QTextStream>
#include <cmath>
#include <cstdio>
#include <exception>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/bracket_methods.h"
#include "recon/cyl_raycast.h"
#include "recon/grid/nrrd_io.h"
#include "recon/grid/rect_volume.h"
#include "recon/rect_raycast.h"
#include "render/camera.h"

namespace echo4d::cli {
namespace {

// 17 significant digits: every double round-trips.
std::string number(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

// A JSON value (the echoed id) as compact text.
std::string json_text(const QJsonValue& value) {
  const QByteArray wrapped = QJsonDocument(QJsonArray{value}).toJson(QJsonDocument::Compact);
  return wrapped.mid(1, wrapped.size() - 2).toStdString();  // strip "[" and "]"
}

std::string json_string(const std::string& s) {
  return json_text(QString::fromStdString(s));
}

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
    render::Ray ray;
    ray.origin = vec3_field(object, "origin");
    const Eigen::Vector3d direction = vec3_field(object, "direction");
    const double norm = direction.norm();
    if (!(norm > 0) || !std::isfinite(norm))
      throw InputError("\"direction\" must be a non-zero vector");
    ray.direction = direction / norm;
    request.ray = ray;
  } catch (const InputError& e) {
    request.error = where + e.what();
  }
  return request;
}

std::vector<QByteArray> read_lines(const std::string& path) {
  QFile file;
  if (path == "-") {
    if (!file.open(stdin, QIODevice::ReadOnly)) throw InputError("cannot read standard input");
  } else {
    file.setFileName(QString::fromStdString(path));
    if (!file.open(QIODevice::ReadOnly)) throw InputError(path + ": cannot open the ray batch");
  }
  std::vector<QByteArray> lines;
  while (!file.atEnd()) lines.push_back(file.readLine());
  return lines;
}

enum class Method { cp, pc };

std::string answer(const RayRequest& request, const grid::RectVolume& volume, Method method,
                   const recon::CpOptions& cp, const recon::PcOptions& pc,
                   const BracketCaster* bracket) {
  const std::string id = "{\"id\": " + json_text(request.id);
  if (!request.error.empty()) return id + ", \"error\": " + json_string(request.error) + "}";
  if (bracket) return id + bracket->json_fields(*request.ray) + "}";  // aeb, ftb (issue 5)
  if (method == Method::pc) {
    const recon::PcResult r = recon::cast_pc(volume, *request.ray, pc);
    return id + ", \"estimate\": " + number(r.intensity) +
           ", \"transparency\": " + number(r.transparency) + "}";
  }
  const recon::CpResult r = recon::cast_cp(volume, *request.ray, cp);
  return id + ", \"estimate\": " + number(r.intensity.estimate) +
         ", \"lower\": " + number(r.intensity.lower) + ", \"upper\": " + number(r.intensity.upper) +
         ", \"transparency\": " + number(r.transparency.estimate) +
         ", \"transparency_lower\": " + number(r.transparency.lower) +
         ", \"transparency_upper\": " + number(r.transparency.upper) +
         ", \"met\": " + (r.met ? "true" : "false") +
         ", \"quadratures\": " + std::to_string(r.quadratures) +
         ", \"segments\": " + std::to_string(r.segments) + "}";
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

std::string answer_cylindrical(const RayRequest& request, const recon::CylField& field,
                               bool piecewise_constant, const recon::CylCpOptions& cp,
                               const recon::PcOptions& pc) {
  const std::string id = "{\"id\": " + json_text(request.id);
  if (!request.error.empty()) return id + ", \"error\": " + json_string(request.error) + "}";
  if (piecewise_constant) {
    const recon::PcResult r = recon::cast_cylpc(field, *request.ray, pc);
    return id + ", \"estimate\": " + number(r.intensity) +
           ", \"transparency\": " + number(r.transparency) + "}";
  }
  const recon::CylCpResult r = recon::cast_cylcp(field, *request.ray, cp);
  return id + ", \"estimate\": " + number(r.intensity.estimate) +
         ", \"lower\": " + number(r.intensity.lower) + ", \"upper\": " + number(r.intensity.upper) +
         ", \"transparency\": " + number(r.transparency.estimate) +
         ", \"transparency_lower\": " + number(r.transparency.lower) +
         ", \"transparency_upper\": " + number(r.transparency.upper) +
         ", \"met\": " + (r.met ? "true" : "false") +
         ", \"quadratures\": " + std::to_string(r.pieces) +
         ", \"segments\": " + std::to_string(r.segments) + "}";
}

}  // namespace

int run_ray(const QStringList& args) {
  CommandLine cl("ray",
                 "integrate along rays through a .vti volume (certified cp, or pc) or a "
                 "cylindrical .nrrd volume (certified cylcp, or cylpc)");
  cl.option("volume",
            "VTK XML ImageData with point arrays 'absorption' and 'emission' (trilinear); for "
            "cylpc/cylcp an echo4d cylindrical NRRD file with echo4d_fields:=absorption,emission "
            "(trilinear in r, y, phi)",
            "V.vti|CYL.nrrd");
  cl.option("coverage",
            "cylpc/cylcp: the volume's coverage NRRD (default: the volume's name with "
            "'_coverage' before '.nrrd', as in a study)",
            "COV.nrrd");
  cl.option("method",
            "cp: controlled precision, certified [lower, upper] with upper - lower <= --tol; "
            "pc: uncertified piecewise-constant marching at --step (estimate and transparency); "
            "aeb, ftb: certified like cp, by adaptive error bracketing or front-to-back over a "
            "hierarchy of the volume (segments = refinements); cylpc, cylcp: the pc and cp "
            "contracts natively on a cylindrical volume (cylcp: piecewise-constant bounds over "
            "each piece's (r, y, phi) box, bisected until --tol; quadratures = final pieces)",
            "cp|pc|aeb|ftb|cylpc|cylcp");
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
  if (!cl.parse(args)) return 0;

  const std::string method_name = cl.choice("method", {"cp", "pc", "aeb", "ftb", "cylpc", "cylcp"});
  const bool cylindrical = method_name == "cylpc" || method_name == "cylcp";
  // aeb and ftb take cp's options (certified, --tol).
  const std::optional<BracketMethod> bracket_method = parse_bracket_method(method_name);
  const Method method = (method_name == "pc" || method_name == "cylpc") ? Method::pc : Method::cp;
  const auto usage = [&](const std::string& message) {
    throw UsageError(message + "\n(see 'echo4d ray --help')");
  };
  recon::CpOptions cp;
  recon::PcOptions pc;
  if (method == Method::cp) {
    if (cl.has("step")) usage("--step applies to --method pc; cp chooses its own steps");
    cp.tolerance = cl.number("tol");
    if (!(cp.tolerance > 0)) usage("--tol must be > 0");
    if (cylindrical && cl.has("rule"))
      usage("--rule does not apply to cylcp (it bisects piecewise-constant bounds)");
    cp.rule = render::parse_rule(cl.text("rule"));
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
    for (const QByteArray& line : read_lines(cl.required_text("batch"))) {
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
  if (cl.has("coverage") && !cylindrical) usage("--coverage applies to --method cylpc|cylcp");
  if (cylindrical) {
    const std::string volume_path = cl.required_text("volume");
    const std::string coverage_path =
        cl.has("coverage") ? cl.text("coverage") : default_coverage_path(volume_path);
    const grid::CylindricalNrrd cyl = grid::read_cylindrical_nrrd(volume_path, coverage_path);
    const recon::CylField field(cyl.volume);  // InputError unless absorption, emission >= 0
    const grid::CylindricalGrid& g = cyl.volume.grid();
    pc.step = cl.has("step") ? cl.number("step") : 0.5 * std::min(g.dr, g.dy);
    if (!(pc.step > 0)) usage("--step must be > 0");
    const recon::CylCpOptions cyl_cp{cp.tolerance};
    std::vector<std::string> answers(requests.size());
    std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 1)
    for (std::size_t n = 0; n < requests.size(); ++n) {
      try {
        answers[n] = answer_cylindrical(requests[n], field, method == Method::pc, cyl_cp, pc);
      } catch (...) {
#pragma omp critical(echo4d_ray_failure)
        if (!failure) failure = std::current_exception();
      }
    }
    if (failure) std::rethrow_exception(failure);
    bool any_bad = false;
    for (std::size_t n = 0; n < requests.size(); ++n) {
      std::fputs(answers[n].c_str(), stdout);
      std::fputc('\n', stdout);
      any_bad = any_bad || !requests[n].error.empty();
    }
    std::fflush(stdout);
    return any_bad ? 2 : 0;
  }
  const grid::RectVolume volume = grid::read_vti(cl.required_text("volume"));
  if (method == Method::pc)
    pc.step = cl.has("step") ? cl.number("step") : 0.5 * volume.spacing().minCoeff();
  if (!(pc.step > 0)) usage("--step must be > 0");

  std::unique_ptr<BracketCaster> bracket;
  if (bracket_method)
    bracket = std::make_unique<BracketCaster>(volume, *bracket_method, cp.tolerance);

  std::vector<std::string> answers(requests.size());
  // An exception must not leave an OpenMP region: keep the first, rethrow after.
  std::exception_ptr failure;
#pragma omp parallel for schedule(dynamic, 1)
  for (std::size_t n = 0; n < requests.size(); ++n) {
    try {
      answers[n] = answer(requests[n], volume, method, cp, pc, bracket.get());
    } catch (...) {
#pragma omp critical(echo4d_ray_failure)
      if (!failure) failure = std::current_exception();
    }
  }
  if (failure) std::rethrow_exception(failure);
  bool any_bad = false;
  for (std::size_t n = 0; n < requests.size(); ++n) {
    std::fputs(answers[n].c_str(), stdout);
    std::fputc('\n', stdout);
    any_bad = any_bad || !requests[n].error.empty();
  }
  std::fflush(stdout);
  return any_bad ? 2 : 0;
}

}  // namespace echo4d::cli
