// Native ray casting of cylindrical (r, y, φ) volumes (issue 6, method 3; method notes §7):
// - `cylpc`, the thesis's baseline: even world steps along the ray, each step's midpoint converted
//   to (r, y, φ), σ and ε trilinear on the cylindrical axes, piecewise-constant integration
//   (ε/σ)(1 − e^{−σS}) composited front to back. Uncertified: an even step misses core cells.
//   Empty space is skipped exactly (the steps whose midpoints lie in coarse cells that are clear
//   in the sense of CylField::clear are never sampled; same result bit for bit), and an optional
//   early ray termination (PcOptions::cutoff, recon/pc_march.h) trades a bounded error for time.
// - `cylcp`, certified: the ray is cut at its cell crossings (recon/cyl_traversal.h). Default
//   method (taylor): cells whose neighbourhood is all zero are skipped exactly (CylField::clear);
//   every other piece is integrated by integrate_cyl_piece (recon/cyl_piece.h: Taylor models of
//   the cylindrical coordinates composed with the cell's multilinear function, the certified
//   rules, PCB bisection near the axis) with tolerance δ/(n·T̄_front·(1 + R̄_back)) as cast_cp
//   (recon/rect_raycast.cpp); once T̄_front·ε_max·(length of the non-clear pieces left) fits the
//   remaining budget the rest of the ray is enclosed by [0, that] instead of integrated. Method
//   pcb, the first-order baseline: pieces bounded by piecewise-constant bounds (cyl_piece_bounds)
//   and bisected, the widest contributions first, until the interval is narrow enough.
//
// Soundness with rounding: all per-piece bounds account for the rounding of points, radii,
// angles and evaluations (recon/cyl_piece.h); compositing uses outward-rounded interval
// arithmetic; the uncertainty of the clip parameters (CylClip::t_error) widens the final
// interval.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "recon/cyl_occupancy.h"
#include "recon/grid/cylindrical.h"
#include "recon/rect_raycast.h"
#include "render/camera.h"
#include "render/compositing.h"
#include "render/image.h"
#include "render/segment.h"

namespace echo4d::recon {

// A cylindrical volume with fields `absorption` and `emission`, checked once (every sample finite
// and >= 0, else InputError naming the field and sample) and with the fields' largest values.
// The volume must outlive it.
class CylField {
 public:
  explicit CylField(const grid::CylindricalVolume& volume);
  const grid::CylindricalGrid& grid() const { return volume_->grid(); }
  // σ and ε at continuous index coordinates; r and y are clamped into the grid, φ wraps.
  void sample(double ri, double yj, double pk, double& sigma, double& emission) const;
  double sigma_max() const { return sigma_max_; }
  double emission_max() const { return emission_max_; }
  // The 8 corner samples of cell (i, j, k) (i <= nr−2, j <= ny−2, k wrapping); corner a + 2b + 4c
  // takes i + a, j + b, k + c.
  render::CellValues cell_values(int i, int j, int k) const;
  // Whether every sample of cell (i, j, k) and of its neighbours one cell away in each index
  // (all k for i <= 1, where the half-planes meet) is zero in both fields: then the interpolant
  // is exactly zero at every point within one index unit of the cell, so a piece labelled with
  // this cell has I = 0 and T = 1 exactly even with its crossing parameters rounded.
  bool clear(int i, int j, int k) const {
    return clear_[static_cast<std::size_t>(i) +
                  static_cast<std::size_t>(grid().nr) *
                      (static_cast<std::size_t>(j) +
                       static_cast<std::size_t>(grid().ny) * static_cast<std::size_t>(k))] != 0;
  }
  // The coarse occupancy levels over clear() that cylpc skips empty space with (blocks
  // kCylPcSkipBlocks, finest first).
  const std::vector<CylOccupancy>& occupancy() const { return occupancy_; }

