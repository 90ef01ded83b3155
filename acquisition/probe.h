// The rotating probe's image geometry, as stored in probe.json (docs/formats.md): which pixels of a
// scan-converted slice are data (the fan-shaped sector) and where a pixel lies in the scan plane.
//
// A slice taken at rotation angle θ is the plane containing the probe axis. Pixel (c, v) (column,
// row; pixel centres at integer coordinates) maps to the signed radius s = (c − axis_column)·sc and
// the depth y = (v − apex_row)·sv, in mm. The half s ≥ 0 lies at azimuth φ = θ, the half s < 0 at
// φ = θ + 180° with r = |s|; Cartesian x = r·cos φ, z = r·sin φ, y = y (so x = s·cos θ, z = s·sin
// θ).
//
// Shared by the phantom's simulated acquisition (which writes probe.json) and the sorter (which
// reads it), so both agree bit for bit on which pixels are data.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace echo4d::acquisition {

// The fan outside which pixels are not data (scanner overlays, text, black borders).
struct FanSector {
  double apex_column = 0.0;  // [column, row] of the fan apex, in pixels
  double apex_row = 0.0;
  double half_angle_deg = 40.0;  // about the probe axis (image 'down' = +row), in (0°, 90°)
  double min_depth_mm = 0.0;     // distance from the apex
  double max_depth_mm = 0.0;
};

// Optional, informative block of probe.json: how the study was acquired.
struct AcquisitionInfo {
  int phases = 0;
  int angles = 0;
  double interval_s = 0.0;  // time between successive EKG phases
};

// A pixel's position in the scan plane, in mm.
struct PlanePoint {
  double s_mm = 0.0;  // signed distance from the rotation axis (s < 0: the half at θ + 180°)
  double y_mm = 0.0;  // depth along the probe axis
};

struct ProbeGeometry {
  int columns = 0;                 // image_size[0]
  int rows = 0;                    // image_size[1]
  double column_spacing_mm = 0.0;  // pixel_spacing_mm[0]
  double row_spacing_mm = 0.0;     // pixel_spacing_mm[1]
  double axis_column = 0.0;  // image column of the rotation axis (63.5 lies between two columns)
  double apex_row = 0.0;     // image row of depth y = 0
  FanSector sector;
  std::optional<AcquisitionInfo> acquisition;

  // Pixel (c, v) -> (s, y) in mm; c, v may be fractional.
  PlanePoint plane_point(double column, double row) const;
  // Inverses of plane_point, per axis (fractional pixel coordinates).
  double column_of_radius(double s_mm) const;
  double row_of_depth(double y_mm) const;

  // Whether pixel (c, v) lies inside the fan: its distance from the apex in mm is within
  // [min_depth, max_depth] and its angle from +row is at most half_angle.
  bool is_data_pixel(double column, double row) const;
  // is_data_pixel for every pixel, row-major (index v·columns + c), 1 = data. Computing the mask
  // once per geometry is what every per-frame loop should use.
  std::vector<std::uint8_t> data_mask() const;

  // Throws InputError "<source>: field '<name>' ..." for any invalid field: non-positive sizes or
  // spacings, non-finite values, an axis outside the image, a half angle outside (0°, 90°), an
  // empty or negative depth range, a fan apex off the axis column (a rotating probe's sector must
  // be symmetric about its axis), bad acquisition counts.
  void validate(const std::string& source) const;
};

// The most bytes one frame pixel may take while a frame is decoded and converted (16-bit RGBA,
// its grey conversion, the float image): image_size times this must fit the volume budget
// (recon/grid/limits.h), checked before any frame is read.
inline constexpr std::size_t kFrameBytesPerPixel = 16;

// Reads and validates probe.json. Every problem is an InputError naming the file and the field
// (missing, wrong type, NaN/null, out of range), or the line of a JSON syntax error. `format`
// and `version` may be left out (a hand-written file); so may `image_size` when `frame_size` is
// given: it is then called for the size (the sorter reads the first frame's header).
ProbeGeometry read_probe_json(const std::filesystem::path& path,
                              const std::function<std::array<int, 2>()>& frame_size = {});

// Validates `probe` and writes it as probe.json atomically (temporary file, then rename).
void write_probe_json(const std::filesystem::path& path, const ProbeGeometry& probe);

// The JSON text write_probe_json writes (for tests and for embedding in reports).
std::string probe_json_text(const ProbeGeometry& probe);

}  // namespace echo4d::acquisition
