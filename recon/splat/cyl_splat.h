// Method 2 of the cylindrical comparison (thesis §6, method notes §7): Westover-style elliptical
// splatting of a cylindrical σ, ε volume (fields "absorption", "emission").
//
// The model. Every data sample n (position p_n, values σ_n, ε_n) carries the volume weight V_n of
// its trilinear-cylindrical basis function, V_n = ∫ h_n dV (r·Δr·Δy·Δφ inside, less at the grid's
// r and y ends; the axis point of row j carries the whole disc around the axis, π·Δr²/3·Δy), so
// Σ_n f_n V_n is EXACTLY the volume integral of the trilinear (r, y, φ) interpolant of f. Its
// reconstruction kernel is the normalised 3D Gaussian N(x; p_n, Σ_n) scaled by V_n, with axes
//   radial  (cos φ, 0, sin φ)   standard deviation s·Δr
//   axial   (0, 1, 0)           s·Δy
//   tangent (−sin φ, 0, cos φ)  s·r·Δφ (the local arc spacing; s·Δr at the axis r = 0)
// where s follows from the overlap fraction f (below). The kernel's line integral along a ray is a
// 2D Gaussian over the image: for ray direction ω through the kernel's centre, the peak
//   ℓ_n = V_n / (2π·sqrt(det C_n)),  C_n = Σ_n projected onto the plane ⟂ ω,
// is the kernel's "extent along the ray" (a length: the integral of V_n·N along the central ray),
// and at pixel u the line integral is ℓ_n·w(m), w the footprint profile exp(−m²/2) at the
// Mahalanobis radius m of u in the projected ellipse J Σ_n Jᵀ (J: the Jacobian of the camera's
// projection at p_n, so the ellipse is the correct one per sample and view also in perspective).
// The footprint comes from a precomputed table of w indexed by m² (Westover), truncated at
// m = kFootprintCutoff and renormalised so the truncated footprint keeps the full integral.
//
// Each sample is treated along the ray as a homogeneous slab of σ_n, ε_n of optical thickness
// τ = σ_n·ℓ_n·w: its exact emission–absorption integral is (ε_n/σ_n)·(1 − e^{−τ}) (ε_n·ℓ_n·w as
// σ_n → 0) with transparency e^{−τ}, and samples are composited front to back (sorted by
// distance from the eye, or depth for an orthographic camera) with the over operator
// [I, T] ← [I + T·I_n, T·T_n]. This approximates the volume rendering integral of the Gaussian
// reconstruction Σ V_n ε_n N_n, Σ V_n σ_n N_n: exact for an optically thin medium (the image is
// then the sum of the kernels' line integrals, so the image integral is Σ ε_n V_n = ∫ε dV for an
// orthographic camera), approximate where kernels overlap in depth (each kernel is attenuated as
// a whole by those sorted in front of its centre, not point by point).
//
// Anti-aliasing (EWA, Zwicker et al.): a footprint far below a pixel would be missed or hit by
// the pixel centres at random; each projected covariance gets `pixel_filter_variance` px² added
// (a Gaussian low-pass the size of a pixel) with ℓ scaled so the footprint's integral is kept.
//
// Hierarchical splatting (Laur–Hanrahan, thesis §6): near the axis, rings of samples (fixed i, j)
// whose projected footprints are below a pixel are merged in groups of G adjacent φ samples
// (G doubling while nφ/G stays whole) into one kernel: weights V summed, σ·V and ε·V summed (so
// the thin-medium total is unchanged), centre the V-weighted centroid and covariance the
// moment-matched combination mean(Σ_n + (p_n − p̄)(p_n − p̄)ᵀ) (conservative: it covers the
// group). A ring takes the largest G for which every merged kernel's footprint is below a pixel:
// its largest projected standard deviation is at most `merge_sd_px` (default 0.5 px: such a
// footprint is about one pixel across at half maximum, and the 0.3 px² pixel filter already
// dominates its shape, so merging changes the picture little).
//
// Parallelism: projection is OpenMP over samples; the sort uses a total order (depth, then sample
// index); compositing is OpenMP over bands of image rows, each band taking every splat in the same
// sorted order, so the image is bit-identical for any thread count.
#pragma once