 private:
  const grid::CylindricalVolume* volume_;
  const float* sigma_ = nullptr;
  const float* emission_ = nullptr;
  double sigma_max_ = 0, emission_max_ = 0;
  std::vector<std::uint8_t> clear_;  // per sample index (i, j, k) of the cell's first corner
  std::vector<CylOccupancy> occupancy_;
  void compute_clear();
};

struct CylCpOptions {
  double tolerance = 1e-3;     // absolute: width of the ray's intensity interval
  long max_pieces = 1L << 18;  // refinement budget per ray (pcb); beyond it the result is unmet
  // taylor: each cell piece integrated by integrate_cyl_piece (recon/cyl_piece.h: Taylor models
  // and the certified rules) with the tolerance allocated per piece; pcb: the first-order
  // baseline, piecewise-constant bounds bisected over the whole ray (kept for comparison).
  enum class Method { taylor, pcb } method = Method::taylor;
};

struct CylCpResult {
  render::Amended intensity;     // lower <= exact <= upper; estimate inside
  render::Amended transparency;  // of the whole ray through the volume
  bool met = false;              // intensity.upper - intensity.lower <= tolerance
  long segments = 0;             // traversal cell segments of the ray
  long pieces = 0;  // integrated pieces (taylor: non-empty cells; pcb: final bisection pieces)
  long box_evaluations = 0;       // work: interpolant evaluations for bounds (pcb), model builds,
                                  // rule evaluations and PCB evaluations (taylor)
  bool terminated_early = false;  // taylor: the rest bounded by T̄·ε_max·(non-clear length)
};

// Certified integral along one ray. Thread-safe (per-thread scratch memory, reused).
CylCpResult cast_cylcp(const CylField& field, const render::Ray& ray, const CylCpOptions& options);

// Fine cells per coarse occupancy cell along r and y (and along φ the largest divisor of nphi not
// above it), per level, finest first. Chosen by measurement on the thesis-scale phase (256 × 481
// × 124, docs/results/thesis_scale.md): the walk of a level costs about as much per segment as
// a step costs per sample, so a single fine level (4) walks too long and a single coarse one
// (32) samples too much; {8, 32} beat {16}, {32}, {4, 16}, {4, 32}, {16, 64} and three-level
// {2, 8, 32}. On 124 half-planes the 32-level groups 31 of them (4 coarse half-planes: few φ
// crossings), the 8-level 4.
inline constexpr std::array<int, 2> kCylPcSkipBlocks = {8, 32};

// Uncertified piecewise-constant integral: steps of options.step from the entry point, the last
// one shortened to end exactly at the exit (march_piecewise_constant's lattice and arithmetic).
// Empty-space skipping: the ray walks the coarsest occupancy level (`levels`, finest first;
// default the field's) with the cylindrical DDA, its non-clear spans are walked again on the
// next finer level, and only the steps overlapping the finest level's non-clear spans are
// sampled. A skipped step's midpoint lies in clear coarse cells, where σ = ε = 0 exactly, so
// it would have added exactly 0 to the intensity and multiplied the transparency by exactly 1:
// the result is bit-for-bit the plain march's (with cutoff = 0). `samples` counts the steps
// sampled. Thread-safe.
PcResult cast_cylpc(const CylField& field, const render::Ray& ray, const PcOptions& options,
                    const std::vector<CylOccupancy>* levels = nullptr);

// Whole images, OpenMP over rows (dynamic schedule); every pixel from its own ray, so the image
// does not depend on the thread count. Layers as render_cp / render_pc: cylcp `estimate`,
// `lower`, `upper`, `error` (bounds rounded outward to float); cylpc `estimate`, `transparency`.
render::Image render_cylcp(const CylField& field, const render::Camera& camera, int width,
                           int height, const CylCpOptions& options, RenderStats* stats = nullptr,
                           bool show_progress = false);
render::Image render_cylpc(const CylField& field, const render::Camera& camera, int width,
                           int height, const PcOptions& options, bool show_progress = false);

// The world box of the volume (for Camera::framing / parse).
Eigen::AlignedBox3d cylindrical_bounds(const grid::CylindricalGrid& grid);

}  // namespace echo4d::recon
