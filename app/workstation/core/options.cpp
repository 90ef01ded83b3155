#include "app/workstation/core/options.h"

#include <sstream>

#include "app/cli/command_line.h"
#include "app/workstation/core/view_render.h"

namespace echo4d::workstation {
namespace fs = std::filesystem;

fs::path sample_study_path() {
  // build/bin/echo4d-workstation -> sample_data/study of the tree it was built from.
  std::error_code error;
  const fs::path exe = fs::read_symlink("/proc/self/exe", error);
  const fs::path beside = exe.parent_path() / "../../sample_data/study";
  if (!error && fs::exists(beside / "manifest.csv")) return fs::weakly_canonical(beside);
  return fs::path(ECHO4D_SOURCE_DIR) / "sample_data" / "study";
}

std::optional<WorkstationOptions> parse_workstation_options(const QStringList& args) {
  cli::CommandLine cl("",
                      "the echo4d workstation: open a study, play the heart cycle, compare "
                      "rendering methods side by side",
                      "echo4d-workstation");
  cl.positional("PATH",
                "a sorted study folder, a raw acquisition folder (manifest.csv), a cylindrical "
                ".nrrd or a .vti volume; default: the bundled sample study");
  cl.option("methods",
            "the panels' methods, comma-separated registry specs (e.g. cylcp,splat or "
            "cylpc:step=0.25,cylaeb); see 'echo4d compare --help' for the knobs",
            "LIST");
  cl.option("phase", "the phase shown first", "K");
  cl.option("size", "render every panel at this size (default: the panel's size on screen)", "WxH");
  cl.option("camera", "the camera, as 'echo4d compare --camera' takes it (View > Copy camera)",
            "SPEC");
  cl.option("layout", "panels: 1x1, 1x2 or 2x2", "LAYOUT");
  cl.option("preset", "echo mapping preset: myocardium, translucent or bright", "NAME");
  cl.option("mapping", "echo mapping overrides, as 'echo4d compare --mapping'", "SPEC");
  cl.option("mip", "start in maximum-intensity projection mode");
  // The names and the text `echo4d render` takes (CommandLine::clip_region reads both).
  cl.option("crop",
            "start with this cut-away crop box (world frame, mm; closed, min <= max per axis), "
            "clamped to the volume; panels whose method has no cut-away support say so",
            "xmin,xmax,ymin,ymax,zmin,zmax");
  cl.option("clip", "start with this cut-away clip plane: keep n.x <= d (world frame, mm)",
            "nx,ny,nz,d");
  cl.option("error-view",
            "panels (1-4) that open in the error view: PANEL shows the width (upper - lower) of "
            "a certified method and |this - reference| otherwise, PANEL:width or "
            "PANEL:difference says which; in grey levels of the reference, with a colour bar",
            "PANEL[:width|difference],...");
  cl.option("reference",
            "the panel (1-4) the errors are measured against and whose brightest pixel is white "
            "(default: the first panel showing a certified method)",
            "PANEL");
  cl.option("screenshot",
            "wait until every panel is final, write a PNG of the whole window and exit",
            "FILE.png");
  cl.option("export-layout",
            "wait until every panel is final, write the panels' images side by side (labelled) "
            "and exit",
            "FILE.png");
  cl.option("benchmark",
            "measure in the real window and print JSON, then exit: playback (2 panels at "
            "512x512 from the cache at 30 fps for 10 cycles), orbit (previews during a scripted "
            "360 degree orbit, 2 panels at 256x256) or cycle (every phase at final quality, "
            "cylcp and cylpc at 256x256); --size and --methods override those defaults",
            "playback|orbit|cycle");
  cl.option("no-settings", "neither read nor write the saved settings (scripted runs, tests)");
  cl.option("timeout", "automation modes: exit 1 if not done after this many seconds", "S", "600");
  if (!cl.parse(args)) return std::nullopt;

  WorkstationOptions o;
  const std::vector<std::string> positional = cl.positional_arguments();
  o.path = positional.empty() ? sample_study_path() : fs::path(positional.front());
  if (cl.has("methods")) {
    std::stringstream list(cl.required_text("methods"));
    for (std::string m; std::getline(list, m, ',');)
      if (!m.empty()) o.methods.push_back(m);
    if (o.methods.empty() || o.methods.size() > 4)
      throw cli::UsageError(
          "--methods: 1 to 4 specs, one per panel\n(see 'echo4d-workstation "
          "--help')");
  }
  if (cl.has("phase")) {
    const long k = cl.integer("phase");
    if (k < 0) throw cli::UsageError("--phase must be >= 0\n(see 'echo4d-workstation --help')");
    o.phase = static_cast<int>(k);
  }
  if (cl.has("size")) o.size = cl.size2("size");
  o.camera = cl.text("camera");
  if (cl.has("layout")) o.layout = cl.choice("layout", {"1x1", "1x2", "2x2"});
  if (cl.has("preset") || cl.has("mapping")) {
    try {
      recon::EchoMapping m =
          recon::EchoMapping::preset(cl.has("preset") ? cl.text("preset") : "myocardium");
      m.apply(cl.text("mapping"));
      o.mapping = m;
    } catch (const InputError& e) {
      throw cli::UsageError(std::string("--preset/--mapping: ") + e.what() +
                            "\n(see 'echo4d-workstation --help')");
    }
  }
  o.mip = cl.has("mip");
  o.clip = cl.clip_region();
  const auto panel_number = [](const std::string& flag, const std::string& text) {
    if (text.size() != 1 || text[0] < '1' || text[0] > '4')
      throw cli::UsageError("--" + flag + " " + text +
                            ": a panel number, 1 to 4\n(see 'echo4d-workstation --help')");
    return text[0] - '1';
  };
  if (cl.has("error-view")) {
    std::stringstream list(cl.required_text("error-view"));
    for (std::string item; std::getline(list, item, ',');) {
      const std::size_t colon = item.find(':');
      std::optional<PanelView> kind;
      if (colon != std::string::npos) {
        const std::string name = item.substr(colon + 1);
        if (name == "width")
          kind = PanelView::width;
        else if (name == "difference")
          kind = PanelView::difference;
        else
          throw cli::UsageError("--error-view " + item +
                                ": the kind is width or difference\n(see 'echo4d-workstation "
                                "--help')");
      }
      o.error_views.emplace_back(panel_number("error-view", item.substr(0, colon)), kind);
    }
  }
  if (cl.has("reference")) o.reference = panel_number("reference", cl.required_text("reference"));
  // With the layout known now (--layout, or one panel per --methods spec), a panel outside it
  // is refused before any window (else the window checks against its saved layout).
  const int panels = o.layout                ? (*o.layout == "1x1"   ? 1
                                                : *o.layout == "1x2" ? 2
                                                                     : 4)
                     : o.methods.empty()     ? 4
                     : o.methods.size() == 1 ? 1
                     : o.methods.size() == 2 ? 2
                                             : 4;
  for (const auto& [panel, kind] : o.error_views)
    if (panel >= panels)
      throw cli::UsageError("--error-view: panel " + std::to_string(panel + 1) +
                            ", but the layout has " + std::to_string(panels) +
                            "\n(see 'echo4d-workstation --help')");
  if (o.reference && *o.reference >= panels)
    throw cli::UsageError("--reference: panel " + std::to_string(*o.reference + 1) +
                          ", but the layout has " + std::to_string(panels) +
                          "\n(see 'echo4d-workstation --help')");
  if (cl.has("screenshot")) o.screenshot = cl.required_text("screenshot");
  if (cl.has("export-layout")) o.export_layout = cl.required_text("export-layout");
  for (const auto& out : {o.screenshot, o.export_layout})
    if (out && out->extension() != ".png")
      throw cli::UsageError(out->string() +
                            ": must end in .png\n(see 'echo4d-workstation --help')");
  if (cl.has("benchmark")) {
    o.benchmark = cl.choice("benchmark", {"playback", "orbit", "cycle"});
    if (!o.size) o.size = *o.benchmark == "playback" ? std::array{512, 512} : std::array{256, 256};
    if (o.methods.empty())
      o.methods = *o.benchmark == "cycle" ? std::vector<std::string>{"cylcp", "cylpc"}
                                          : std::vector<std::string>{"cylcp", "splat"};
  }
  if ((o.screenshot ? 1 : 0) + (o.export_layout ? 1 : 0) + (o.benchmark ? 1 : 0) > 1)
    throw cli::UsageError(
        "--screenshot, --export-layout and --benchmark exclude each other\n(see "
        "'echo4d-workstation --help')");
  o.use_settings = !cl.has("no-settings") && !o.screenshot && !o.export_layout && !o.benchmark;
  o.timeout_s = cl.number("timeout");
  if (!(o.timeout_s > 0))
    throw cli::UsageError("--timeout must be > 0\n(see 'echo4d-workstation --help')");
  return o;
}

void check_methods(const WorkstationOptions& options, bool rectilinear) {
  for (const std::string& m : options.methods) {
    try {
      (void)parse_view_method(
          m, rectilinear ? methods::GridKind::rectilinear : methods::GridKind::cylindrical,
          options.mip);
    } catch (const InputError& e) {
      throw cli::UsageError(std::string("--methods: ") + e.what() +
                            "\n(see 'echo4d-workstation --help')");
    }
  }
}

}  // namespace echo4d::workstation
