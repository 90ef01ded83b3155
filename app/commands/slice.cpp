// echo4d slice: one slice plane (MPR) through a phase of a study, sampled from the volume's own
// trilinear (r, y, φ) model, with no-data pixels in their own colour (recon/slice/slice.h;
// docs/formats.md "Slices").
//
//   echo4d slice --study S --phase K --plane axial|sagittal|coronal|a,b,c,d [--centre x,y,z]
//                --size WxH --out F.png|F.exr
//   echo4d slice --study S --phase K --plane acquired --angle DEG ...   (the sorted slice)
#include "recon/slice/slice.h"

#include <QStringList>
#include <cstdio>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <string>

#include "acquisition/study.h"
#include "app/cli/command_line.h"
#include "app/cli/commands.h"
#include "render/image.h"
#include "render/image_io.h"
#include "render/util/atomic_file.h"
#include "render/util/error.h"

namespace echo4d::cli {

namespace {

// The no-data colour of a PNG slice (BGR for OpenCV): a blue no echo grey can be mistaken for.
const cv::Vec3b kNoDataBgr(160, 70, 0);

void write_slice_png(const std::filesystem::path& path, const slice::SliceImage& s) {
  cv::Mat rgb(s.height, s.width, CV_8UC3);
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) {
      const std::size_t at = static_cast<std::size_t>(y) * static_cast<std::size_t>(s.width) +
                             static_cast<std::size_t>(x);
      if (!s.data[at]) {
        rgb.at<cv::Vec3b>(y, x) = kNoDataBgr;
        continue;
      }
      const double grey = std::clamp(std::round(255.0 * s.value[at]), 0.0, 255.0);
      const auto g = static_cast<unsigned char>(grey);
      rgb.at<cv::Vec3b>(y, x) = cv::Vec3b(g, g, g);
    }
  write_file_atomically(path, [&](const std::filesystem::path& tmp) {
    if (!cv::imwrite(tmp.string(), rgb)) throw OutputError(path.string() + ": cannot write PNG");
  });
}

void write_slice_exr(const std::filesystem::path& path, const slice::SliceImage& s) {
  render::Image image(s.width, s.height);
  std::vector<float>& intensity = image.add_layer("intensity");
  std::vector<float>& data = image.add_layer("data");
  for (std::size_t i = 0; i < s.value.size(); ++i) {
    intensity[i] = s.value[i];
    data[i] = s.data[i];
  }
  render::write_exr(path, image);
}

}  // namespace

int run_slice(const QStringList& args) {
  CommandLine cl("slice",
                 "one slice plane through a phase of a study, sampled from the volume's own "
                 "trilinear (r, y, phi) model; no-data pixels in their own colour");
  cl.option("study", "the study folder written by 'echo4d sort'", "STUDY_DIR");
  cl.option("phase", "the phase index", "K", "0");
  cl.option("plane",
            "axial (across the probe axis, y = centre's depth), sagittal (z = centre's z), "
            "coronal (x = centre's x), a plane a*x + b*y + c*z = d in mm, or acquired (the "
            "sorted slice nearest to --angle: the scan plane through the probe axis, both halves)",
            "axial|sagittal|coronal|acquired|a,b,c,d");
  cl.option("angle", "with --plane acquired: the rotation angle in degrees (snapped to the grid)",
            "DEG");
  cl.option("centre", "where the named planes cross (mm; default on the probe axis at mid-depth)",
            "x,y,z");
  cl.option("size", "the image size in pixels (square pixels; the grid is framed in it)", "WxH",
            "512x512");
  cl.option("out",
            "the image: .png (grey = 255 x intensity, no data in blue) or .exr (float layers "
            "'intensity' and 'data', 1 where there is data)",
            "F.png|F.exr");
  if (!cl.parse(args)) return 0;
  const std::filesystem::path out = cl.required_text("out");
  const std::string extension = out.extension().string();
  if (extension != ".png" && extension != ".exr")
    throw UsageError("--out " + out.string() + ": the name must end in .png or .exr");
  const std::array<int, 2> size = cl.size2("size");
  const std::string plane_text = cl.required_text("plane");
  const bool general = plane_text.find(',') != std::string::npos;
  const bool acquired = plane_text == "acquired";
  if ((general || acquired) && cl.has("centre"))
    throw UsageError("--centre applies to axial, sagittal and coronal planes");
  if (acquired != cl.has("angle"))
    throw UsageError("--angle goes with --plane acquired, and --plane acquired needs it");
  const std::filesystem::path study_dir = cl.required_text("study");
  check_output_apart(out, std::vector<std::filesystem::path>{study_dir});
  const acquisition::Study study = acquisition::read_study(study_dir);
  const long phase = cl.integer("phase");
  if (phase < 0 || phase >= static_cast<long>(study.record.phases.size()))
    throw UsageError("--phase " + std::to_string(phase) + ": the study has phases 0 to " +
                     std::to_string(study.record.phases.size() - 1));
  const grid::CylindricalGrid& g = study.record.grid;
  slice::SlicePlane plane;
  double snapped_deg = 0;
  if (acquired) {
    plane = slice::frame_acquired(g, cl.number("angle"), size[0], size[1], &snapped_deg);
    std::printf("echo4d slice: the acquired slice at %.4g degrees\n", snapped_deg);
  } else if (general) {
    const std::vector<double> abcd = cl.numbers("plane");
    if (abcd.size() != 4) throw UsageError("--plane a,b,c,d needs four numbers");
    plane = slice::frame_general(g, Eigen::Vector4d(abcd[0], abcd[1], abcd[2], abcd[3]), size[0],
                                 size[1]);
  } else {
    const auto c = cl.has("centre") ? cl.vec3("centre") : std::array<double, 3>{};
    const Eigen::Vector3d centre =
        cl.has("centre") ? Eigen::Vector3d(c[0], c[1], c[2]) : slice::default_centre(g);
    plane = slice::frame_named(g, slice::parse_named_plane(plane_text), centre, size[0], size[1]);
  }
  const grid::CylindricalNrrd volume = acquisition::load_phase(study, static_cast<int>(phase));
  const slice::SliceImage image = slice::sample_slice(volume.volume, 0, plane, size[0], size[1]);
  if (extension == ".png")
    write_slice_png(out, image);
  else
    write_slice_exr(out, image);
  std::printf("echo4d slice: phase %ld, %dx%d pixels of %.3g mm, %ld without data -> %s\n", phase,
              size[0], size[1], plane.pixel_mm, image.no_data_pixels(), out.c_str());
  return 0;
}

}  // namespace echo4d::cli
