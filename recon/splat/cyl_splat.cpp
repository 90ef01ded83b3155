#include "recon/splat/cyl_splat.h"

#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>

#include "render/util/error.h"

namespace echo4d::recon {
namespace {

constexpr double kPi = std::numbers::pi;
constexpr int kBandRows = 8;  // compositing unit of the row-band parallel loop

// A kernel ready to rasterise: filtered footprint, its inverse, amplitude and pixel box.
struct Splat {
  Eigen::Vector2d centre;
  Eigen::Matrix2d inverse;  // of the filtered covariance
  double extent = 0;        // ℓ after the filter's renormalisation
  double sigma = 0, emission = 0;
  double depth = 0;
  long order = 0;                        // tie-break: position in the kernel list
  int x0 = 0, x1 = -1, y0 = 0, y1 = -1;  // inclusive pixel box
};

// Westover's footprint table: w(m) = exp(−m²/2) / (1 − exp(−c²/2)) sampled uniformly in m², so
// the footprint truncated at m = c integrates to the untruncated Gaussian's 2π·sqrt(det).
class FootprintTable {
 public:
  explicit FootprintTable(int size) : values_(static_cast<std::size_t>(size)) {
    const double c2 = kFootprintCutoff * kFootprintCutoff;
    const double norm = 1.0 / (1.0 - std::exp(-0.5 * c2));
    step_ = c2 / (size - 1);
    for (int q = 0; q < size; ++q)
      values_[static_cast<std::size_t>(q)] = norm * std::exp(-0.5 * q * step_);
  }
  // m2 in [0, c²): linear interpolation between entries.
  double operator()(double m2) const {
    const double pos = m2 / step_;
    const auto q = std::min(static_cast<std::size_t>(pos), values_.size() - 2);
    const double frac = pos - static_cast<double>(q);
    return values_[q] + frac * (values_[q + 1] - values_[q]);
  }

