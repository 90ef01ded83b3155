// Fuzz target `ray`: `echo4d ray --batch` on the input's JSON Lines, through every method that
// casts single rays, on the small volumes of fuzz::ray_volumes(). Byte 0 picks the method, byte 1
// the tolerance (certified methods), byte 2 cp's rule; the rest is the batch file. The rays are
// the fuzzed part: far, tangent, grazing and axis-crossing origins and directions, which is where
// the casters' geometry can overflow, hang or certify a wrong interval.
#include <QStringList>
#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "app/cli/commands.h"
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

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  fuzz::silence_stdout();
  fuzz::ray_volumes();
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
  return 0;
}
