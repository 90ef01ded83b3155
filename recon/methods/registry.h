// The one list of rendering methods. Every method is registered here once — its name, family,
// grid kind, whether it is certified, its knob schema — with a prepare step (whatever it renders
// from: a hierarchy, an occupancy grid, a resampled grid; reusable across cameras and frames)
// and a render step on the image driver (cancellable, with progress). `echo4d compare`, `ray`,
// `render`, `demo`, the benchmarks and the workstation all go through it, so a method added here
// appears in every front end and every `--help`.
//
// How to add a method: write its caster and image function in the recon sub-folder of its grid
// (on render::for_each_row, so it is exception-safe and cancellable), then register a Method in
// registry.cpp with its schema; tests/recon/method_registry_test.cpp runs every registered
// method through the driver contract (failure injection, cancellation, thread independence).
#pragma once

#include <Eigen/Geometry>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "recon/grid/rect_volume.h"
#include "recon/methods/method_spec.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/image.h"
#include "render/image_driver.h"
#include "render/ray_result.h"
#include "render/rules.h"

namespace echo4d::recon {
class CylField;
}

namespace echo4d::methods {

// What a method renders from: a rectilinear volume (.vti) or a cylindrical one (a study's phase,
// a cylindrical NRRD), each with fields `absorption` and `emission` (for MIP: the MIP volume of
// recon::mip_volume, whose `absorption` is the projected echo).
enum class GridKind { rectilinear, cylindrical };
// Composite: the emission-absorption integral; mip: maximum-intensity projection.
enum class Mode { composite, mip };

struct MethodInfo {
  std::string name;     // "cylcp"
  std::string family;   // "rectilinear ray casting", "resampling", "splatting", ...
  std::string summary;  // one line for --help
  GridKind grid = GridKind::cylindrical;
  Mode mode = Mode::composite;
  bool certified = false;
  std::string certified_for;  // the model its bounds hold for: "cylindrical", "resampled",
                              // "rectilinear"; empty when uncertified
  bool progressive = false;   // renders coarse-to-fine passes (RenderRequest::progressive)
  bool single_rays = false;   // `echo4d ray` casts it ray by ray (Method::cast)
  // Honours a cut-away (RenderRequest::clip, Method::cast's clip); a front end refuses --crop and
  // --clip for a method without it (check_clip) rather than render the whole volume.
  bool clips = false;
  std::vector<KnobSchema> knobs;
};

// The numbers behind knobs a spec leaves out that the front end decides.
struct MethodDefaults {
  double step_fraction = 0.5;      // pc-style steps: fraction of the smallest grid spacing
                                   // (cylindrical: min(dr, dy)); compare's --pc-step
  double resample_spacing_mm = 0;  // resample-*: 0 means the radial spacing dr
  // When > 0, cylpc and cylmip-steps without a step knob step exactly this world length (the
  // command line's --step, in the volume's units) instead of step_fraction.
  double step_world = 0;
};

// One volume and the derived data several methods share, built on first use and kept: the
// cylindrical field check (recon::CylField) and the resampled grids by spacing. Methods'
// prepared data point into it, so it must outlive them. Thread-safe.
class Scene {
 public:
  explicit Scene(const grid::CylindricalVolume& volume);
  explicit Scene(const grid::RectVolume& volume);
  ~Scene();
  Scene(const Scene&) = delete;
  Scene& operator=(const Scene&) = delete;

  GridKind grid() const { return cylindrical_ ? GridKind::cylindrical : GridKind::rectilinear; }
  const grid::CylindricalVolume& cylindrical() const;  // InternalError for a rectilinear scene
  const grid::RectVolume& rectilinear() const;         // InternalError for a cylindrical scene
  // The world box (for framing cameras).
  Eigen::AlignedBox3d bounds() const;
  // Built on first use (InputError if a sample is negative or not finite).
  const recon::CylField& field() const;

  struct Resampled {
    std::shared_ptr<const grid::RectVolume> volume;
    double seconds = 0;  // the resampling's wall time (once per spacing)
  };
  // The cylindrical volume resampled at `spacing_mm` (0: the radial spacing), cached.
  Resampled resampled(double spacing_mm) const;