 private:
  std::vector<double> values_;
  double step_ = 1;
};

// A sample that is splatted: data, not empty, and its centre kept by the cut-away.
bool is_data_sample(const grid::CylindricalVolume& v, int fs, int fe, int i, int j, int k,
                    const render::ClipRegion& clip) {
  if (v.coverage_at(i, j, k) == grid::kNotData) return false;
  if (v.at(fs, i, j, k) == 0.0f && v.at(fe, i, j, k) == 0.0f) return false;
  return !clip.active() || render::keeps(clip, v.grid().cartesian(i, j, k));
}

// Merges kernels by moment matching (see the header): V summed, σ·V and ε·V summed, V-weighted
// centroid and covariance.
SplatKernel merge(const std::vector<SplatKernel>& parts) {
  SplatKernel m;
  double sv = 0, ev = 0;
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();
  for (const SplatKernel& p : parts) {
    m.volume += p.volume;
    sv += p.sigma * p.volume;
    ev += p.emission * p.volume;
    centre += p.volume * p.centre;
  }
  ECHO4D_CHECK(m.volume > 0);
  m.centre = centre / m.volume;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const SplatKernel& p : parts) {
    const Eigen::Vector3d d = p.centre - m.centre;
    cov += p.volume * (p.covariance + d * d.transpose());
  }
  m.covariance = cov / m.volume;
  m.sigma = sv / m.volume;
  m.emission = ev / m.volume;
  return m;
}

double largest_sd_px(const Footprint& f) {
  const double largest =
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d>(f.covariance, Eigen::EigenvaluesOnly)
          .eigenvalues()
          .maxCoeff();
  return std::sqrt(std::max(largest, 0.0));
}

// The kernels of ring (i >= 1, j): one per non-empty data sample, or (hierarchical) merged groups
// of G adjacent φ samples with G the largest power of two dividing nφ whose merged footprints all
// have projected standard deviations <= merge_sd_px. `merged` counts samples that went into merged
// kernels.
std::vector<SplatKernel> ring_kernels(const grid::CylindricalVolume& v, int fs, int fe, int i,
                                      int j, const render::Camera& camera, int width, int height,
                                      const SplatOptions& options, long& merged) {
  const grid::CylindricalGrid& g = v.grid();
  int first_present = -1;
  for (int k = 0; k < g.nphi && first_present < 0; ++k)
    if (is_data_sample(v, fs, fe, i, j, k, options.clip)) first_present = k;
  if (first_present < 0) return {};  // most rings of a mapped echo volume are empty
  std::vector<SplatKernel> samples(static_cast<std::size_t>(g.nphi));
  std::vector<char> present(static_cast<std::size_t>(g.nphi), 0);
  for (int k = 0; k < g.nphi; ++k) {
    SplatKernel s = sample_kernel(g, i, j, k, options.overlap);
    if (is_data_sample(v, fs, fe, i, j, k, options.clip)) {
      s.sigma = v.at(fs, i, j, k);
      s.emission = v.at(fe, i, j, k);
      present[static_cast<std::size_t>(k)] = 1;
    }
    samples[static_cast<std::size_t>(k)] = s;  // empty ones take part in merges as zeros
  }
  std::vector<SplatKernel> best;
  int best_group = 1;
  // A cheap prune of the trial merges in the periphery: a merge's covariance holds its members'
  // mean covariance, and the members of a ring differ only by a rotation about the axis, so when
  // one member's footprint is already too large the merges are (almost surely) too. Where the
  // prune errs it only keeps the plain, more accurate splats.
  const bool may_merge =
      options.hierarchical &&
      largest_sd_px(project_kernel(samples[static_cast<std::size_t>(first_present)], camera, width,
                                   height)) <= options.merge_sd_px;
  if (may_merge) {
    for (int group = 2; group <= g.nphi && g.nphi % group == 0; group *= 2) {
      std::vector<SplatKernel> candidate;
      bool fits = true;
      for (int k0 = 0; k0 < g.nphi && fits; k0 += group) {
        const auto first = samples.begin() + k0;
        if (std::none_of(present.begin() + k0, present.begin() + k0 + group,
                         [](char c) { return c != 0; }))
          continue;  // an empty group: nothing to splat
        const SplatKernel m = merge(std::vector<SplatKernel>(first, first + group));
        const Footprint f = project_kernel(m, camera, width, height);
        fits = f.visible && largest_sd_px(f) <= options.merge_sd_px;
        candidate.push_back(m);
      }
      if (!fits) break;
      best = std::move(candidate);
      best_group = group;
    }
  }
  if (best_group > 1) {
    for (char c : present) merged += c;
    return best;
  }
  std::vector<SplatKernel> out;
  for (int k = 0; k < g.nphi; ++k)
    if (present[static_cast<std::size_t>(k)]) out.push_back(samples[static_cast<std::size_t>(k)]);
  return out;
}

// Filtered footprint, amplitude and pixel box; returns false if the splat is culled.
bool make_splat(const SplatKernel& kernel, const Footprint& f, const SplatOptions& options,
                int width, int height, Splat& s) {
  if (!f.visible || !(f.extent > 0)) return false;
  const Eigen::Matrix2d filtered =
      f.covariance + options.pixel_filter_variance * Eigen::Matrix2d::Identity();
  const double det = f.covariance.determinant(), det_filtered = filtered.determinant();
  if (!(det > 0) || !(det_filtered > 0)) return false;
  s.centre = f.centre;
  s.inverse = filtered.inverse();
  s.extent = f.extent * std::sqrt(det / det_filtered);
  s.sigma = kernel.sigma;
  s.emission = kernel.emission;
  s.depth = f.depth;
  const double hx = kFootprintCutoff * std::sqrt(filtered(0, 0));
  const double hy = kFootprintCutoff * std::sqrt(filtered(1, 1));
  // Pixel x's centre is x + 0.5: the box holds every centre within the ellipse's bounding box.
  const double bx0 = std::ceil(f.centre.x() - hx - 0.5), bx1 = std::floor(f.centre.x() + hx - 0.5);
  const double by0 = std::ceil(f.centre.y() - hy - 0.5), by1 = std::floor(f.centre.y() + hy - 0.5);
  if (bx1 < 0 || by1 < 0 || bx0 > width - 1 || by0 > height - 1) return false;
  s.x0 = static_cast<int>(std::max(bx0, 0.0));
  s.x1 = static_cast<int>(std::min(bx1, width - 1.0));
  s.y0 = static_cast<int>(std::max(by0, 0.0));
  s.y1 = static_cast<int>(std::min(by1, height - 1.0));
  return s.x0 <= s.x1 && s.y0 <= s.y1;
}

// Composites the splats (already in visibility order) into rows [row0, row1) front to back.
long composite_band(const std::vector<Splat>& splats, const FootprintTable& table, int width,
                    int row0, int row1, std::vector<double>& intensity,
                    std::vector<double>& transparency) {
  const double c2 = kFootprintCutoff * kFootprintCutoff;
  long updates = 0;
  for (const Splat& s : splats) {
    if (s.y1 < row0 || s.y0 >= row1) continue;
    const int ya = std::max(s.y0, row0), yb = std::min(s.y1, row1 - 1);
    for (int y = ya; y <= yb; ++y) {
      const double dy = y + 0.5 - s.centre.y();
      for (int x = s.x0; x <= s.x1; ++x) {
        const double dx = x + 0.5 - s.centre.x();
        const double m2 =
            s.inverse(0, 0) * dx * dx + 2 * s.inverse(0, 1) * dx * dy + s.inverse(1, 1) * dy * dy;
        if (!(m2 < c2)) continue;
        const double path = s.extent * table(m2);  // ℓ·w: this kernel's share of the ray (mm)
        const double tau = s.sigma * path;
        const double alpha = -std::expm1(-tau);
        const double colour = s.sigma > 0 ? (s.emission / s.sigma) * alpha : s.emission * path;
        const std::size_t n = static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
                              static_cast<std::size_t>(x);
        intensity[n] += transparency[n] * colour;  // over: [I, T] ← [I + T·I_n, T·T_n]
        transparency[n] *= 1.0 - alpha;
        ++updates;
      }
    }
  }
  return updates;
}

// σ and ε of every data sample must be finite and >= 0 (the model's premise); not-data samples
// are never read, so they may hold anything.
void check_fields(const grid::CylindricalVolume& v, int fs, int fe) {
  const grid::CylindricalGrid& g = v.grid();
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        if (v.coverage_at(i, j, k) == grid::kNotData) continue;
        for (int f : {fs, fe}) {
          const float x = v.at(f, i, j, k);
          if (!std::isfinite(x) || x < 0)
            throw InputError("splat: field '" + v.field_names()[static_cast<std::size_t>(f)] +
                             "' at sample (i, j, k) = (" + std::to_string(i) + ", " +
                             std::to_string(j) + ", " + std::to_string(k) + ") is " +
                             std::to_string(x) + "; σ and ε must be finite and >= 0");
        }
      }
}

