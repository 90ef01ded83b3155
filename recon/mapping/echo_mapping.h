// Mapping raw echo intensity on the cylindrical grid to absorption σ and emission ε (thesis
// §3.1, §6): speckle reduction, Levoy's isosurface opacity for mid-range echoes, absorption from a
// wanted transparency through a thickness, emission by Phong shading of the gradient computed in
// cylindrical coordinates. The result lives on the same grid and is interpolated trilinearly in
// (r, y, φ) like the intensity, so every renderer sees the same continuous σ, ε model.
#pragma once

#include <Eigen/Core>
#include <array>
#include <string>
#include <string_view>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "render/camera.h"
#include "render/image_driver.h"

namespace echo4d::recon {

// Where the light is fixed: to the object (a world direction; the shading is the same from every
// view, so one mapping serves every camera) or to the viewer (a direction in the camera's frame;
// the emission must be re-shaded for every view, as a probe-mounted light would be).
enum class LightFrame { object, viewer };

struct EchoMapping {
  // Speckle reduction, sized in millimetres so a preset means the same on the 128² sample study
  // and on a thesis-scale 512² acquisition: `smoothing_passes` passes of the [1 2 1]/4 filter
  // along r and y on a grid of kSpeckleReferenceMm spacing (more on finer grids, fewer on coarser:
  // speckle_passes), and along φ a Gaussian of the same standard deviation in millimetres of arc,
  // sqrt(passes/2)·0.9 mm (0.9 mm for the default 2). 0 turns it off.
  int smoothing_passes = 2;
  // Echo level of the surface of interest and Levoy's shell half-width (mm) around it, on the
  // study's intensity scale 0..1 (pixel value / largest value of its bit depth).
  double level = 0.35;
  double shell_width_mm = 2.5;
  // Absorption from a wanted transparency through a thickness: σ_max = −ln(T) / d, reached
  // where Levoy's opacity is 1. T = 0.1 through 1.5 mm makes myocardium look solid.
  double transparency = 0.1;
  double thickness_mm = 1.5;
  // Phong shading of the normalised gradient: ka + kd·|n·l| + ks·|n·h|^shininess (two-sided,
  // since an echo surface has no outside), h the half vector between the light and the view.
  double ambient = 0.3;
  double diffuse = 0.7;
  double specular = 0.0;
  double shininess = 16.0;
  // Towards the light: world coordinates (LightFrame::object), or the camera's frame
  // (LightFrame::viewer: x right, y up, z towards the viewer; (0, 0, 1) is a headlight).
  Eigen::Vector3d light = Eigen::Vector3d(0.3, -0.6, 0.75);
  LightFrame light_frame = LightFrame::object;
  // Towards the viewer, world coordinates: only the specular half vector uses it. for_view sets it
  // from the camera (its central direction: one view vector for the whole image, the usual
  // approximation for a distant viewer).
  Eigen::Vector3d view = Eigen::Vector3d(0, 0, 1);

  // Named starting points for echo data (values documented in docs/formats.md):
  //   myocardium   the default: the wall of the ventricle as a solid shaded surface
  //   translucent  a lower level, wider shell, T = 0.5 through 2 mm: see the far wall through
  //                the near one
  //   bright       only strong echoes (valves, pericardium): level 0.55, narrow shell
  // Throws InputError for an unknown name, listing the known ones.
  static EchoMapping preset(std::string_view name);
  static const std::vector<std::string>& preset_names();

  // Overrides from a `;`-separated list of key=value pairs: level, shell (mm), transparency,
  // thickness (mm), smoothing (passes), ambient, diffuse, specular, shininess, light=x,y,z,
  // lights=object|viewer. Throws InputError naming the bad pair; validates the result.
  void apply(std::string_view spec);

  // This mapping with the light and view resolved to world coordinates for `camera` (the light
  // frame becomes object). Objects lights keep their direction; viewer lights turn with the
  // camera.
  EchoMapping for_view(const render::Camera& camera) const;

  // Throws InputError unless every parameter is finite and in range.
  void validate() const;
  std::string to_string() const;
};

// Cartesian gradient (per mm) of field `f` of the volume at sample (i, j, k): central differences
// along r, y and φ ((1/r)·∂φ for the tangential part), rotated to Cartesian. At the axis (i = 0)
// the in-plane gradient is the least-squares plane through the ring i = 1 and the axis sample,
// so it is well defined and identical for every k.
Eigen::Vector3d cylindrical_gradient(const grid::CylindricalVolume& volume, int f, int i, int j,
                                     int k);

// The grid spacing (mm) at which EchoMapping::smoothing_passes applies along r and y as given:
// the bundled sample study's (0.9 mm).
inline constexpr double kSpeckleReferenceMm = 0.9;

// Passes along (r, y) for `passes` at the reference spacing: round(passes·(0.9 mm/Δ)²) (n passes
// have variance n/2 samples²); the third entry is `passes` (φ is filtered per ring in mm of arc).
std::array<int, 3> speckle_passes(const grid::CylindricalGrid& grid, int passes);

// Field `intensity` of `echo` after the speckle-reduction filter of `passes` (see
// EchoMapping::smoothing_passes); one value per sample, the volume's order. `control` as for
// map_echo.
std::vector<float> speckle_reduced(const grid::CylindricalVolume& echo, int passes,
                                   const render::RenderControl& control = {});

// Applies the mapping to field `intensity` (values 0..1) of `echo`. Returns a volume on the same
// grid with fields "absorption" and "emission" and the same coverage. Samples that are not data
// get σ = ε = 0: for rendering, unmeasured space is empty (the coverage mask still says so).
// OpenMP over half-planes (the speckle passes, the shading) and depths (the φ filter), on
// render::for_each_row: the result never depends on the thread count. `control`: its
// CancelToken is checked before every half-plane or depth row of each stage (a cancelled map
// throws render::Cancelled); progress counts those rows over all stages (nphi + ny + nphi;
// speckle_reduced alone nphi + ny) as one total, and progress_bar draws one bar for the whole map.
grid::CylindricalVolume map_echo(const grid::CylindricalVolume& echo, const EchoMapping& mapping,
                                 const render::RenderControl& control = {});

}  // namespace echo4d::recon
