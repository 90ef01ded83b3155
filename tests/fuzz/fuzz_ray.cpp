// Fuzz target `ray`: `echo4d ray --batch` on the input's JSON Lines, through every method that
// casts single rays, on the small volumes of fuzz::ray_volumes(). Byte 0 picks the method, byte 1
// the tolerance (certified methods), byte 2 cp's rule; the rest is the batch file. The rays are
// the fuzzed part: far, tangent, grazing and axis-crossing origins and directions, which is where
// the casters' geometry can overflow, hang or certify a wrong interval.
//
// The oracle for wrong intervals needs no reference: every certified interval contains the exact
// integral, so for one ray the intervals of all certified methods on the same volume (cp, aeb,
// ftb; cylcp, cylaeb) must overlap, each must hold its estimate, none may be NaN, and `met` must
// mean upper - lower <= the tolerance. Each parsed ray is cast by all of them.
#include <QByteArray>
#include <QJsonArray>
#include <QJsonDocument>
#include <QJsonObject>
#include <QStringList>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "app/cli/commands.h"
#include "recon/grid/limits.h"
#include "recon/grid/nrrd_io.h"
#include "recon/grid/rect_volume.h"
#include "recon/methods/registry.h"
#include "tests/fuzz/fuzz_commands.h"
#include "tests/fuzz/fuzz_support.h"

using namespace echo4d;