// Every kernel of the volume, in a fixed order (axis points, then rings by j, i).
std::vector<SplatKernel> volume_kernels(const grid::CylindricalVolume& volume,
                                        const render::Camera& camera, int width, int height,
                                        const SplatOptions& options, long& merged,
                                        const render::RenderControl& control) {
  const grid::CylindricalGrid& g = volume.grid();
  const int fs = volume.field_index("absorption"), fe = volume.field_index("emission");
  check_fields(volume, fs, fe);
  std::vector<SplatKernel> kernels;
  for (int j = 0; j < g.ny; ++j) {
    if (!is_data_sample(volume, fs, fe, 0, j, 0, options.clip)) continue;
    SplatKernel axis = sample_kernel(g, 0, j, 0, options.overlap);
    axis.sigma = volume.at(fs, 0, j, 0);
    axis.emission = volume.at(fe, 0, j, 0);
    if (axis.volume > 0) kernels.push_back(axis);
  }
  const int rings = (g.nr - 1) * g.ny;
  std::vector<std::vector<SplatKernel>> per_ring(static_cast<std::size_t>(std::max(rings, 0)));
  std::vector<long> merged_per_ring(per_ring.size(), 0);
  render::for_each_row<render::NoScratch>(rings, control, [&](int ring, render::NoScratch&) {
    const int j = ring / (g.nr - 1), i = 1 + ring % (g.nr - 1);
    const auto r = static_cast<std::size_t>(ring);
    per_ring[r] =
        ring_kernels(volume, fs, fe, i, j, camera, width, height, options, merged_per_ring[r]);
  });
  for (auto& r : per_ring) kernels.insert(kernels.end(), r.begin(), r.end());
  merged = 0;
  for (const long m : merged_per_ring) merged += m;
  return kernels;
}

}  // namespace

void SplatOptions::validate() const {
  if (!std::isfinite(overlap) || overlap < 0 || overlap > 0.95)
    throw InputError("splat: overlap must be in [0, 0.95], got " + std::to_string(overlap));
  if (!std::isfinite(merge_sd_px) || !(merge_sd_px > 0))
    throw InputError("splat: merge size (px) must be finite and > 0");
  if (footprint_table_size < 2 || footprint_table_size > (1 << 24))
    throw InputError("splat: footprint table size must be in [2, 2^24]");
  if (!std::isfinite(pixel_filter_variance) || pixel_filter_variance < 0)
    throw InputError("splat: pixel filter variance must be finite and >= 0");
}