 private:
  const grid::CylindricalVolume* cylindrical_ = nullptr;
  const grid::RectVolume* rectilinear_ = nullptr;
  mutable std::mutex mutex_;
  mutable std::unique_ptr<recon::CylField> field_;
  mutable std::map<double, Resampled> resampled_;
};

// What a method built from a scene to render from. Renders of one Prepared may run concurrently.
class Prepared {
 public:
  virtual ~Prepared() = default;
  std::size_t memory_bytes = 0;  // the data structures the method renders from
  double seconds = 0;            // building them (hierarchy, occupancy), once per volume
  double setup_seconds = 0;      // shared setup this method needed (resampling)
};

struct RenderRequest {
  RenderRequest(const render::Camera& view, int image_width, int image_height)
      : camera(view), width(image_width), height(image_height) {}
  render::Camera camera;
  int width;
  int height;
  double tolerance = 0;  // certified methods: absolute width of every pixel's interval (> 0)
  render::Rule rule = render::Rule::automatic;  // rectilinear cp and aeb: the segment rule
  render::RenderControl control;
  // Cut-away (render/clip_region.h): every ray is integrated only over its part in the crop box
  // and on the kept side of the plane; certified methods stay certified for that clipped model.
  // Only for methods with MethodInfo::clips (check_clip).
  render::ClipRegion clip = {};
  // Progressive methods (MethodInfo::progressive) when set: pass 0 certifies every pixel to
  // start_relative × the brightest pixel, each later pass divides by `factor` and refines only
  // the pixels still too wide, down to `relative`; on_pass gets each pass's complete image and
  // may return false to stop. `tolerance` is then unused.
  struct Progressive {
    double relative = 0.002, start_relative = 1, factor = 4;
    std::function<bool(const render::Image&, int pass, double tolerance,
                       const render::RenderStats&)>
        on_pass;
  };
  const Progressive* progressive = nullptr;
};

struct MethodImage {
  render::Image image;        // layer estimate; certified: lower, upper, error (and more)
  render::RenderStats stats;  // certified methods
  double seconds = 0;         // wall time of the render
};

class Method {
 public:
  explicit Method(MethodInfo info) : info_(std::move(info)) {}
  virtual ~Method() = default;
  const MethodInfo& info() const { return info_; }
  // Checks the spec's knobs against the schema (InputError naming the bad one).
  MethodSpec parse(const std::string& text) const;

  virtual std::unique_ptr<Prepared> prepare(const Scene& scene, const MethodSpec& spec,
                                            const MethodDefaults& defaults) const = 0;
  // Throws render::Cancelled if request.control's token is set while it runs.
  virtual MethodImage render(const Prepared& prepared, const RenderRequest& request) const = 0;
  // One ray (echo4d ray). Uncertified methods fill intensity.estimate and transparency.estimate
  // only. `tolerance` as RenderRequest::tolerance.
  render::CertifiedRay cast(const Prepared& prepared, const render::Ray& ray, double tolerance,
                            render::Rule rule) const {
    return cast(prepared, ray, tolerance, rule, render::ClipRegion{});
  }
  // The same over the ray's part that `clip` keeps (InputError for a method without
  // MethodInfo::clips when the region is active).
  virtual render::CertifiedRay cast(const Prepared& prepared, const render::Ray& ray,
                                    double tolerance, render::Rule rule,
                                    const render::ClipRegion& clip) const = 0;
  // InputError naming the method unless it honours a cut-away or `clip` is inactive.
  void check_clip(const render::ClipRegion& clip) const;
  // Certified methods: the absolute tolerance for `relative` × a certified lower bound of the
  // brightest pixel of this view (render::anchored_tolerance); 0 if no pixel is certifiably
  // bright. Uncertified methods: InternalError.
  virtual double anchor_tolerance(const Prepared& prepared, const RenderRequest& request,
                                  double relative) const;

 private:
  MethodInfo info_;
};

class MethodRegistry {
 public:
  // Every built-in method (registry.cpp), in the order front ends list them.
  static const MethodRegistry& builtin();

  void add(std::unique_ptr<Method> method);
  // nullptr if unknown.
  const Method* find(const std::string& name) const;
  // The method of a spec text ("cylpc:step=0.25"; "resample" alone means resample-cp), its
  // knobs checked. InputError naming the spec and listing the known methods (of `grid` and
  // `mode` when given).
  std::pair<const Method*, MethodSpec> parse(const std::string& text) const;
  std::vector<const Method*> methods() const;
  std::vector<const Method*> methods(GridKind grid, Mode mode) const;
  std::vector<std::string> names(GridKind grid, Mode mode) const;
  // The methods of a grid kind with their knobs, for --help texts.
  std::string help(GridKind grid) const;

 private:
  std::vector<std::unique_ptr<Method>> methods_;
};

// "cp, pc, aeb": names joined for messages.
std::string join_names(const std::vector<std::string>& names);

// The ray origin + t·direction/|direction| that Method::cast accepts from a user (echo4d ray):
// InputError unless every origin coordinate is finite and within ±grid::kMaxCoordinate (the
// bound every grid obeys, so the ray parameters, squares and products of the casters' geometry
// stay far from overflow and their rounding allowances stay meaningful; an origin at 1e155 made
// cylcp and cylpc loop for ever and cylaeb certify a lower bound above the exact value) and the
// direction finite and non-zero. The direction is first scaled by a power of two (exact) so its
// length neither overflows nor underflows, then normalized.
render::Ray user_ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction);

}  // namespace echo4d::methods
