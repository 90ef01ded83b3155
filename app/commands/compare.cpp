// echo4d compare: render phases of a sorted study by several methods and measure each against a
// certified reference (app/pipeline/compare.h). The demo is sort + this.
#include "app/pipeline/compare.h"

#include <cstdio>
#include <filesystem>

#include "acquisition/study.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/comparison_cli.h"
#include "render/util/atomic_file.h"

namespace echo4d::cli {
namespace fs = std::filesystem;

int run_compare(const QStringList& args) {
  CommandLine cl("compare",
                 "render phases of a sorted study by several methods, each against a certified "
                 "reference: EXR + PNG per method, montage, report.json/csv");
  cl.option("study", "sorted study folder (from 'echo4d sort')", "DIR");
  cl.option("phase", "the phase to render (default 0)", "K", "");
  cl.option("all-phases", "render the whole cardiac cycle");
  cl.option("out", "output folder (must not exist, or be an earlier compare/demo output)", "DIR");
  add_comparison_options(cl, "256x256", "");
  if (!cl.parse(args)) return 0;

  const fs::path study_dir = cl.required_text("study");
  const fs::path out = cl.required_text("out");
  const app::CompareOptions options = comparison_options(cl);
  // Read the study first: a bad study fails before anything is rendered or written.
  const acquisition::Study study = acquisition::read_study(study_dir);
  const int count = static_cast<int>(study.record.phases.size());
  std::string which = cl.has("all-phases") ? "all" : "0";
  if (cl.has("phase") && cl.has("all-phases"))
    throw UsageError("--phase and --all-phases exclude each other");
  if (cl.has("phase")) which = cl.text("phase");
  if (cl.has("phases")) {
    if (cl.has("phase") || cl.has("all-phases"))
      throw UsageError("--phases excludes --phase and --all-phases");
    which = cl.text("phases");
  }
  const std::vector<int> phases = parse_phase_list(which, count);
  const fs::path inputs[] = {study_dir};
  check_output_apart(out, inputs);
  if (fs::exists(out) &&
      (!fs::is_directory(out) || (!fs::is_empty(out) && !fs::exists(out / "report.json"))))
    throw InputError(out.string() + ": exists and is not an earlier comparison output");

  std::vector<app::PhaseOutcome> outcomes;
  fs::create_directories(fs::absolute(out).parent_path());
  write_directory_atomically(out, [&](const fs::path& tmp) {
    outcomes = app::compare_study(study_dir, phases, options, tmp, "compare: rendering phases");
  });
  print_comparison_table(outcomes);
  std::printf("compare: wrote %s/ (montage.png, report.json, report.csv, phase_*/ images)\n",
              out.string().c_str());
  return 0;
}

}  // namespace echo4d::cli