std::string SplatOptions::to_string() const {
  std::ostringstream s;
  s << "overlap=" << overlap << " hierarchical=" << (hierarchical ? 1 : 0)
    << " merge_sd_px=" << merge_sd_px << " footprint_table_size=" << footprint_table_size
    << " pixel_filter_variance=" << pixel_filter_variance;
  return s.str();
}

double sample_volume(const grid::CylindricalGrid& g, int i, int j) {
  if (g.nr < 2 || g.ny < 2) return 0;  // a grid without thickness has no volume
  // ∫ of the y tent: half at the two ends of the sampled depths.
  const double wy = (j == 0 || j == g.ny - 1) ? 0.5 * g.dy : g.dy;
  const double dr = g.dr;
  if (i == 0) return kPi * dr * dr / 3.0 * wy;  // 2π ∫_0^Δr (1 − r/Δr) r dr
  const double r = g.r(i);
  // ∫ tent(r)·r dr: symmetric inside, one-sided at the outer radius.
  const double wr = (i == g.nr - 1) ? dr * (0.5 * r - dr / 6.0) : r * dr;
  return wr * wy * g.dphi();
}

SplatKernel sample_kernel(const grid::CylindricalGrid& g, int i, int j, int k, double overlap) {
  // Support radius Δ/(2(1 − f)) holds kFootprintCutoff standard deviations.
  const double scale = 1.0 / (2.0 * (1.0 - overlap) * kFootprintCutoff);
  const double phi = g.phi(k);
  const Eigen::Vector3d radial(std::cos(phi), 0, std::sin(phi));
  const Eigen::Vector3d tangent(-std::sin(phi), 0, std::cos(phi));
  const Eigen::Vector3d axial = Eigen::Vector3d::UnitY();
  const double arc = i == 0 ? g.dr : g.r(i) * g.dphi();
  const double sr = scale * g.dr, sy = scale * g.dy, st = scale * arc;
  SplatKernel kernel;
  kernel.centre = g.cartesian(i, j, k);
  kernel.covariance = sr * sr * radial * radial.transpose() + sy * sy * axial * axial.transpose() +
                      st * st * tangent * tangent.transpose();
  kernel.volume = (i == 0 && g.wrap_k(k) != 0) ? 0.0 : sample_volume(g, i, j);
  return kernel;
}

Footprint project_kernel(const SplatKernel& kernel, const render::Camera& camera, int width,
                         int height) {
  const Eigen::Vector3d& f = camera.forward();
  const Eigen::Vector3d& right = camera.right();
  const Eigen::Vector3d& up = camera.up();
  const Eigen::Vector3d d = kernel.centre - camera.eye();
  const double z = d.dot(f);
  Footprint out;
  Eigen::Matrix<double, 2, 3> jacobian;
  Eigen::Vector3d omega;  // ray direction through the centre
  if (camera.projection() == render::Camera::Projection::orthographic) {
    const double scale = height / camera.ortho_height();
    out.visible = z > 0;
    out.centre = {0.5 * width + scale * d.dot(right), 0.5 * height - scale * d.dot(up)};
    jacobian.row(0) = scale * right.transpose();
    jacobian.row(1) = -scale * up.transpose();
    omega = f;
    out.depth = z;
  } else {
    const double tan_half = std::tan(0.5 * camera.fov_degrees() * kPi / 180.0);
    const double scale = height / (2.0 * tan_half);  // px per unit of (lateral / depth)
    out.visible = z > 1e-12 * d.norm() && z > 0;
    if (!out.visible) return out;
    const double a = d.dot(right), b = d.dot(up);
    out.centre = {0.5 * width + scale * a / z, 0.5 * height - scale * b / z};
    // ∂(a/z)/∂x = (right·z − a·f) / z², likewise for b.
    jacobian.row(0) = scale * (right.transpose() * z - a * f.transpose()) / (z * z);
    jacobian.row(1) = -scale * (up.transpose() * z - b * f.transpose()) / (z * z);
    omega = d.normalized();
    out.depth = d.norm();
  }
  out.covariance = jacobian * kernel.covariance * jacobian.transpose();
  // The kernel's line integral along ω: a 2D Gaussian over the plane ⟂ ω with covariance
  // Q Σ Qᵀ (Q: an orthonormal basis of that plane), peak V / (2π sqrt(det)).
  const Eigen::Vector3d b1 = omega.unitOrthogonal();
  const Eigen::Vector3d b2 = omega.cross(b1);
  Eigen::Matrix<double, 2, 3> q;
  q.row(0) = b1.transpose();
  q.row(1) = b2.transpose();
  const double det_plane = (q * kernel.covariance * q.transpose()).determinant();
  out.extent = det_plane > 0 ? kernel.volume / (2 * kPi * std::sqrt(det_plane)) : 0.0;
  return out;
}