#include <Eigen/Core>
#include <cstddef>
#include <string>
#include <vector>

#include "recon/grid/cylindrical.h"
#include "render/camera.h"
#include "render/clip_region.h"
#include "render/image.h"
#include "render/image_driver.h"

namespace echo4d::recon {

// The footprint table ends at Mahalanobis radius 2.5: beyond, exp(−m²/2) < 4.4% of the peak and
// 4.4% of the mass (renormalised away).
inline constexpr double kFootprintCutoff = 2.5;

struct SplatOptions {
  // Fraction f of a kernel's support (radius kFootprintCutoff standard deviations) shared with its
  // neighbour one spacing Δ away: support radius R = Δ / (2(1 − f)), standard deviation
  // R / kFootprintCutoff. f in [0, 0.95]; the default 0.6 gives s = 0.5 (σ_kernel = Δ/2: ripple
  // of a constant field ~1.4%).
  double overlap = 0.6;
  bool hierarchical = false;
  double merge_sd_px = 0.5;         // hierarchical: largest projected standard deviation of a merge
  int footprint_table_size = 1024;  // entries over m² in [0, kFootprintCutoff²], >= 2
  double pixel_filter_variance = 0.3;  // px², >= 0 (0: no anti-aliasing low-pass)
  // Cut-away (render/clip_region.h): only samples whose centre it keeps are splatted (before any
  // merge), so a kernel is kept or dropped whole: the cut is as sharp as the kernels are wide.
  render::ClipRegion clip = {};

  // Throws InputError unless every option is finite and in range.
  void validate() const;
  std::string to_string() const;
};

struct SplatStats {
  long samples = 0;         // non-empty data samples (the splats of a plain render)
  long splats = 0;          // kernels projected and composited (after merging)
  long merged_samples = 0;  // samples that went into merged kernels
  long saved_splats = 0;    // samples − splats (the hierarchy's saving)
  long culled = 0;          // kernels behind the eye or entirely outside the image
  long pixel_updates = 0;   // footprint pixels composited
};

// One kernel: centre, 3D covariance (mm²), volume weight and the weighted σ·V, ε·V.
struct SplatKernel {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  Eigen::Matrix3d covariance = Eigen::Matrix3d::Identity();
  double volume = 0;    // V (mm³)
  double sigma = 0;     // σ of the kernel (σ·V summed / V when merged)
  double emission = 0;  // ε likewise
};

// A kernel projected by the camera. Pixel coordinates as render::Camera: x right, y down, pixel
// (x, y) centred at (x + 0.5, y + 0.5).
struct Footprint {
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();          // px
  Eigen::Matrix2d covariance = Eigen::Matrix2d::Identity();  // J Σ Jᵀ, px², before the filter
  double extent = 0;     // ℓ: line integral of V·N along the central ray (mm), before the filter
  double depth = 0;      // visibility key: distance from the eye (perspective) or along forward
  bool visible = false;  // in front of the eye (plane)
};

// The volume weight V_n of sample (i, j, k) (the axis point i = 0 of row j: the whole disc;
// by convention its k = 0 sample carries it and the others 0).
double sample_volume(const grid::CylindricalGrid& grid, int i, int j);

// Sample (i, j, k)'s kernel (geometry and V; σ, ε left 0) for the given overlap fraction.
SplatKernel sample_kernel(const grid::CylindricalGrid& grid, int i, int j, int k, double overlap);

// Projects a kernel (perspective or orthographic) for a width × height image.
Footprint project_kernel(const SplatKernel& kernel, const render::Camera& camera, int width,
                         int height);

// Layer "estimate" (and "transparency", the composited T). Throws InputError if the volume lacks
// fields "absorption" and "emission", a data sample's σ or ε is negative or not finite, or the
// options are bad.
render::Image render_splat(const grid::CylindricalVolume& volume, const render::Camera& camera,
                           int width, int height, const SplatOptions& options = {},
                           SplatStats* stats = nullptr, const render::RenderControl& control = {});

}  // namespace echo4d::recon
