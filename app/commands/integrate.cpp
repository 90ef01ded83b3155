// echo4d integrate: certified bounds of single-cell emission-absorption integrals, the
// machine-readable contract of issue 4 (anyone can check the bounds against their own values).
//
//   echo4d integrate --rule pcb|trapezoid|simpson|power|auto --tol T --batch CASES.jsonl|-
//   echo4d integrate --rule R --tol T --sigma a,…(8) --emission …(8) --from x,y,z --to x,y,z
//
// Input line: {"id": any JSON, "sigma": [8], "emission": [8], "from": [3], "to": [3]}.
// Output line, in input order: {"id", "estimate", "lower", "upper", "met", "evaluations"}, or
// {"id", "error"} for a bad line (exit status 2 at the end; the other lines are still answered).
#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QJsonParseError>
#include <QJsonValue>
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/json_lines.h"
#include "render/segment.h"
#include "render/util/error.h"

namespace echo4d::cli {

namespace {

using render::CellValues;
using render::Rule;
using render::SegmentResult;

struct Case {
  CellValues cell;
  Eigen::Vector3d from = Eigen::Vector3d::Zero();
  Eigen::Vector3d to = Eigen::Vector3d::Zero();
};

// One answered line: either a result or an error message.
struct Answer {
  QJsonValue id;  // echoed back as given (null when the line is not a JSON object)
  bool ok = false;
  SegmentResult result;
  std::string error;
};

std::string format_answer(const Answer& a, double tolerance) {
  if (!a.ok) return "{\"id\": " + json_text(a.id) + ", \"error\": " + json_string(a.error) + "}";
  const auto& in = a.result.intensity;
  // The contract's `met` is about the printed interval only: U - L ≤ T. (SegmentResult::met also
  // asks it of the transparency, which near T = 1 cannot be narrower than an ulp, 1.1e-16.) The
  // subtraction is exact whenever L ≥ U/2 (Sterbenz), i.e. for every interval near the tolerance.
  const bool met = in.upper - in.lower <= tolerance;
  return "{\"id\": " + json_text(a.id) + ", \"estimate\": " + json_number(in.estimate) +
         ", \"lower\": " + json_number(in.lower) + ", \"upper\": " + json_number(in.upper) +
         ", \"met\": " + (met ? "true" : "false") +
         ", \"evaluations\": " + std::to_string(a.result.evaluations) + "}";
}

template <std::size_t N>
std::array<double, N> numbers_of(const QJsonObject& o, const char* key) {
  if (!o.contains(key)) throw InputError(std::string("missing key \"") + key + "\"");
  const QJsonValue v = o.value(key);
  if (!v.isArray())
    throw InputError(std::string("\"") + key + "\" must be an array of " + std::to_string(N) +
                     " numbers");
  const QJsonArray a = v.toArray();
  if (std::size_t(a.size()) != N)
    throw InputError(std::string("\"") + key + "\" has " + std::to_string(a.size()) +
                     " values, expected " + std::to_string(N));
  std::array<double, N> out{};
  for (std::size_t i = 0; i < N; ++i) {
    if (!a[int(i)].isDouble())
      throw InputError(std::string("\"") + key + "\"[" + std::to_string(i) + "] is not a number");
    out[i] = a[int(i)].toDouble();
  }
  return out;
}

Case case_of(const QJsonObject& o) {
  Case c;
  c.cell.sigma = numbers_of<8>(o, "sigma");
  c.cell.emission = numbers_of<8>(o, "emission");
  const auto from = numbers_of<3>(o, "from"), to = numbers_of<3>(o, "to");
  c.from = {from[0], from[1], from[2]};
  c.to = {to[0], to[1], to[2]};
  return c;
}

SegmentResult solve(const Case& c, Rule rule, double tolerance) {
  SegmentResult r = render::integrate_chord(c.cell, c.from, c.to, rule, tolerance);
  if (!std::isfinite(r.intensity.upper) || !std::isfinite(r.intensity.lower))
    throw InputError("the integral's bounds overflow the double range");
  return r;
}

Answer answer_line(const QByteArray& line, long line_number, Rule rule, double tolerance) {
  Answer a;
  QJsonParseError parse_error;
  const QJsonDocument doc = QJsonDocument::fromJson(line, &parse_error);
  if (parse_error.error != QJsonParseError::NoError || !doc.isObject()) {
    a.error = "line " + std::to_string(line_number) + ": not a JSON object" +
              (parse_error.error != QJsonParseError::NoError
                   ? " (" + parse_error.errorString().toStdString() + " at offset " +
                         std::to_string(parse_error.offset) + ")"
                   : std::string());
    return a;
  }
  const QJsonObject o = doc.object();
  a.id = o.value("id");  // undefined → null below
  if (a.id.isUndefined()) a.id = QJsonValue();
  try {
    if (!o.contains("id")) throw InputError("missing key \"id\"");
    a.result = solve(case_of(o), rule, tolerance);
    a.ok = true;
  } catch (const InputError& e) {
    a.error = "line " + std::to_string(line_number) + ": " + e.what();
  }
  return a;
}

int run_batch(const std::string& path, Rule rule, double tolerance) {
  const std::vector<QByteArray> lines = read_batch_lines(path, "batch file");
  std::vector<Answer> answers(lines.size());
  std::vector<char> blank(lines.size(), 0);
  // Lines are independent; the output order is the input order whatever the thread count.
#pragma omp parallel for schedule(dynamic, 64)
  for (long i = 0; i < long(lines.size()); ++i) {
    if (lines[i].trimmed().isEmpty()) {
      blank[i] = 1;  // blank lines (a trailing newline, spacing) are not cases
      continue;
    }
    answers[i] = answer_line(lines[i], i + 1, rule, tolerance);
  }
  bool any_bad = false;
  std::string out;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (blank[i]) continue;
    any_bad = any_bad || !answers[i].ok;
    out += format_answer(answers[i], tolerance);
    out += '\n';
  }
  write_stdout(out);
  return any_bad ? 2 : 0;
}

template <std::size_t N>
std::array<double, N> fixed_numbers(const CommandLine& cl, const std::string& name) {
  const std::vector<double> v = cl.numbers(name);
  if (v.size() != N)
    throw UsageError("--" + name + " needs " + std::to_string(N) +
                     " comma-separated numbers, got " + std::to_string(v.size()) +
                     "\n(see 'echo4d integrate --help')");
  std::array<double, N> out{};
  std::copy(v.begin(), v.end(), out.begin());
  return out;
}

}  // namespace