render::Image render_splat(const grid::CylindricalVolume& volume, const render::Camera& camera,
                           int width, int height, const SplatOptions& options, SplatStats* stats,
                           const render::RenderControl& control) {
  options.validate();
  render::Image image(width, height);
  long merged = 0;
  // Kernel building and projection are checked for cancellation; only the compositing of the
  // bands (most of the time) reports progress.
  const std::vector<SplatKernel> kernels =
      volume_kernels(volume, camera, width, height, options, merged, control.quiet());

  const long n_kernels = static_cast<long>(kernels.size());
  std::vector<Splat> projected(kernels.size());
  std::vector<char> kept(kernels.size(), 0);
  constexpr long kChunk = 4096;  // kernels per driver row
  render::for_each_row<render::NoScratch>(
      static_cast<int>((n_kernels + kChunk - 1) / kChunk), control.quiet(),
      [&](int chunk, render::NoScratch&) {
        const long end = std::min(n_kernels, (chunk + 1) * kChunk);
        for (long n = chunk * kChunk; n < end; ++n) {
          const auto u = static_cast<std::size_t>(n);
          const Footprint f = project_kernel(kernels[u], camera, width, height);
          kept[u] = make_splat(kernels[u], f, options, width, height, projected[u]) ? 1 : 0;
          projected[u].order = n;
        }
      });
  std::vector<Splat> splats;
  splats.reserve(kernels.size());
  for (std::size_t n = 0; n < kernels.size(); ++n)
    if (kept[n]) splats.push_back(projected[n]);
  // A total order (depth, then list position), so the sequence never depends on the sort's or
  // the threads' whims.
  std::sort(splats.begin(), splats.end(), [](const Splat& a, const Splat& b) {
    return a.depth != b.depth ? a.depth < b.depth : a.order < b.order;
  });

  const FootprintTable table(options.footprint_table_size);
  std::vector<double> intensity(image.pixel_count(), 0.0), transparency(image.pixel_count(), 1.0);
  const int bands = (height + kBandRows - 1) / kBandRows;
  std::vector<long> band_updates(static_cast<std::size_t>(bands), 0);
  render::for_each_row<render::NoScratch>(
      bands, control.labelled("splat"), [&](int band, render::NoScratch&) {
        band_updates[static_cast<std::size_t>(band)] =
            composite_band(splats, table, width, band * kBandRows,
                           std::min(height, (band + 1) * kBandRows), intensity, transparency);
      });
  long updates = 0;
  for (const long u : band_updates) updates += u;

  std::vector<float>& est = image.add_layer("estimate");
  std::vector<float>& trans = image.add_layer("transparency");
  for (std::size_t n = 0; n < image.pixel_count(); ++n) {
    est[n] = static_cast<float>(intensity[n]);
    trans[n] = static_cast<float>(transparency[n]);
  }
  if (stats) {
    *stats = SplatStats{};
    const grid::CylindricalGrid& g = volume.grid();
    const int fs = volume.field_index("absorption"), fe = volume.field_index("emission");
    for (int j = 0; j < g.ny; ++j) {
      stats->samples += is_data_sample(volume, fs, fe, 0, j, 0, options.clip) ? 1 : 0;
      for (int k = 0; k < g.nphi; ++k)
        for (int i = 1; i < g.nr; ++i)
          stats->samples += is_data_sample(volume, fs, fe, i, j, k, options.clip);
    }
    stats->splats = n_kernels;
    stats->merged_samples = merged;
    stats->saved_splats = stats->samples - n_kernels;
    stats->culled = n_kernels - static_cast<long>(splats.size());
    stats->pixel_updates = updates;
  }
  return image;
}

}  // namespace echo4d::recon
