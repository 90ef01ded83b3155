#include "app/pipeline/movie.h"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "acquisition/study.h"
#include "recon/cylindrical/cyl_field.h"
#include "render/image_io.h"
#include "render/montage.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"
#include "render/util/progress.h"

namespace echo4d::app {
namespace fs = std::filesystem;

namespace {

// One phase's renders: the estimate layer of each method (the other layers of certified methods
// are dropped, so a long cycle stays small in memory) and its time, for the tile's caption.
struct PhaseRenders {
  int phase = 0;
  std::vector<render::Image> images;
  std::vector<double> seconds;
};

// Renders one phase with every method as compare_phase does (app/pipeline/compare.cpp): the
// comparison camera, the echo mapping for that view, the phase's cut-away, and one absolute
// tolerance anchored on the first certified method's brightest pixel (its own rel-tol knob, or
// --rel-tol), which each certified method's rel-tol knob scales. Without a certified method there
// is nothing to anchor and the uncertified ones take no tolerance.
PhaseRenders render_phase(const grid::CylindricalVolume& echo, int phase,
                          const MovieOptions& options, const std::vector<ComparisonMethod>& methods,
                          Progress& progress) {
  const CompareOptions& view = options.view;
  const bool mip = view.mode == "mip";
  const double aspect = static_cast<double>(view.width) / view.height;
  const render::Camera camera =
      comparison_camera(view.camera, recon::cylindrical_bounds(echo.grid()), aspect);
  const grid::CylindricalVolume mapped = map_for_view(echo, mip, view.mapping, camera);
  const methods::Scene scene(mapped);
  methods::MethodDefaults defaults;
  defaults.step_fraction = view.pc_step;
  defaults.resample_spacing_mm = view.resample.spacing_mm;

  methods::RenderRequest request(camera, view.width, view.height);
  request.clip = view.clip;
  if (const auto plane = cut_away_plane(view.cut_away, camera)) request.clip.plane = plane;

  const auto anchor = std::find_if(methods.begin(), methods.end(),
                                   [](const ComparisonMethod& m) { return m.certified(); });
  double tolerance = 0, rel_tol = view.rel_tol;
  std::unique_ptr<methods::Prepared> prepared;
  if (anchor != methods.end()) {
    rel_tol = anchor->spec.knob("rel-tol", view.rel_tol);
    prepared = anchor->method->prepare(scene, anchor->spec, defaults);
    tolerance = anchored_view_tolerance(*anchor->method, *prepared, request, rel_tol);
  }

  PhaseRenders out;
  out.phase = phase;
  for (auto m = methods.begin(); m != methods.end(); ++m) {
    // Each method's data lives only for its render (the anchor's was prepared for anchoring).
    if (m != anchor || !prepared) prepared = m->method->prepare(scene, m->spec, defaults);
    if (m->certified())
      request.tolerance = tolerance * (m->spec.knob("rel-tol", rel_tol) / rel_tol);
    const auto start = std::chrono::steady_clock::now();
    methods::MethodImage image = m->method->render(*prepared, request);
    const double seconds =
        prepared->seconds +
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    prepared.reset();
    render::Image estimate(view.width, view.height);
    estimate.add_layer("estimate") = image.image.layer("estimate");
    out.images.push_back(std::move(estimate));
    out.seconds.push_back(seconds);
    progress.advance();
  }
  return out;
}

// One frame, 8-bit grey: a single method's image as it is, several tiled by the comparison
// montage (render::write_montage, which writes a PNG; it is read back losslessly from a scratch
// file, so the movie's tiles and captions are the montage's own).
cv::Mat frame_of(const PhaseRenders& p, const MovieOptions& options, double white) {
  const std::vector<std::string>& names = options.view.methods;
  if (names.size() == 1) {
    std::vector<unsigned char> grey = render::grey_levels(p.images.front(), "estimate", white);
    return cv::Mat(options.view.height, options.view.width, CV_8UC1, grey.data()).clone();
  }
  std::vector<render::MontageTile> tiles;
  for (std::size_t n = 0; n < names.size(); ++n) {
    char sub[64];
    std::snprintf(sub, sizeof sub, "%.2fs", p.seconds[n]);
    tiles.push_back({&p.images[n], "estimate", white,
                     "phase " + std::to_string(p.phase) + " " + names[n], sub});
  }
  const fs::path scratch = temporary_sibling(fs::temp_directory_path() / "echo4d-movie-frame.png");
  render::write_montage(scratch, tiles, options.columns);
  cv::Mat frame = cv::imread(scratch.string(), cv::IMREAD_GRAYSCALE);
  std::error_code ignored;
  fs::remove(scratch, ignored);
  if (frame.empty()) throw OutputError(scratch.string() + ": cannot read the montage frame back");
  return frame;
}

struct Codec {
  const char* fourcc;
  int api;  // the OpenCV backend: FFmpeg for MP4, OpenCV's own MJPEG writer for AVI
};

// Writes the frames (× loops) to `path` with `codec`, then reads the file back: true only if it
// opens and holds exactly frames × loops frames of the frames' size. A false leaves no file.
bool write_and_check(const fs::path& path, const Codec& codec, const std::vector<cv::Mat>& frames,
                     const MovieOptions& options) {
  const cv::Size size = frames.front().size();
  const char* f = codec.fourcc;
  {
    cv::VideoWriter writer;
    if (writer.open(path.string(), codec.api, cv::VideoWriter::fourcc(f[0], f[1], f[2], f[3]),
                    options.fps, size, true)) {
      cv::Mat bgr;
      for (int loop = 0; loop < options.loops; ++loop)
        for (const cv::Mat& grey : frames) {
          cv::cvtColor(grey, bgr, cv::COLOR_GRAY2BGR);
          writer.write(bgr);
        }
      writer.release();
      cv::VideoCapture reader(path.string(), codec.api);
      long count = 0;
      bool sized = reader.isOpened();
      for (cv::Mat read; sized && reader.read(read); ++count) sized = read.size() == size;
      if (sized && count == static_cast<long>(frames.size()) * options.loops) return true;
    }
  }
  std::error_code ignored;
  fs::remove(path, ignored);
  return false;
}

// Thrown inside the atomic write when no codec of a container works, so it leaves nothing.
struct NoCodec {};

}  // namespace

std::array<int, 2> movie_frame_size(const MovieOptions& options) {
  const int w = options.view.width, h = options.view.height;
  if (options.view.methods.size() == 1) return {w, h};
  // render/montage.cpp's constants (a caption strip of 34 pixels, 4 between cells, cells at
  // least 190 wide for the captions); write_movie checks the montage's frames against this.
  return {options.columns * (std::max(w, 190) + 4), options.rows * (h + 34 + 4)};
}

MovieResult write_movie(const fs::path& study_dir, const MovieOptions& options,
                        const fs::path& out) {
  const std::string extension = out.extension().string();
  if (extension != ".mp4" && extension != ".avi")
    throw InputError(out.string() + ": a movie's name must end in .mp4 or .avi");
  const std::vector<std::string>& names = options.view.methods;
  if (names.empty()) throw InputError("a movie needs at least one method");
  if (options.rows * options.columns < static_cast<int>(names.size()) ||
      (options.rows - 1) * options.columns >= static_cast<int>(names.size()) ||
      options.columns > static_cast<int>(names.size()))
    throw InputError("--layout " + std::to_string(options.rows) + "x" +
                     std::to_string(options.columns) + ": " + std::to_string(names.size()) +
                     " methods do not fill it (rows x columns, no empty row or column)");
  const std::array<int, 2> size = movie_frame_size(options);
  // MP4's encoders take 4:2:0 frames, whose width and height must be even.
  if (extension == ".mp4" && (size[0] % 2 || size[1] % 2))
    throw InputError("--size " + std::to_string(options.view.width) + "x" +
                     std::to_string(options.view.height) + ": the frame would be " +
                     std::to_string(size[0]) + "x" + std::to_string(size[1]) +
                     ", and MP4 (H.264, MPEG-4 Part 2) needs even frame dimensions: give an "
                     "even --size, or write an .avi");
  std::vector<ComparisonMethod> methods;
  for (const std::string& m : names) methods.push_back(parse_comparison_method(m));

  // Read the whole study first: a broken phase fails before anything is rendered or written.
  const acquisition::Study study = acquisition::read_study(study_dir);
  const int phases = static_cast<int>(study.record.phases.size());
  std::vector<PhaseRenders> renders;
  {
    Progress progress("movie: rendering phases", static_cast<std::size_t>(phases) * names.size());
    for (int k = 0; k < phases; ++k)
      renders.push_back(
          render_phase(acquisition::load_phase(study, k).volume, k, options, methods, progress));
    progress.finish();
  }

  // One white for the whole cycle and every tile: the first certified method's brightest pixel
  // (the comparison's reference rule), so a grey level is the same intensity in every frame.
  MovieResult result;
  const auto anchor = std::find_if(methods.begin(), methods.end(),
                                   [](const ComparisonMethod& m) { return m.certified(); });
  const std::size_t white_index =
      anchor == methods.end() ? 0 : static_cast<std::size_t>(anchor - methods.begin());
  result.white_method = names[white_index];
  for (const PhaseRenders& p : renders)
    result.white = std::max(result.white, render::brightest(p.images[white_index], "estimate"));

  std::vector<cv::Mat> frames;
  for (const PhaseRenders& p : renders) {
    frames.push_back(frame_of(p, options, result.white));
    ECHO4D_CHECK_MSG(frames.back().cols == size[0] && frames.back().rows == size[1],
                     "the montage's frame is not movie_frame_size's");
  }
  result.frames = phases * options.loops;
  result.width = size[0];
  result.height = size[1];

  fs::create_directories(fs::absolute(out).parent_path());
  const auto write = [&](const fs::path& path, const std::vector<Codec>& codecs) {
    write_file_atomically(path, [&](const fs::path& tmp) {
      for (const Codec& c : codecs)
        if (write_and_check(tmp, c, frames, options)) {
          result.codec = c.fourcc;
          if (&c != &codecs.front())
            std::fprintf(stderr, "movie: this OpenCV cannot write '%s'; wrote '%s' instead\n",
                         codecs.front().fourcc, c.fourcc);
          return;
        }
      throw NoCodec{};
    });
    result.path = path;
  };
  const auto write_avi = [&](const fs::path& path) {
    result.container = "AVI";
    try {
      write(path, {{"MJPG", cv::CAP_OPENCV_MJPEG}});
    } catch (const NoCodec&) {
      throw OutputError(path.string() + ": cannot write the movie (MJPG in AVI)");
    }
    return result;
  };
  if (extension == ".avi") return write_avi(out);
  try {
    result.container = "MP4";
    write(out, {{"avc1", cv::CAP_FFMPEG}, {"mp4v", cv::CAP_FFMPEG}});
    return result;
  } catch (const NoCodec&) {
  }
  fs::path avi = out;
  avi.replace_extension(".avi");
  std::fprintf(stderr,
               "movie: this OpenCV cannot write MP4 (neither H.264 'avc1' nor MPEG-4 Part 2 "
               "'mp4v'); writing MJPG in %s instead\n",
               avi.string().c_str());
  return write_avi(avi);
}

}  // namespace echo4d::app