int run_integrate(const QStringList& args) {
  CommandLine cl("integrate",
                 "certified bounds [lower, upper] of the emission-absorption integral through one "
                 "trilinear unit cell, one JSON line per case");
  cl.option("rule", "pcb, trapezoid, simpson, power or auto", "RULE");
  cl.option("tol", "absolute tolerance: met means upper - lower <= T", "T");
  cl.option("batch", "JSON-lines file of cases ('-' reads stdin)", "CASES");
  cl.option("sigma", "single case: the 8 absorption corner values, corner (i,j,k) at i+2j+4k",
            "a,b,...");
  cl.option("emission", "single case: the 8 emission corner values", "a,b,...");
  cl.option("from", "single case: segment start in cell coordinates", "x,y,z");
  cl.option("to", "single case: segment end in cell coordinates", "x,y,z");
  if (!cl.parse(args)) return 0;
  const Rule rule =
      render::parse_rule(cl.choice("rule", {"pcb", "trapezoid", "simpson", "power", "auto"}));
  const double tolerance = cl.number("tol");
  if (tolerance < 0) throw UsageError("--tol " + json_number(tolerance) + " must be >= 0");
  if (cl.has("batch")) {
    for (const char* single : {"sigma", "emission", "from", "to"})
      if (cl.has(single))
        throw UsageError(std::string("--") + single +
                         " is for a single case; it cannot be combined with --batch");
    return run_batch(cl.required_text("batch"), rule, tolerance);
  }
  Case c;
  c.cell.sigma = fixed_numbers<8>(cl, "sigma");
  c.cell.emission = fixed_numbers<8>(cl, "emission");
  const auto from = fixed_numbers<3>(cl, "from"), to = fixed_numbers<3>(cl, "to");
  c.from = {from[0], from[1], from[2]};
  c.to = {to[0], to[1], to[2]};
  Answer a;
  a.result = solve(c, rule, tolerance);  // bad values throw InputError: exit 2 with the message
  a.ok = true;
  write_stdout(format_answer(a, tolerance) + "\n");
  return 0;
}

}  // namespace echo4d::cli
