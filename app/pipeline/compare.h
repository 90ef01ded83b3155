// The product's reason to exist: render one cardiac phase by several methods and say, per
// pixel, how far each is from a certified reference. Used by `echo4d demo`, `echo4d compare`
// and (later) the workstation's side-by-side view.
//
// Every method renders the same continuous model: σ and ε from the echo mapping, trilinear in
// (r, y, φ). `resample-*` first resample it onto a rectilinear grid (cp and aeb are then
// certified for the resampled model), `splat` is elliptical Gaussian splatting of the
// cylindrical samples, `cylpc` even steps along the ray with trilinear (r, y, φ) interpolation,
// and `cylcp` (per cell) and `cylaeb` (adaptive error bracketing over a hierarchy) are certified
// directly on the cylindrical grid: the truth of the model itself. The reference is one of the
// certified methods: `cylaeb`/`cylcp` measure every method against the continuous cylindrical
// model, `resample-cp` against the resampled model. MIP mode projects the speckle-reduced echo
// instead (`cylmip` certified, `cylmip-steps`).
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "recon/mapping/echo_mapping.h"
#include "recon/methods/registry.h"
#include "recon/resample/cyl_resample.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/image.h"
#include "render/image_driver.h"

namespace echo4d::app {

struct CompareOptions {
  int width = 192;
  int height = 192;
  std::string camera;      // --camera string; empty: a side view of the heart, apex at the top
  double rel_tol = 0.002;  // reference tolerance relative to its brightest pixel (½ grey level)
  double pc_step = 0.5;    // pc and cylpc step as a fraction of the smallest grid spacing
  // Method specs (parse_comparison_method). The reference (cylaeb, cylcp or resample-cp; cylmip in
  // mip mode; any knobs) is always rendered first.
  std::string reference = "cylcp";
  // "composite": the emission-absorption model (σ, ε from the echo mapping); "mip":
  // maximum-intensity projection of the speckle-reduced echo (methods cylmip, certified, and
  // cylmip-steps). Each mode accepts only its own methods.
  std::string mode = "composite";
  std::vector<std::string> methods = {"cylaeb",      "resample-cp", "resample-aeb",
                                      "resample-pc", "splat",       "cylpc"};
  recon::EchoMapping mapping;  // light_frame viewer: re-shaded for the camera (for_view)
  recon::ResampleOptions resample;
  // Cut-away (--crop, --clip; render/clip_region.h), the same for the reference and every
  // method: each is measured against the reference of the same clipped model.
  render::ClipRegion clip;
  // A named cut-away resolved for each phase's camera (cut_away_plane): "none" or "open-apex".
  // Sets the clip plane, so it excludes clip.plane.
  std::string cut_away = "none";
};

// The names cut_away_plane knows, "none" first.
const std::vector<std::string>& cut_away_names();
// The plane of a named cut-away for `camera` (none: empty). "open-apex": the view plane
// (render::view_plane) through the probe axis at the height of the camera's target, so the half
// of the heart nearer the eye is removed and the cavity, from base to apex, lies open; looking
// down the axis it removes everything above the target's height instead. Throws InputError for
// an unknown name.
std::optional<render::ClipPlane> cut_away_plane(const std::string& name,
                                                const render::Camera& camera);

// The comparison's methods are the registry's cylindrical ones (recon/methods/registry.h): a
// method spec is "family[:key=value]...", e.g. "cylpc:step=0.25", with the knobs of the family's
// schema (`echo4d compare --help` lists them). The spec text is the method's name in reports and,
// with ':' → '_' and '=' → '-', its file name. Throws InputError naming the spec and listing the
// comparison's methods if the family is unknown or renders rectilinear volumes.
struct ComparisonMethod {
  const methods::Method* method = nullptr;
  methods::MethodSpec spec;
  bool certified() const { return method->info().certified; }
  bool mip() const { return method->info().mode == methods::Mode::mip; }
};
ComparisonMethod parse_comparison_method(const std::string& text);
// The comparison's method names (composite, then mip), from the registry.
std::vector<std::string> comparison_method_names();

// The pieces of a comparison a single view needs too (the workstation's panels render with these,
// so a panel's image is the comparison's image for the same camera and method).
//
// The comparison's default camera: a side view perpendicular to the probe axis, apex (depth 0)
// at the top as on the scanner's screen, a 30° perspective that holds the whole sampled cylinder.
render::Camera default_heart_camera(const Eigen::AlignedBox3d& box, double aspect);
// `spec` as --camera text (Camera::parse), the default_heart_camera when empty.
render::Camera comparison_camera(const std::string& spec, const Eigen::AlignedBox3d& box,
                                 double aspect);
// The volume the methods of `mode` render from: σ and ε of the echo mapping shaded for `camera`
// (composite) or the speckle-reduced echo (mip, recon::mip_volume). `control` cancels
// (render::Cancelled) and reports the mapping's progress.
grid::CylindricalVolume map_for_view(const grid::CylindricalVolume& echo, bool mip,
                                     const recon::EchoMapping& mapping,
                                     const render::Camera& camera,
                                     const render::RenderControl& control = {});
// Whether map_for_view's result changes with the camera: a viewer-fixed light turns with it, and
// a specular term uses the view direction. When false one mapped volume serves every camera.
bool mapping_depends_on_view(bool mip, const recon::EchoMapping& mapping);
// A certified method's absolute tolerance for `rel_tol` of this view (Method::anchor_tolerance
// on a certified lower bound of the brightest pixel); an empty view, which any tolerance
// certifies, gets 1e-9.
double anchored_view_tolerance(const methods::Method& method, const methods::Prepared& prepared,
                               const methods::RenderRequest& request, double rel_tol);

struct MethodOutcome {
  std::string method;  // the spec text
  std::string file_stem;
  bool certified = false;
  std::string certified_for;     // the model its bounds hold for ("cylindrical", "resampled")
  render::Image image;           // layer "estimate"; certified methods also lower, upper, error
  double seconds = 0;            // wall time of the render (mapping reported apart)
  double setup_seconds = 0;      // resample-*: the resampling this method needs (a cached grid
                                 // shared by several methods counts for each of them)
  std::size_t memory_bytes = 0;  // the data structures the method renders from
  // Against the reference estimate, in grey levels of the reference's brightest pixel.
  double max_error = 0, mean_error = 0, p99_error = 0;
  // Certified: max over pixels of the largest distance from the estimate to the reference's
  // bounds, so |estimate − exact| is at most this everywhere (grey levels).
  double max_error_bound = 0;
  double certified_width = 0;  // certified methods: largest upper − lower (grey levels)
  long unmet_pixels = 0;       // certified methods: pixels whose tolerance was not met
};

struct PhaseOutcome {
  int phase = 0;
  std::string camera;          // the camera used, as a --camera string
  render::ClipRegion clip;     // the cut-away used (CompareOptions::clip with cut_away resolved)
  std::string reference;       // the method the errors are measured against
  double grey_level = 0;       // intensity of one grey level (reference brightest / 255)
  double tolerance = 0;        // absolute tolerance of every certified method
  double mapping_seconds = 0;  // echo → σ, ε
  // The first resampled grid (of the first resample-* method): its resampling time, size and
  // the thesis's Fig. 6.5 for it: histogram[n] = rectilinear cells holding n cylindrical
  // samples (last bin: that many or more); empty when no resample-* method ran.
  double resample_seconds = 0;
  std::size_t rect_samples = 0;
  std::vector<std::size_t> samples_per_cell;
  std::vector<MethodOutcome> methods;
};

// Renders phase `phase` (its echo volume, field "intensity") with every requested method.
// `control` cancels (render::Cancelled) and reports each method's rows.
PhaseOutcome compare_phase(const grid::CylindricalVolume& echo, int phase,
                           const CompareOptions& options,
                           const render::RenderControl& control = {});

// Writes DIR/phase_KK/<method>.exr and .png (PNG scaled to the reference's brightest pixel).
void write_phase_images(const std::filesystem::path& dir, const PhaseOutcome& outcome);

// A labelled montage: one row per phase, one column per method, then |method − reference|
// difference images (scaled ×10 so small errors are visible).
void write_comparison_montage(const std::filesystem::path& path,
                              const std::vector<PhaseOutcome>& phases);

// Renders `phases` of a sorted study (compare_phase), writing each phase's images as it goes,
// then the montage and the report, into `dir`. A progress bar counts phases.
std::vector<PhaseOutcome> compare_study(const std::filesystem::path& study_dir,
                                        const std::vector<int>& phases,
                                        const CompareOptions& options,
                                        const std::filesystem::path& dir,
                                        const std::string& progress_label);

// report.json and report.csv (one row per phase and method).
void write_report(const std::filesystem::path& dir, const std::vector<PhaseOutcome>& phases,
                  const CompareOptions& options);

}  // namespace echo4d::app
