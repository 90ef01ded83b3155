// echo4d phantom: write a simulated rotating-probe study of the beating-heart phantom, the raw
// input of `echo4d sort` (frames, manifest, EKG, probe geometry).
#include "acquisition/phantom.h"

#include <QStringList>
#include <cstdio>
#include <filesystem>
#include <string>

#include "acquisition/probe_simulation.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"

namespace echo4d::cli {
namespace {

namespace fs = std::filesystem;

long bounded(const CommandLine& cl, const std::string& name, long low, long high) {
  const long v = cl.integer(name);
  if (v < low || v > high)
    throw UsageError("--" + name + " " + std::to_string(v) + ": must be between " +
                     std::to_string(low) + " and " + std::to_string(high) + "\n(see 'echo4d " +
                     cl.name() + " --help')");
  return v;
}

// "out/study/" and "out/study" are the same folder; the atomic writer needs the latter form (a
// trailing separator would put its temporary folder inside the target).
fs::path normalised_folder(const std::string& text) {
  fs::path p = fs::path(text).lexically_normal();
  if (p.filename().empty() && p.has_parent_path()) p = p.parent_path();
  return p;
}

bool is_nonempty_folder(const fs::path& p) {
  return fs::is_directory(p) && fs::directory_iterator(p) != fs::directory_iterator();
}

}  // namespace

int run_phantom(const QStringList& args) {
  CommandLine cl("phantom", "write a simulated rotating-probe study of a beating-heart phantom");
  cl.option("out", "the study folder to write (frames/, manifest.csv, ekg.csv, probe.json)", "DIR");
  cl.option("size", "square slice size in pixels, default 512 (the image always covers 115.2 mm)",
            "N", "512");
  cl.option("angles", "rotation angles of the scan plane, uniform over 180 degrees (default 62)",
            "A", "62");
  cl.option("phases", "EKG phases per heart beat (default 15)", "P", "15");
  cl.option("seed", "speckle and heart-rate-variability seed, default 1 (same seed, same bytes)",
            "N", "1");
  cl.option("arrhythmia",
            "add beat-to-beat variability and one premature beat with a compensatory pause");
  cl.option("force", "replace DIR if it already exists and is not empty");
  if (!cl.parse(args)) return 0;

  const fs::path out = normalised_folder(cl.required_text("out"));
  acquisition::AcquisitionOptions options;
  options.image_size = static_cast<int>(bounded(cl, "size", 16, 8192));
  options.angles = static_cast<int>(bounded(cl, "angles", 2, 3600));
  options.phases = static_cast<int>(bounded(cl, "phases", 1, 1000));
  options.seed = static_cast<std::uint64_t>(bounded(cl, "seed", 0, 0x7FFFFFFFFFFFFFFFL));
  options.arrhythmia = cl.has("arrhythmia");

  if (fs::exists(out) && !fs::is_directory(out))
    throw UsageError("--out " + out.string() + ": exists and is not a folder");
  if (is_nonempty_folder(out) && !cl.has("force"))
    throw UsageError("--out " + out.string() +
                     ": folder exists and is not empty (give --force to replace it)");

  acquisition::write_phantom_study(out, acquisition::Phantom(), options);
  std::printf("echo4d phantom: wrote %d frames (%d angles x %d phases, %dx%d pixels%s) to %s\n",
              options.angles * options.phases, options.angles, options.phases, options.image_size,
              options.image_size, options.arrhythmia ? ", with arrhythmia" : "",
              out.string().c_str());
  return 0;
}

}  // namespace echo4d::cli
