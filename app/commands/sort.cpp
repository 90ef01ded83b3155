// echo4d sort: digitized EKG-gated slices -> one cylindrical volume per cardiac phase (a study).
#include <QStringList>
#include <cstdio>
#include <string>

#include "acquisition/sorter.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"

namespace echo4d::cli {
namespace {

// "0.2" or "20%".
double fraction(const CommandLine& cl, const std::string& name) {
  std::string text = cl.required_text(name);
  const bool percent = !text.empty() && text.back() == '%';
  if (percent) text.pop_back();
  try {
    const double v = parse_double(text, "--" + name);
    return percent ? v / 100.0 : v;
  } catch (const InputError& e) {
    throw UsageError(std::string(e.what()) + "\n(see 'echo4d " + cl.name() + " --help')");
  }
}

}  // namespace

int run_sort(const QStringList& args) {
  CommandLine cl("sort", "sort digitized EKG-gated slices into one cylindrical volume per phase");
  cl.option("manifest", "manifest.csv listing the frames: file, frame, angle_deg, phase or time_s",
            "M.csv");
  cl.option("probe", "probe.json: image geometry of the probe (spacing, axis, sector)",
            "probe.json");
  cl.option("out", "the study folder to write (replaced atomically if it is an earlier study)",
            "STUDY_DIR");
  cl.option("allow-gaps",
            "fill (angle, phase) cells without a usable frame from the neighbouring angles of the "
            "same phase (marked 2 in the coverage mask) instead of failing");
  cl.option("duplicates", "several frames for one (angle, phase): error (default), first or mean",
            "POLICY", "error");
  cl.option("ekg", "ekg.csv (column r_peak_s): gate the manifest's time_s into phases", "ekg.csv");
  cl.option("phases", "number of EKG phases per beat (with --ekg)", "P");
  cl.option("interval-s", "time between EKG phases in seconds (with --ekg)", "D");
  cl.option("arrhythmia-tolerance",
            "with --ekg: reject beats whose R-R interval is off the median by more than this "
            "fraction, e.g. 0.2 or 20% (default)",
            "F", "0.2");
  cl.option("max-angle-irregularity",
            "largest deviation of an angle from the uniform grid, as a fraction of the angle "
            "spacing, that is resampled in phi (with a warning) rather than refused; default 0.25",
            "F", "0.25");
  cl.option("encoding", "NRRD data encoding: raw (default, fastest) or gzip", "ENC", "raw");
  if (!cl.parse(args)) return 0;

  acquisition::SortRequest req;
  req.manifest = cl.required_text("manifest");
  req.probe = cl.required_text("probe");
  const std::string out = cl.required_text("out");
  req.allow_gaps = cl.has("allow-gaps");
  req.duplicates =
      acquisition::parse_duplicate_policy(cl.choice("duplicates", {"error", "first", "mean"}));
  if (cl.has("ekg")) {
    req.ekg = cl.required_text("ekg");
    const long phases = cl.integer("phases");
    if (phases < 1 || phases > acquisition::kMaxPhases)
      throw UsageError("--phases must be in 1.." + std::to_string(acquisition::kMaxPhases) +
                       ", got " + std::to_string(phases));
    req.gating.phases = static_cast<int>(phases);
    req.gating.interval_s = cl.number("interval-s");
    req.gating.arrhythmia_tolerance = fraction(cl, "arrhythmia-tolerance");
  } else if (cl.has("phases") || cl.has("interval-s") || cl.has("arrhythmia-tolerance")) {
    throw UsageError(
        "--phases, --interval-s and --arrhythmia-tolerance gate frame times with an "
        "EKG: give --ekg too (without it, phases come from the manifest's phase "
        "column)\n(see 'echo4d sort --help')");
  }
  req.max_angle_irregularity = fraction(cl, "max-angle-irregularity");
  req.encoding = grid::parse_nrrd_encoding(cl.choice("encoding", {"raw", "gzip"}));
  req.command.push_back("echo4d");
  for (const auto& a : args) req.command.push_back(a.toStdString());

  const acquisition::StudyRecord r = acquisition::sort_study(req, out);
  for (const auto& w : r.qc.warnings) std::fprintf(stderr, "echo4d sort: warning: %s\n", w.c_str());
  const grid::CylindricalGrid& g = r.grid;
  std::printf(
      "echo4d sort: %d of %d frames sorted into %zu phases of %d x %d x %d (r, y, phi) samples "
      "(dr %.4g mm, dy %.4g mm, %d angles); %zu rejected, %zu duplicates, %zu gaps%s -> %s\n",
      r.qc.frames_used, r.qc.frames_listed, r.phases.size(), g.nr, g.ny, g.nphi, g.dr, g.dy,
      g.nphi / 2, r.qc.rejected.size(), r.qc.duplicates.size(), r.qc.gaps.size(),
      r.qc.gaps.empty() ? "" : " (filled)", out.c_str());
  return 0;
}

}  // namespace echo4d::cli
