// echo4d demo: the main job of scripts/run.sh. Sorts a raw rotating-probe study (by default the
// bundled sample) into cylindrical volumes, renders its phases with every method that exists and
// writes the side-by-side comparison: a labelled PNG montage, an EXR and PNG per method and phase,
// and report.json / report.csv of time and error against the certified reference.
#include <chrono>
#include <cstdio>
#include <filesystem>

#include "acquisition/sorter.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/comparison_cli.h"
#include "app/pipeline/compare.h"
#include "render/util/atomic_file.h"

namespace echo4d::cli {
namespace fs = std::filesystem;

int run_demo(const QStringList& args) {
  CommandLine cl("demo", "sort the bundled sample study and compare every rendering method");
  cl.option("study", "raw acquisition folder (manifest.csv, probe.json, frames)", "DIR",
            "sample_data/study");
  cl.option("out", "output folder (replaced if it is an earlier demo output)", "DIR", "out/demo");
  add_comparison_options(cl, "160x160", "all");
  if (!cl.parse(args)) return 0;

  const fs::path raw = cl.required_text("study");
  const fs::path out = cl.required_text("out");
  const app::CompareOptions options = comparison_options(cl);
  if (!fs::exists(raw / "manifest.csv"))
    throw InputError(raw.string() + ": not a raw study (no manifest.csv); pass --study DIR");
  const fs::path inputs[] = {raw};
  check_output_apart(out, inputs);
  if (fs::exists(out) && !fs::is_directory(out))
    throw InputError(out.string() + ": exists and is not a folder");
  if (fs::exists(out) && !fs::is_empty(out) && !fs::exists(out / "report.json"))
    throw InputError(out.string() +
                     ": exists and is not an earlier demo output; choose another --out");

  const auto start = std::chrono::steady_clock::now();
  std::vector<app::PhaseOutcome> outcomes;
  // Everything goes to a temporary folder renamed at the end: a failed demo leaves no partial
  // output and an earlier one stays intact.
  fs::create_directories(fs::absolute(out).parent_path());
  write_directory_atomically(out, [&](const fs::path& tmp) {
    std::fprintf(stderr, "demo: sorting %s\n", raw.string().c_str());
    acquisition::SortRequest request;
    request.manifest = raw / "manifest.csv";
    request.probe = raw / "probe.json";
    request.command = {"echo4d", "demo", "--study", raw.string()};
    const acquisition::StudyRecord record = acquisition::sort_study(request, tmp / "study");
    const std::vector<int> phases =
        parse_phase_list(cl.text("phases"), static_cast<int>(record.phases.size()));
    outcomes = app::compare_study(tmp / "study", phases, options, tmp, "demo: rendering phases");
  });
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  print_comparison_table(outcomes);
  std::printf(
      "demo: %zu phases in %.1f s; wrote %s/ (montage.png, report.json, report.csv, "
      "phase_*/ images, study/)\n",
      outcomes.size(), seconds, out.string().c_str());
  return 0;
}

}  // namespace echo4d::cli