namespace {

const std::vector<const methods::Method*>& single_ray_methods() {
  static const std::vector<const methods::Method*> list = [] {
    std::vector<const methods::Method*> out;
    for (const methods::Method* m : methods::MethodRegistry::builtin().methods())
      if (m->info().single_rays) out.push_back(m);
    return out;
  }();
  return list;
}

// Every certified single-ray method, prepared once on its volume.
struct Certified {
  const methods::Method* method;
  std::unique_ptr<methods::Prepared> prepared;
};
struct Oracle {
  grid::RectVolume rect;
  grid::CylindricalNrrd cyl;
  std::unique_ptr<methods::Scene> rect_scene, cyl_scene;
  std::vector<Certified> rectilinear, cylindrical;
};

const Oracle& oracle() {
  static const std::unique_ptr<Oracle> o = [] {
    auto made = std::make_unique<Oracle>();
    const fuzz::RayVolumes& volumes = fuzz::ray_volumes();
    made->rect = grid::read_vti(volumes.rectilinear);
    made->cyl = grid::read_cylindrical_nrrd(
        volumes.cylindrical, volumes.cylindrical.parent_path() / "cyl_coverage.nrrd");
    made->rect_scene = std::make_unique<methods::Scene>(made->rect);
    made->cyl_scene = std::make_unique<methods::Scene>(made->cyl.volume);
    for (const methods::Method* m : single_ray_methods()) {
      if (!m->info().certified) continue;
      methods::MethodSpec spec;
      spec.family = spec.text = m->info().name;
      const bool cyl = m->info().grid == methods::GridKind::cylindrical;
      (cyl ? made->cylindrical : made->rectilinear)
          .push_back({m, m->prepare(cyl ? *made->cyl_scene : *made->rect_scene, spec, {})});
    }
    return made;
  }();
  return *o;
}

std::string interval_text(const char* name, const render::Amended& a) {
  char text[160];
  std::snprintf(text, sizeof text, "%s [%.17g, %.17g] estimate %.17g", name, a.lower, a.upper,
                a.estimate);
  return text;
}

// The three numbers of key `key`, if the object has them (finite).
bool vec3_of(const QJsonObject& o, const char* key, Eigen::Vector3d& out) {
  const QJsonArray a = o.value(key).toArray();
  if (a.size() != 3) return false;
  for (int i = 0; i < 3; ++i) {
    if (!a[i].isDouble() || !std::isfinite(a[i].toDouble())) return false;
    out[i] = a[i].toDouble();
  }
  return true;
}

void check_ray(const std::vector<Certified>& methods, const render::Ray& ray, double tolerance) {
  std::vector<std::pair<std::string, render::CertifiedRay>> answers;
  for (const Certified& c : methods) {
    try {
      answers.emplace_back(c.method->info().name,
                           c.method->cast(*c.prepared, ray, tolerance, render::Rule::automatic));
    } catch (const InputError&) {
      // A ray this method refuses: no interval to hold against the others.
    } catch (const std::exception& e) {
      fuzz::report_unexpected("ray", e.what());
    }
  }
  const auto fail = [&](const std::string& why) {
    char where[200];
    std::snprintf(where, sizeof where,
                  " (ray origin %.17g,%.17g,%.17g direction %.17g,%.17g,%.17g)", ray.origin.x(),
                  ray.origin.y(), ray.origin.z(), ray.direction.x(), ray.direction.y(),
                  ray.direction.z());
    fuzz::report_unexpected("ray", (why + where).c_str());
  };
  for (const auto& [name, r] : answers)
    for (const auto& [what, a] :
         {std::pair{"intensity", r.intensity}, {"transparency", r.transparency}}) {
      if (std::isnan(a.lower) || std::isnan(a.upper) || !(a.lower <= a.upper))
        fail(name + " " + what + ": not an interval: " + interval_text(name.c_str(), a));
      if (std::isfinite(a.estimate) && !(a.lower <= a.estimate && a.estimate <= a.upper))
        fail(name + " " + what +
             ": estimate outside its interval: " + interval_text(name.c_str(), a));
    }
  for (const auto& [name, r] : answers)
    if (r.met && !(r.intensity.upper - r.intensity.lower <= tolerance))
      fail(name +
           ": met, but wider than the tolerance: " + interval_text(name.c_str(), r.intensity));
  for (std::size_t i = 0; i < answers.size(); ++i)
    for (std::size_t j = i + 1; j < answers.size(); ++j) {
      const auto& [a_name, a] = answers[i];
      const auto& [b_name, b] = answers[j];
      if (a.intensity.upper < b.intensity.lower || b.intensity.upper < a.intensity.lower)
        fail("disjoint certified intervals: " + interval_text(a_name.c_str(), a.intensity) +
             " and " + interval_text(b_name.c_str(), b.intensity));
      if (a.transparency.upper < b.transparency.lower ||
          b.transparency.upper < a.transparency.lower)
        fail("disjoint certified transparencies: " + interval_text(a_name.c_str(), a.transparency) +
             " and " + interval_text(b_name.c_str(), b.transparency));
    }
}

void cross_check(const std::uint8_t* batch, std::size_t size, double tolerance) {
  const QList<QByteArray> lines =
      QByteArray(reinterpret_cast<const char*>(batch), static_cast<qsizetype>(size)).split('\n');
  for (const QByteArray& line : lines) {
    const QJsonObject o = QJsonDocument::fromJson(line).object();
    render::Ray ray;
    if (!vec3_of(o, "origin", ray.origin) || !vec3_of(o, "direction", ray.direction)) continue;
    const double length = ray.direction.norm();
    // The rays `echo4d ray` answers: a finite, nonzero direction, an origin within the grid
    // limits (recon/grid/limits.h).
    if (!(length > 0) || !std::isfinite(length) ||
        !(ray.origin.cwiseAbs().maxCoeff() <= grid::kMaxCoordinate))
      continue;
    ray.direction /= length;
    check_ray(oracle().rectilinear, ray, tolerance);
    check_ray(oracle().cylindrical, ray, tolerance);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  fuzz::silence_stdout();
  oracle();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  static const std::array<const char*, 4> kTolerances = {"1e-2", "1e-4", "1e-6", "1e-9"};
  static const std::array<const char*, 5> kRules = {"pcb", "trapezoid", "simpson", "power", "auto"};
  const fuzz::CommandInput in = fuzz::split_options(data, size, 3);
  const auto batch = fuzz::write_input("rays.jsonl", in.batch, in.batch_size);
  const methods::MethodInfo& method =
      single_ray_methods()[in.options[0] % single_ray_methods().size()]->info();
  const bool cylindrical = method.grid == methods::GridKind::cylindrical;
  const fuzz::RayVolumes& volumes = fuzz::ray_volumes();
  QStringList args = {
      "ray",
      "--method",
      QString::fromStdString(method.name),
      "--volume",
      QString::fromStdString((cylindrical ? volumes.cylindrical : volumes.rectilinear).string()),
      "--batch",
      QString::fromStdString(batch.string())};
  if (method.certified) args << "--tol" << kTolerances[in.options[1] % kTolerances.size()];
  if (method.name == "cp") args << "--rule" << kRules[in.options[2] % kRules.size()];
  fuzz::run_command(cli::run_ray, args, "ray");
  cross_check(in.batch, in.batch_size, std::stod(kTolerances[in.options[1] % kTolerances.size()]));
  return 0;
}
