// echo4d render: an image of a .vti volume, certified (cp: every pixel's interval at most the
// tolerance wide, EXR layers estimate/lower/upper/error) or plain (pc).
#include <QStringList>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>

#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "recon/grid/rect_volume.h"
#include "recon/methods/registry.h"
#include "render/camera.h"
#include "render/image_io.h"
#include "render/util/progress.h"

namespace echo4d::cli {

// The most passes --progressive writes (one image file each).
constexpr int kMaxProgressivePasses = 64;
namespace {

constexpr const char* kCameraHelp =
    "camera as ';'-separated key=value pairs: eye=x,y,z at=x,y,z up=x,y,z (world "
    "coordinates) and either fov=DEGREES (perspective, vertical field of view) or ortho=HEIGHT "
    "(orthographic, world height of the view; rays start on the plane through eye). Keys left "
    "out keep the default view: looking along -z at the volume's centre from the +z side, up "
    "+y, fov=30, far enough that the whole box is in the picture. Example: "
    "\"eye=100,50,300;at=96,56,36;up=0,1,0;fov=25\"";

constexpr const char* kRelTolHelp =
    "cp: tolerance relative to the brightest pixel, e.g. 0.002 = half a grey level (0.5/255) of "
    "a display scaled to the brightest pixel. How: a cheap pc pass at one grid spacing finds "
    "the likely brightest pixels, cp at 1% certifies a lower bound L of their intensity, and "
    "the image is certified to the absolute tolerance R*L. Since L <= the true brightest "
    "intensity, the tolerance is never looser than asked";

std::string seconds_since(std::chrono::steady_clock::time_point start) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.2f s",
                std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count());
  return buf;
}

}  // namespace

