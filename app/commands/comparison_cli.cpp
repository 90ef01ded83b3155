#include "app/commands/comparison_cli.h"

#include <algorithm>
#include <cstdio>
#include <set>
#include <sstream>

#include "recon/methods/registry.h"

namespace echo4d::cli {

void add_view_options(CommandLine& cl) {
  cl.option("mode",
            "composite (the emission-absorption model; the default) or mip (maximum-intensity "
            "projection of the speckle-reduced echo: reference cylmip, methods cylmip-steps)",
            "MODE", "composite");
  cl.clip_options();
  cl.option("cut-away",
            "a named cut-away for each phase's camera: none, or open-apex (the half of the heart "
            "nearer the eye removed at the probe axis, the cavity open from base to apex; sets the "
            "clip plane, so not with --clip)",
            "NAME", "none");
  cl.option("pc-step",
            "default step of resample-pc and cylpc, as a fraction of the smallest grid spacing",
            "F", "0.5");
  cl.option("preset", "echo mapping preset: myocardium, translucent or bright", "NAME",
            "myocardium");
  cl.option("mapping",
            "echo mapping overrides 'key=value;...': level, shell, transparency, thickness, "
            "smoothing, ambient, diffuse, specular, shininess, light=x,y,z, lights=object|viewer "
            "(viewer: the light is in the camera's frame, x right, y up, z towards you)",
            "SPEC", "");
  cl.option("camera",
            "camera 'eye=x,y,z;at=x,y,z;up=x,y,z;fov=DEG' or ortho=HEIGHT (see 'echo4d render "
            "--help'); default: a side view of the whole cylinder, apex on top",
            "SPEC", "");
}

void add_comparison_options(CommandLine& cl, const std::string& default_size,
                            const std::string& default_phases) {
  cl.option("size", "image size of every rendering", "WxH", default_size);
  cl.option("phases", "which phases to render: all, or a list like 0,3", "LIST", default_phases);
  cl.option("rel-tol",
            "certified tolerance relative to the reference's brightest pixel (0.002 = half a grey "
            "level)",
            "R", "0.002");
  cl.option("reference",
            "certified reference every method is measured against: resample-cp (certified for "
            "the resampled model), cylaeb or cylcp (certified on the cylindrical grid itself), "
            "with knobs as in --methods",
            "METHOD", "cylcp");
  cl.option("methods",
            "methods besides the reference, comma-separated, from the registry (resample alone "
            "means resample-cp); each may carry knobs after ':' (e.g. cylpc:step=0.25, "
            "cylpc:step=1:cutoff=0.002 (stop a ray once its transparency is below 0.002), "
            "resample-pc:spacing=0.5:step=0.5, splat:overlap=0.4:hierarchical=1, "
            "resample-aeb:rel-tol=0.02; see docs/formats.md). The methods and their knobs:\n" +
                methods::MethodRegistry::builtin().help(methods::GridKind::cylindrical),
            "LIST", "cylaeb,resample-cp,resample-aeb,resample-pc,splat,cylpc");
  add_view_options(cl);
}

app::ComparisonMethod method_spec(const CommandLine& cl, const std::string& text) {
  try {
    return app::parse_comparison_method(text);
  } catch (const InputError& e) {
    throw UsageError(std::string(e.what()) + " (see 'echo4d " + cl.name() + " --help')");
  }
}

void read_view_options(const CommandLine& cl, app::CompareOptions& options) {
  options.mode = cl.choice("mode", {"composite", "mip"});
  options.camera = cl.text("camera");
  options.pc_step = cl.number("pc-step");
  if (!(options.pc_step > 0)) throw UsageError("--pc-step must be > 0, got " + cl.text("pc-step"));
  options.clip = cl.clip_region();
  options.cut_away = cl.choice("cut-away", app::cut_away_names());
  if (options.cut_away != "none" && options.clip.plane)
    throw UsageError("--cut-away " + options.cut_away +
                     " sets the clip plane: give it or --clip, not both");
  try {
    options.mapping = recon::EchoMapping::preset(cl.text("preset"));
    options.mapping.apply(cl.text("mapping"));
  } catch (const InputError& e) {
    throw UsageError(std::string("--preset/--mapping: ") + e.what());
  }
}

std::vector<std::string> method_list(const CommandLine& cl, const std::string& list,
                                     const std::string& mode) {
  std::vector<std::string> specs;
  std::stringstream in(list);
  for (std::string m; std::getline(in, m, ',');) {
    if (method_spec(cl, m).mip() != (mode == "mip"))
      throw UsageError("--methods: " + m + " does not belong to the " + mode +
                       " mode (mip: cylmip, cylmip-steps; composite: the others)");
    specs.push_back(m);
  }
  return specs;
}

void check_cut_away(const CommandLine& cl, const app::CompareOptions& options,
                    const std::vector<std::string>& specs) {
  // (A stand-in plane: what matters here is only whether a cut-away is active.)
  render::ClipRegion checked = options.clip;
  if (options.cut_away != "none") checked.plane = render::ClipPlane{};
  for (const std::string& m : specs) method_spec(cl, m).method->check_clip(checked);
}

app::CompareOptions comparison_options(const CommandLine& cl) {
  app::CompareOptions options;
  const auto size = cl.size2("size");
  options.width = size[0];
  options.height = size[1];
  options.rel_tol = cl.number("rel-tol");
  if (!(options.rel_tol > 0 && options.rel_tol < 1))
    throw UsageError("--rel-tol must be in (0, 1), got " + cl.text("rel-tol"));
  read_view_options(cl, options);
  // Specs are checked here so a typo fails before any rendering.
  const bool mip = options.mode == "mip";
  options.reference = mip && !cl.has("reference") ? "cylmip" : cl.text("reference");
  const app::ComparisonMethod reference = method_spec(cl, options.reference);
  const std::string& ref_name = reference.method->info().name;
  if (mip ? ref_name != "cylmip"
          : !reference.certified() || ref_name == "resample-aeb" || reference.mip())
    throw UsageError("--reference " + options.reference + ": the reference must be " +
                     (mip ? "cylmip in mip mode" : "cylaeb, cylcp or resample-cp"));
  options.methods = method_list(
      cl, mip && !cl.has("methods") ? std::string("cylmip-steps") : cl.required_text("methods"),
      options.mode);
  // A cut-away is checked against every method before anything is rendered.
  std::vector<std::string> all = options.methods;
  all.push_back(options.reference);
  check_cut_away(cl, options, all);
  return options;
}

void print_comparison_table(const std::vector<app::PhaseOutcome>& outcomes) {
  std::printf("%-6s %-28s %9s %12s %12s %12s %12s\n", "phase", "method", "seconds", "max_err_grey",
              "p99_err_grey", "bound_grey", "width_grey");
  for (const auto& p : outcomes)
    for (const auto& m : p.methods) {
      char width[32] = "-";
      if (m.certified) std::snprintf(width, sizeof width, "%.3f", m.certified_width);
      std::printf("%-6d %-28s %9.3f %12.3f %12.3f %12.3f %12s\n", p.phase, m.method.c_str(),
                  m.seconds, m.max_error, m.p99_error, m.max_error_bound, width);
    }
}

std::vector<int> parse_phase_list(const std::string& text, int count) {
  std::vector<int> phases;
  if (text == "all") {
    for (int k = 0; k < count; ++k) phases.push_back(k);
    return phases;
  }
  std::set<int> seen;
  std::stringstream list(text);
  for (std::string item; std::getline(list, item, ',');) {
    long k = 0;
    try {
      k = parse_integer(item, "--phases");
    } catch (const InputError& e) {
      throw UsageError(e.what());
    }
    if (k < 0 || k >= count)
      throw UsageError("--phases: phase " + item + " does not exist (the study has " +
                       std::to_string(count) + " phases, 0.." + std::to_string(count - 1) + ")");
    if (seen.insert(static_cast<int>(k)).second) phases.push_back(static_cast<int>(k));
  }
  if (phases.empty()) throw UsageError("--phases: no phase given");
  return phases;
}

}  // namespace echo4d::cli
