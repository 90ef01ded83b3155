#include <array>

#include "app/cli/commands.h"

namespace echo4d::cli {

std::span<const Command> commands() {
  static const std::array table{
      Command{"phantom", "write a simulated rotating-probe study of a beating-heart phantom",
              run_phantom},
      Command{"sort", "sort EKG-gated slices into one cylindrical volume per cardiac phase",
              run_sort},
      Command{"export", "write a sorted study as a ParaView time series (.pvd + .vts)", run_export},
      Command{"compare",
              "render phases of a sorted study by several methods against a certified reference",
              run_compare},
      Command{"movie", "a video of the cardiac cycle of a sorted study, one frame per phase",
              run_movie},
      Command{"demo", "sort the bundled sample study and compare every rendering method", run_demo},
      Command{"integrate", "certified bounds of one-cell volume rendering integrals (JSON lines)",
              run_integrate},
      Command{"ray", "integrals along rays through a .vti or cylindrical .nrrd volume, JSON lines",
              run_ray},
      Command{"render", "render a .vti volume to EXR/PNG: certified per pixel (cp, aeb, ftb) or pc",
              run_render},
      Command{"slice", "one slice plane (MPR) through a phase of a study, with no data marked",
              run_slice},
      Command{"volumes", "cavity volume of every phase of a study, EDV, ESV and ejection fraction",
              run_volumes},
  };
  return table;
}

}  // namespace echo4d::cli