int run_render(const QStringList& args) {
  CommandLine cl("render", "render an image of a .vti volume (certified cp, or pc)");
  cl.option("volume", "VTK XML ImageData with point arrays 'absorption' and 'emission' (trilinear)",
            "V.vti");
  const methods::MethodRegistry& registry = methods::MethodRegistry::builtin();
  const std::vector<std::string> names =
      registry.names(methods::GridKind::rectilinear, methods::Mode::composite);
  std::string choices;
  for (const std::string& n : names) choices += (choices.empty() ? "" : "|") + n;
  cl.option("method",
            "the rendering method (certified ones take --tol or --rel-tol, uncertified ones "
            "--step; the registry's rectilinear methods):\n" +
                registry.help(methods::GridKind::rectilinear),
            choices);
  cl.option("tol", "cp: absolute tolerance of every pixel's intensity interval (> 0)", "T");
  cl.option("rel-tol", kRelTolHelp, "R");
  cl.option("step", "pc: world step length (> 0; default half the smallest grid spacing)", "S");
  cl.option("rule", "cp: the rule for each cell segment", "pcb|trapezoid|simpson|power|auto",
            "auto");
  cl.option("camera", kCameraHelp, "CAMERA", "");
  cl.option("size", "image size in pixels (default 512x512)", "WxH", "512x512");
  cl.option("out",
            "output image: .exr (float layers estimate, lower, upper, error = upper - lower for "
            "cp; estimate, transparency for pc) or .png (8-bit estimate scaled to the brightest "
            "pixel, or to --png-scale)",
            "IMAGE.exr|.png");
  cl.option("png-scale", "PNG only: the intensity shown as white (default: the brightest pixel)",
            "S");
  cl.option("progressive",
            "aeb with --rel-tol only: refine the whole image in passes (the interactive preview): "
            "pass 0 certifies every pixel to --start-rel-tol of the brightest pixel, each later "
            "pass divides the tolerance by --factor and refines only the pixels still too wide, "
            "down to --rel-tol. Every pass's certified image is written next to --out as "
            "NAME.passK.EXT (K = 0, 1, ...); --out gets the last");
  cl.option("start-rel-tol", "--progressive: the first pass's relative tolerance", "R0", "1");
  cl.option("factor", "--progressive: tolerance divisor between passes (> 1)", "F", "4");
  cl.clip_options();
  if (!cl.parse(args)) return 0;
  const auto usage = [&](const std::string& message) {
    throw UsageError(message + "\n(see 'echo4d render --help')");
  };

  const std::string method_name = cl.choice("method", names);
  const methods::Method& method = *registry.find(method_name);
  const bool cp = method.info().certified;
  const render::ClipRegion clip = cl.clip_region();
  try {
    method.check_clip(clip);
  } catch (const InputError& e) {
    usage(e.what());
  }
  const std::filesystem::path out = cl.required_text("out");
  {
    const std::string ext = out.extension().string();
    if (ext != ".exr" && ext != ".png") usage("--out must end in .exr or .png");
  }
  const auto size = cl.size2("size");
  std::optional<double> png_scale;
  if (cl.has("png-scale")) {
    png_scale = cl.number("png-scale");
    if (!(*png_scale > 0)) usage("--png-scale must be > 0");
  }
  if (cp) {
    if (cl.has("step")) usage("--step applies to --method pc; cp chooses its own steps");
    if (cl.has("tol") == cl.has("rel-tol")) usage("cp needs exactly one of --tol and --rel-tol");
  } else {
    if (cl.has("tol") || cl.has("rel-tol"))
      usage("--tol/--rel-tol apply to --method cp; pc is uncertified (use --step)");
    if (cl.has("rule")) usage("--rule applies to --method cp");
  }
  const bool progressive = cl.has("progressive");
  if (progressive && (!method.info().progressive || !cl.has("rel-tol")))
    usage("--progressive needs --method aeb and --rel-tol");
  if (!progressive && (cl.has("start-rel-tol") || cl.has("factor")))
    usage("--start-rel-tol and --factor apply to --progressive");
  const render::Rule rule = render::parse_rule(cl.text("rule"));
  double tolerance = 0, relative = 0;
  if (cp && cl.has("tol")) {
    tolerance = cl.number("tol");
    if (!(tolerance > 0)) usage("--tol must be > 0");
  }
  if (cp && cl.has("rel-tol")) {
    relative = cl.number("rel-tol");
    if (!(relative > 0)) usage("--rel-tol must be > 0");
  }

  double start_relative = 0, factor = 0;
  if (progressive) {
    start_relative = cl.number("start-rel-tol");
    factor = cl.number("factor");
    if (!(start_relative >= relative)) usage("--start-rel-tol must be >= --rel-tol");
    if (!(factor > 1)) usage("--factor must be > 1");
    // Each pass writes an image: a factor barely above 1 would write until the disk is full.
    const double passes = 1 + std::ceil(std::log(start_relative / relative) / std::log(factor));
    if (!(passes <= kMaxProgressivePasses))
      usage("--factor " + cl.text("factor") + " from --start-rel-tol " + cl.text("start-rel-tol") +
            " to --rel-tol " + cl.text("rel-tol") + " takes " +
            std::to_string(static_cast<long long>(std::min(passes, 1e18))) + " passes, more than " +
            std::to_string(kMaxProgressivePasses) + " (choose a larger --factor)");
  }

  const grid::RectVolume volume = grid::read_vti(cl.required_text("volume"));
  const render::Camera camera = render::Camera::parse(cl.text("camera"), volume.bounds(),
                                                      static_cast<double>(size[0]) / size[1]);
  const auto start = std::chrono::steady_clock::now();
  const methods::Scene scene(volume);
  methods::MethodSpec spec;
  spec.family = spec.text = method_name;
  if (!cp) {
    const double step = cl.has("step") ? cl.number("step") : 0.5 * volume.spacing().minCoeff();
    if (!(step > 0)) usage("--step must be > 0");
    spec.knobs.emplace_back("step", step);
  }
  const std::unique_ptr<methods::Prepared> prepared =
      method.prepare(scene, spec, methods::MethodDefaults{});
  if (prepared->seconds > 0.05)
    std::fprintf(
        stderr, "render: %s prepared %.1f MB (%.2f bytes per voxel) in %.2f s\n",
        method_name.c_str(), static_cast<double>(prepared->memory_bytes) / 1e6,
        static_cast<double>(prepared->memory_bytes) / static_cast<double>(volume.sample_count()),
        prepared->seconds);
  methods::RenderRequest request(camera, size[0], size[1]);
  request.rule = rule;
  request.clip = clip;
  request.control.progress_bar = true;
  render::Image image;
  if (progressive) {
    // The passes' tolerances are relative to a certified lower bound of the brightest pixel; a
    // view with none cannot honour a relative request, so refuse it up front.
    if (!(method.anchor_tolerance(*prepared, request, 1.0) > 0))
      throw InputError(
          "--rel-tol: no pixel is certifiably brighter than 0 (an empty view?); "
          "use --tol for an absolute tolerance");
    methods::RenderRequest::Progressive passes;
    passes.relative = relative;
    passes.start_relative = start_relative;
    passes.factor = factor;
    passes.on_pass = [&](const render::Image& pass_image, int pass, double pass_tolerance,
                         const render::RenderStats& stats) {
      std::fprintf(stderr,
                   "render: %s pass %d tolerance %.17g: widest interval %.6g, %ld pixels not "
                   "met, %ld pixels refined (%ld resumed), %ld quadratures (%s)\n",
                   method_name.c_str(), pass, pass_tolerance, stats.widest_error,
                   stats.unmet_pixels, stats.rays, stats.resumed, stats.quadratures,
                   seconds_since(start).c_str());
      std::filesystem::path pass_path = out;
      pass_path.replace_extension(".pass" + std::to_string(pass) + out.extension().string());
      render::write_image(pass_path, pass_image, png_scale);
      return true;
    };
    request.progressive = &passes;
    request.control.progress_bar = false;  // the pass lines say how far it is
    image = method.render(*prepared, request).image;
  } else if (cp) {
    if (relative > 0) {
      // A certified lower bound of the brightest pixel first, so the absolute tolerance is
      // never looser than the relative one asked for (see --help).
      tolerance = method.anchor_tolerance(*prepared, request, relative);
      // A product --rel-tol × brightest below the double range is 0 though the view is bright:
      // the smallest positive double is then the tolerance, never looser than asked (as compare
      // does, docs/formats.md §6).
      if (!(tolerance > 0) && method.anchor_tolerance(*prepared, request, 1.0) > 0)
        tolerance = std::numeric_limits<double>::denorm_min();
      if (!(tolerance > 0))
        throw InputError(
            "--rel-tol: no pixel is certifiably brighter than 0 (an empty view?); "
            "use --tol for an absolute tolerance");
      std::fprintf(stderr, "render: --rel-tol %g -> absolute tolerance %.6g (%s)\n", relative,
                   tolerance, seconds_since(start).c_str());
    }
    request.tolerance = tolerance;
    const methods::MethodImage result = method.render(*prepared, request);
    image = result.image;
    const render::RenderStats& stats = result.stats;
    std::fprintf(stderr,
                 "render: %s %dx%d tolerance %.6g: widest interval %.6g, %ld pixels not met, "
                 "%ld quadratures, %ld segments, %ld refinements, brightest lower bound %.6g "
                 "(%s)\n",
                 method_name.c_str(), size[0], size[1], tolerance, stats.widest_error,
                 stats.unmet_pixels, stats.quadratures, stats.segments, stats.refinements,
                 stats.brightest_lower, seconds_since(start).c_str());
  } else {
    image = method.render(*prepared, request).image;
    std::fprintf(stderr, "render: %s %dx%d step %.6g (%s)\n", method_name.c_str(), size[0], size[1],
                 spec.knob("step", 0), seconds_since(start).c_str());
  }
  render::write_image(out, image, png_scale);
  return 0;
}

}  // namespace echo4d::cli
