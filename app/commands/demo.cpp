// echo4d demo: the main job of scripts/run.sh. Sorts a raw rotating-probe study (by default the
// bundled sample) into cylindrical volumes, renders its phases with every method that exists and
// writes the side-by-side comparison: a labelled PNG montage, an EXR and PNG per method and phase,
// and report.json / report.csv of time and error against the certified reference.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <algorithm>
#include <set>
#include <sstream>

#include "acquisition/sorter.h"
#include "acquisition/study.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/pipeline/compare.h"
#include "render/util/atomic_file.h"
#include "render/util/progress.h"

namespace echo4d::cli {
namespace fs = std::filesystem;

namespace {

std::vector<int> parse_phase_list(const std::string& text, int count) {
  std::vector<int> phases;
  if (text == "all") {
    for (int k = 0; k < count; ++k) phases.push_back(k);
    return phases;
  }
  std::set<int> seen;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t comma = text.find(',', start);
    const std::string item = text.substr(start, comma == std::string::npos ? std::string::npos
                                                                            : comma - start);
    const long k = parse_integer(item, "--phases");
    if (k < 0 || k >= count)
      throw UsageError("--phases: phase " + item + " does not exist (the study has " +
                       std::to_string(count) + " phases, 0.." + std::to_string(count - 1) + ")");
    if (seen.insert(static_cast<int>(k)).second) phases.push_back(static_cast<int>(k));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return phases;
}

}  // namespace

int run_demo(const QStringList& args) {
  CommandLine cl("demo", "sort the bundled sample study and compare every rendering method");
  cl.option("study", "raw acquisition folder (manifest.csv, probe.json, frames)", "DIR",
            "sample_data/study");
  cl.option("out", "output folder (replaced if it is an earlier demo output)", "DIR", "out/demo");
  cl.option("size", "image size of every rendering", "WxH", "160x160");
  cl.option("phases", "which phases to render: all, or a list like 0,3", "LIST", "all");
  cl.option("rel-tol",
            "certified reference tolerance relative to its brightest pixel (0.002 = half a grey "
            "level)",
            "R", "0.002");
  cl.option("reference",
            "certified reference every method is measured against: resample-cp (fast; certified "
            "for the resampled model) or cylcp (certified on the cylindrical grid itself; slow)",
            "METHOD", "resample-cp");
  cl.option("methods", "methods besides the reference, comma-separated, from: "
            "resample-cp,resample-aeb,resample-pc,splat,cylpc,cylcp", "LIST",
            "resample-aeb,resample-pc,splat,cylpc");
  cl.option("camera", "camera (see 'echo4d render --help'); default: side view, apex on top",
            "SPEC", "");
  if (!cl.parse(args)) return 0;

  const fs::path raw = cl.required_text("study");
  const fs::path out = cl.required_text("out");
  app::CompareOptions options;
  const auto size = cl.size2("size");
  options.width = size[0];
  options.height = size[1];
  options.rel_tol = cl.number("rel-tol");
  if (!(options.rel_tol > 0 && options.rel_tol < 1))
    throw UsageError("--rel-tol must be in (0, 1), got " + cl.text("rel-tol"));
  options.camera = cl.text("camera");
  options.reference = cl.choice("reference", {"resample-cp", "cylcp"});
  options.methods.clear();
  {
    std::stringstream list(cl.required_text("methods"));
    for (std::string m; std::getline(list, m, ',');) {
      const auto& known = app::known_methods();
      if (std::find(known.begin(), known.end(), m) == known.end())
        throw UsageError("--methods: unknown method '" + m + "' (see 'echo4d demo --help')");
      options.methods.push_back(m);
    }
  }
  if (!fs::exists(raw / "manifest.csv"))
    throw InputError(raw.string() + ": not a raw study (no manifest.csv); pass --study DIR");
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
    acquisition::sort_study(request, tmp / "study");
    const acquisition::Study study = acquisition::read_study(tmp / "study");
    const std::vector<int> phases =
        parse_phase_list(cl.text("phases"), static_cast<int>(study.record.phases.size()));

    Progress progress("demo: rendering phases", phases.size());
    for (int k : phases) {
      const grid::CylindricalNrrd phase = acquisition::load_phase(study, k);
      outcomes.push_back(app::compare_phase(phase.volume, k, options));
      app::write_phase_images(tmp, outcomes.back());
      progress.advance();
    }
    progress.finish();
    app::write_comparison_montage(tmp / "montage.png", outcomes);
    app::write_report(tmp, outcomes, options);
  });
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();

  std::printf("%-6s %-14s %9s %12s %12s %12s\n", "phase", "method", "seconds", "max_err_grey",
              "p99_err_grey", "bound_grey");
  for (const auto& p : outcomes)
    for (const auto& m : p.methods)
      std::printf("%-6d %-14s %9.3f %12.3f %12.3f %12.3f\n", p.phase, m.method.c_str(), m.seconds,
                  m.max_error, m.p99_error, m.max_error_bound);
  std::printf("demo: %zu phases in %.1f s; wrote %s/ (montage.png, report.json, report.csv, "
              "phase_*/ images, study/)\n",
              outcomes.size(), seconds, out.string().c_str());
  return 0;
}

}  // namespace echo4d::cli
