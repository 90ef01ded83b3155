// How promptly each registered method stops when its render is cancelled (issue 14: "a cancelled
// render of each method returns within 100 ms at 512×512"). For every method of the registry: a
// 512×512 render of the cyl_bench shell scene (cylindrical methods; MIP methods on its MIP
// volume) or of the CT-like phantom (rectilinear methods) is started, the token is set from the
// progress callback once half the rows are done, and the time from setting it to the render's
// return (render::Cancelled) is measured; also the full render's time, for scale. Medians over
// --reps runs, one JSON object per method on stdout. A script, not a timed test: run it on an
// idle machine (docs/results/architecture.md).
//   cancel_bench [--reps N]
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "bench/cyl_scene.h"
#include "recon/cylindrical/cyl_mip.h"
#include "recon/methods/registry.h"
#include "tests/support/synthetic_volumes.h"

namespace {

using Clock = std::chrono::steady_clock;
using namespace echo4d;

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0 : v[v.size() / 2];
}

}  // namespace

int main(int argc, char** argv) {
  int reps = 5;
  for (int a = 1; a + 1 < argc; ++a)
    if (std::strcmp(argv[a], "--reps") == 0) reps = std::max(1, std::atoi(argv[a + 1]));
  const auto shell = bench::make_shell_scene(64, 128, 124);
  // MIP projects echo intensity: the shell's mapped absorption stands in for it (any
  // non-negative field serves a latency measurement).
  grid::CylindricalVolume echo(shell->mapped.grid(), {"intensity"});
  {
    const int fs = shell->mapped.field_index("absorption");
    const auto& g = shell->mapped.grid();
    for (int k = 0; k < g.nphi; ++k)
      for (int j = 0; j < g.ny; ++j)
        for (int i = 0; i < g.nr; ++i)
          echo.at(0, i, j, k) = std::min(1.0f, shell->mapped.at(fs, i, j, k));
    for (auto& c : echo.coverage()) c = grid::kMeasured;
  }
  const grid::CylindricalVolume mip = recon::mip_volume(echo, recon::EchoMapping{});
  const grid::RectVolume ct = recon::ct_phantom();
  const methods::Scene cyl_scene(shell->mapped), mip_scene(mip), rect_scene(ct);
  const int size = 512;
  std::printf("[\n");
  bool first = true;
  for (const methods::Method* m : methods::MethodRegistry::builtin().methods()) {
    const methods::MethodInfo& info = m->info();
    const methods::Scene& scene = info.grid == methods::GridKind::rectilinear ? rect_scene
                                  : info.mode == methods::Mode::mip           ? mip_scene
                                                                              : cyl_scene;
    const auto prepared = m->prepare(scene, m->parse(info.name), methods::MethodDefaults{});
    const render::Camera camera = info.grid == methods::GridKind::rectilinear
                                      ? render::Camera::parse("", scene.bounds(), 1.0)
                                      : shell->camera;
    methods::RenderRequest request(camera, size, size);
    if (info.certified) request.tolerance = m->anchor_tolerance(*prepared, request, 0.002);
    std::vector<double> full, latency;
    for (int r = 0; r < reps; ++r) {
      auto start = Clock::now();
      m->render(*prepared, request);
      full.push_back(std::chrono::duration<double>(Clock::now() - start).count());
      render::CancelToken token;
      methods::RenderRequest cancelled = request;
      cancelled.control.cancel = &token;
      Clock::time_point set_at{};
      cancelled.control.progress = [&](std::size_t done, std::size_t total) {
        if (!token.cancelled() && 2 * done >= total) {
          set_at = Clock::now();
          token.cancel();
        }
      };
      bool threw = false;
      try {
        m->render(*prepared, cancelled);
      } catch (const render::Cancelled&) {
        threw = true;
      }
      if (threw) latency.push_back(std::chrono::duration<double>(Clock::now() - set_at).count());
    }
    std::printf(
        "%s  {\"method\": \"%s\", \"size\": %d, \"threads\": %d, \"render_ms\": %.2f, "
        "\"cancel_latency_ms\": %.2f, \"cancelled_runs\": %zu, \"runs\": %d}",
        first ? "" : ",\n", info.name.c_str(), size, omp_get_max_threads(), 1e3 * median(full),
        1e3 * median(latency), latency.size(), reps);
    std::fflush(stdout);
    first = false;
  }
  std::printf("\n]\n");
  return 0;
}
