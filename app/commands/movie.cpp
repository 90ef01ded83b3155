// echo4d movie: the cardiac cycle of a sorted study as a video, one frame per phase, each the
// chosen methods rendered as `echo4d compare` renders them (app/pipeline/movie.h).
//
//   echo4d movie --study S --methods LIST [--layout RxC] --size WxH --fps F [--loops N]
//                [--camera ... --crop ... --clip ... --cut-away ...] --out cycle.mp4
#include "app/pipeline/movie.h"

#include <cstdio>
#include <filesystem>

#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "app/commands/comparison_cli.h"
#include "recon/methods/registry.h"
#include "render/util/atomic_file.h"

namespace echo4d::cli {
namespace fs = std::filesystem;

int run_movie(const QStringList& args) {
  CommandLine cl("movie",
                 "a video of the cardiac cycle of a sorted study: one frame per phase in phase "
                 "order (times --loops), the methods rendered as 'echo4d compare' renders them, "
                 "tiled and labelled like its montage when there are several");
  cl.option("study", "sorted study folder (from 'echo4d sort'); only read", "DIR");
  cl.option("methods",
            "methods to film, comma-separated, one tile each in this order, with knobs as in "
            "'echo4d compare' (e.g. cylpc:step=0.25,cylcp). The methods and their knobs:\n" +
                methods::MethodRegistry::builtin().help(methods::GridKind::cylindrical),
            "LIST");
  cl.option("layout",
            "tiles as ROWSxCOLUMNS (e.g. 1x2 side by side, 2x2), holding every method with no "
            "empty row or column; default: one row",
            "RxC", "");
  cl.option("size", "image size of each method's tile", "WxH", "256x256");
  cl.option("fps", "frames per second (> 0)", "F", "10");
  cl.option("loops", "how many times the cycle is repeated (>= 1)", "N", "1");
  cl.option("rel-tol",
            "certified methods' tolerance relative to the brightest pixel of the first certified "
            "method, per phase (0.002 = half a grey level)",
            "R", "0.002");
  add_view_options(cl);
  cl.option("out",
            "the movie: .mp4 (H.264 'avc1' where this OpenCV's FFmpeg writes it, else MPEG-4 Part "
            "2 'mp4v'; if neither, MJPG in an .avi of the same name, said on stderr) or .avi "
            "(MJPG). An existing file is replaced only once the new movie is complete",
            "FILE");
  if (!cl.parse(args)) return 0;

  const fs::path study_dir = cl.required_text("study");
  const fs::path out = cl.required_text("out");
  const std::string extension = out.extension().string();
  if (extension != ".mp4" && extension != ".avi")
    throw UsageError("--out " + out.string() + ": the name must end in .mp4 or .avi");
  app::MovieOptions options;
  const auto size = cl.size2("size");
  options.view.width = size[0];
  options.view.height = size[1];
  options.view.rel_tol = cl.number("rel-tol");
  if (!(options.view.rel_tol > 0 && options.view.rel_tol < 1))
    throw UsageError("--rel-tol must be in (0, 1), got " + cl.text("rel-tol"));
  read_view_options(cl, options.view);
  options.view.methods = method_list(cl, cl.required_text("methods"), options.view.mode);
  check_cut_away(cl, options.view, options.view.methods);
  // The layout is checked against the methods by write_movie, before anything is read.
  options.rows = 1;
  options.columns = static_cast<int>(options.view.methods.size());
  if (cl.has("layout")) {
    // (Not size2: its message speaks of width and height, a layout is rows by columns.)
    const std::string text = cl.text("layout");
    const std::size_t x = text.find('x');
    try {
      if (x == std::string::npos) throw InputError("no 'x'");
      options.rows = static_cast<int>(parse_integer(text.substr(0, x), "rows"));
      options.columns = static_cast<int>(parse_integer(text.substr(x + 1), "columns"));
    } catch (const InputError&) {
      throw UsageError("--layout " + text + ": must look like ROWSxCOLUMNS, e.g. 1x2 or 2x2");
    }
    if (options.rows < 1 || options.columns < 1)
      throw UsageError("--layout " + text + ": rows and columns must be >= 1");
  }
  options.fps = cl.number("fps");
  if (!(options.fps > 0 && options.fps <= 1000))
    throw UsageError("--fps must be in (0, 1000], got " + cl.text("fps"));
  const long loops = cl.integer("loops");
  if (loops < 1 || loops > 1000)
    throw UsageError("--loops must be in 1..1000, got " + cl.text("loops"));
  options.loops = static_cast<int>(loops);
  const fs::path inputs[] = {study_dir};
  check_output_apart(out, inputs);
  if (fs::is_directory(out)) throw InputError(out.string() + ": is a folder, not a movie file");

  const app::MovieResult r = app::write_movie(study_dir, options, out);
  const std::string codec = r.codec == "avc1"   ? "H.264 ('avc1')"
                            : r.codec == "mp4v" ? "MPEG-4 Part 2 ('mp4v')"
                                                : "Motion JPEG ('" + r.codec + "')";
  std::printf(
      "movie: wrote %s: %s in %s, %d frames (%d phases x %d loops) of %dx%d at %g fps; grey 255 "
      "= %.6g, the brightest pixel of %s over the cycle\n",
      r.path.string().c_str(), codec.c_str(), r.container.c_str(), r.frames,
      r.frames / options.loops, options.loops, r.width, r.height, options.fps, r.white,
      r.white_method.c_str());
  return 0;
}

}  // namespace echo4d::cli
