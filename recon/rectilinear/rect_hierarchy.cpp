#include "recon/rectilinear/rect_hierarchy.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "render/float_bits.h"
#include "render/image.h"

namespace echo4d::recon {

RectHierarchy::RectHierarchy(const grid::RectVolume& volume, Options options)
    : volume_(&volume),
      layout_(options.adaptive_planes
                  ? KdLayout(AdaptiveLayout(volume, options.adaptive))
                  : KdLayout(HierarchyLayout(volume.cells(), options.implicit_levels))) {
  const std::size_t count = layout_.stored_count();
  stored_.resize(count);
  has_linear_ = options.first_order;
  has_ratio_ = options.emission_ratio;
  if (has_linear_ || has_ratio_) extra_.resize(count);
  if (layout_.adaptive() && options.first_order && options.multilinear) multilinear_.resize(count);
  if (layout_.adaptive())
    build_adaptive(options.parallel);
  else
    build(options.parallel);
}

std::size_t RectHierarchy::memory_bytes() const {
  return stored_.capacity() * sizeof(StoredFieldBounds) + extra_.capacity() * sizeof(StoredExtra) +
         multilinear_.capacity() * sizeof(StoredMultilinear) + layout_.memory_bytes() +
         sizeof(*this);
}

FieldBounds RectHierarchy::bounds(const HierarchyNode& node) const {
  return bounds(node, box(node));
}

RatioBound RectHierarchy::emission_ratio(const HierarchyNode& node) const {
  RatioBound ratio;
  if (!has_ratio_) return ratio;
  // Below the stored depths, the deepest stored ancestor's ratio (valid in every sub-box):
  // computing the node's own from its samples cost AEB ~8% on the cloud at 1% for bounds that
  // were no tighter there (measured: the same quadrature counts; on the cloud's bars the ratio
  // is 1 at every depth).
  const StoredRatio& r = extra_[layout_.ancestor_slot(node, nullptr)].ratio;
  if (r.lower <= r.upper) {  // else no sample with σ > 0: nothing to say
    ratio.lower = r.lower;
    ratio.upper = r.upper;
  }
  return ratio;
}

LinearBound RectHierarchy::linear_sigma(const HierarchyNode& node) const {
  LinearBound out;
  if (!has_linear_) return out;
  CellBox b;
  const StoredLinear& l = extra_[layout_.ancestor_slot(node, &b)].linear;
  out.valid = true;
  out.value = l.value;
  out.deviation = l.deviation;
  for (int a = 0; a < 3; ++a) {
    out.centre[a] = 0.5 * (b.lo[a] + b.hi[a]);  // exact: half-integers
    out.gradient[a] = l.gradient[a];
  }
  return out;
}

LinearBound RectHierarchy::linear_sigma(const HierarchyNode& node, const CellBox& b) const {
  if (!has_linear_ || is_stored(node)) return linear_sigma(node);
  const StoredLinear l = linear_from_samples(b);
  LinearBound out;
  out.valid = true;
  out.value = l.value;
  out.deviation = l.deviation;
  for (int a = 0; a < 3; ++a) {
    out.centre[a] = 0.5 * (b.lo[a] + b.hi[a]);  // as linear_from_samples fitted it
    out.gradient[a] = l.gradient[a];
  }
  return out;
}

RectHierarchy::StoredLinear RectHierarchy::linear_from_samples(const CellBox& b) const {
  const grid::RectVolume& v = *volume_;
  const std::vector<double>& sigma = v.sigma_values();
  std::array<double, 3> c{}, n{};
  for (int a = 0; a < 3; ++a) {
    c[a] = 0.5 * (b.lo[a] + b.hi[a]);
    n[a] = b.hi[a] - b.lo[a] + 1;  // samples along the axis, >= 2
  }
  // Least squares on a full tensor grid of samples decouples: the value at the centre is the
  // mean and each gradient component is Σ(x − c)·s / Σ(x − c)² (the fit only needs to be good;
  // the deviation below is what is certified).
  double sum = 0, sx = 0, sy = 0, sz = 0;
  for (int k = b.lo[2]; k <= b.hi[2]; ++k)
    for (int j = b.lo[1]; j <= b.hi[1]; ++j)
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double s = sigma[v.index(i, j, k)];
        sum += s;
        sx += (i - c[0]) * s;
        sy += (j - c[1]) * s;
        sz += (k - c[2]) * s;
      }
  const auto second_moment = [&](int a) { return n[a] * (n[a] * n[a] - 1) / 12; };
  const double count = n[0] * n[1] * n[2];
  StoredLinear l;
  l.value = static_cast<float>(sum / count);
  l.gradient[0] = static_cast<float>(sx / (second_moment(0) * n[1] * n[2]));
  l.gradient[1] = static_cast<float>(sy / (second_moment(1) * n[0] * n[2]));
  l.gradient[2] = static_cast<float>(sz / (second_moment(2) * n[0] * n[1]));
  // The deviation of the float model, evaluated in double: (x − c) is exact (half-integers) and
  // each float × (x − c) product is exact (24 + 29 bits for axes below 2^28 cells), the three
  // additions and the
  // subtraction round by at most 2^-53 of the magnitudes involved each; 2^-48 of their sum
  // covers all of them with room.
  double deviation = 0;
  for (int k = b.lo[2]; k <= b.hi[2]; ++k)
    for (int j = b.lo[1]; j <= b.hi[1]; ++j)
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double s = sigma[v.index(i, j, k)];
        const double gx = l.gradient[0] * (i - c[0]), gy = l.gradient[1] * (j - c[1]),
                     gz = l.gradient[2] * (k - c[2]);
        const double model = static_cast<double>(l.value) + gx + gy + gz;
        const double slack = 0x1p-48 * (std::fabs(l.value) + std::fabs(gx) + std::fabs(gy) +
                                        std::fabs(gz) + std::fabs(s));
        deviation = std::max(deviation, std::fabs(s - model) + slack);
      }
  l.deviation = render::float_up(render::next_up(deviation));
  return l;
}

FieldBounds RectHierarchy::bounds_from_samples(const CellBox& b, StoredRatio* ratio) const {
  const grid::RectVolume& v = *volume_;
  constexpr double inf = std::numeric_limits<double>::infinity();
  double s_min = inf, s_max = 0, e_min = inf, e_max = 0, s_sum = 0, e_sum = 0;
  // Raw row pointers: this runs for every implicit node AEB touches (most of its nodes), so
  // the per-sample index arithmetic showed in profiles. Same summation order as a plain
  // triple loop, so the bounds and means are unchanged.
  const double* sigma = v.sigma_values().data();
  const double* emission = v.emission_values().data();
  // Sample weight = number of the box's cells sharing it, per axis 1 at the ends, 2 inside
  // (1 per end of a one-cell-wide axis): Σ w·v / (8·cells) is the mean over cells of the
  // cells' corner means.
  for (int k = b.lo[2]; k <= b.hi[2]; ++k) {
    const int wk = (k > b.lo[2]) + (k < b.hi[2]);
    for (int j = b.lo[1]; j <= b.hi[1]; ++j) {
      const int wjk = wk * ((j > b.lo[1]) + (j < b.hi[1]));
      const std::size_t row = v.index(b.lo[0], j, k);
      const double* srow = sigma + row;
      const double* erow = emission + row;
      const int count = b.hi[0] - b.lo[0];
      for (int i = 0; i <= count; ++i) {
        const double w = wjk * ((i > 0) + (i < count));
        const double s = srow[i], e = erow[i];
        s_min = std::min(s_min, s);
        s_max = std::max(s_max, s);
        e_min = std::min(e_min, e);
        e_max = std::max(e_max, e);
        s_sum += w * s;
        e_sum += w * e;
      }
    }
  }
  if (ratio) {
    // A second pass only for the ratio (its divisions would slow the common path), rounded
    // outward: ε/σ is one correctly rounded division, so one step each way encloses it.
    double r_lo = inf, r_hi = 0;
    for (int k = b.lo[2]; k <= b.hi[2]; ++k)
      for (int j = b.lo[1]; j <= b.hi[1]; ++j) {
        const std::size_t row = v.index(b.lo[0], j, k);
        for (int i = 0; i <= b.hi[0] - b.lo[0]; ++i) {
          const double s = sigma[row + static_cast<std::size_t>(i)];
          const double e = emission[row + static_cast<std::size_t>(i)];
          if (s > 0) {
            const double q = e / s;
            r_lo = std::min(r_lo, std::max(0.0, render::next_down(q)));
            r_hi = std::max(r_hi, render::next_up(q));
          } else if (e != 0 || s != 0) {  // ε > 0 = σ (or negative data): no finite ratio
            r_lo = 0;
            r_hi = inf;
          }
        }
      }
    ratio->lower = r_lo == inf ? std::numeric_limits<float>::infinity() : render::float_down(r_lo);
    ratio->upper = r_hi == inf ? std::numeric_limits<float>::infinity() : render::float_up(r_hi);
  }
  const double norm = 1.0 / (8.0 * static_cast<double>(b.cell_count()));
  return {{s_min, std::clamp(s_sum * norm, s_min, s_max), s_max},
          {e_min, std::clamp(e_sum * norm, e_min, e_max), e_max}};
}

void RectHierarchy::build(bool parallel) {
  const auto from_samples = [&](const CellBox& b) { return bounds_from_samples(b, nullptr); };
  const HierarchyLayout& balanced = layout_.balanced_layout();
  build_stored_bounds(balanced, parallel, stored_, from_samples,
                      [&](const HierarchyNode& node, std::size_t slot) {
                        if (has_linear_) extra_[slot].linear = linear_from_samples(box(node));
                        if (!has_ratio_) return;
                        // Bottom-up like the zero-order bounds: the deepest stored depth from its
                        // samples, the others from their children (already done), min of lowers and
                        // max of uppers.
                        if (node.depth == balanced.stored_depths() - 1) {
                          bounds_from_samples(box(node), &extra_[slot].ratio);
                          return;
                        }
                        const Split sp = balanced.split(node);
                        StoredRatio r = extra_[balanced.storage_index(sp.low)].ratio;
                        if (sp.has_high) {
                          const StoredRatio& h = extra_[balanced.storage_index(sp.high)].ratio;
                          r.lower = std::min(r.lower, h.lower);
                          r.upper = std::max(r.upper, h.upper);
                        }
                        extra_[slot].ratio = r;
                      });
}

void RectHierarchy::build_adaptive(bool parallel) {
  const AdaptiveLayout& layout = layout_.adaptive_layout();
  // Bottom-up: a stored leaf from its samples (and its ratio bounds in the same pass), every
  // other node from its two stored children (min of mins, max of maxes, means weighted by cell
  // counts; the children's floats are already outward), as build_stored_bounds does for the
  // balanced layout. σ models are fitted to each node's own samples.
  layout.build_bottom_up(parallel, [&](const HierarchyNode& node, std::size_t slot, bool leaf) {
    const CellBox b = layout.stored_box(slot);
    StoredRatio ratio{};
    FieldBounds f;
    if (leaf) {
      f = bounds_from_samples(b, has_ratio_ ? &ratio : nullptr);
    } else {
      const Split sp = layout.split(node);
      const std::size_t lo = layout.storage_index(sp.low), hi = layout.storage_index(sp.high);
      f = stored_[lo].load();
      const FieldBounds h = stored_[hi].load();
      const double wl = static_cast<double>(layout.stored_box(lo).cell_count());
      const double wh = static_cast<double>(layout.stored_box(hi).cell_count());
      for (auto [a, c] : {std::pair{&f.sigma, &h.sigma}, std::pair{&f.emission, &h.emission}}) {
        a->lower = std::min(a->lower, c->lower);
        a->upper = std::max(a->upper, c->upper);
        a->mean = std::clamp((wl * a->mean + wh * c->mean) / (wl + wh), a->lower, a->upper);
      }
      if (has_ratio_) {
        ratio = extra_[lo].ratio;
        ratio.lower = std::min(ratio.lower, extra_[hi].ratio.lower);
        ratio.upper = std::max(ratio.upper, extra_[hi].ratio.upper);
      }
    }
    stored_[slot] = StoredFieldBounds::quantise(f);
    if (has_ratio_) extra_[slot].ratio = ratio;
    if (has_linear_) extra_[slot].linear = linear_from_samples(b);
    if (!multilinear_.empty()) multilinear_[slot] = multilinear_from_samples(b);
  });
}

MultilinearBound RectHierarchy::multilinear_sigma(const HierarchyNode& node) const {
  MultilinearBound out;
  if (multilinear_.empty() || !is_stored(node)) return out;
  const std::size_t slot = layout_.storage_index(node);
  const StoredMultilinear& m = multilinear_[slot];
  out.valid = true;
  out.box = layout_.adaptive_layout().stored_box(slot);
  for (int c = 0; c < 8; ++c) out.corner[static_cast<std::size_t>(c)] = m.corner[c];
  out.deviation = m.deviation;
  return out;
}

RectHierarchy::StoredMultilinear RectHierarchy::multilinear_from_samples(const CellBox& b) const {
  const grid::RectVolume& v = *volume_;
  const std::vector<double>& sigma = v.sigma_values();
  std::array<double, 3> c{}, n{}, half{};
  for (int a = 0; a < 3; ++a) {
    c[a] = 0.5 * (b.lo[a] + b.hi[a]);
    n[a] = b.hi[a] - b.lo[a] + 1;  // samples along the axis, >= 2
    half[a] = 0.5 * (b.hi[a] - b.lo[a]);
  }
  // Least squares on a full tensor grid of samples with the basis X^a·Y^b·Z^c (a, b, c ∈ {0, 1},
  // X = x − centre): the basis is orthogonal there, so each coefficient is Σ s·φ / Σ φ² (the fit
  // only needs to be good; the deviation below is what is certified).
  std::array<double, 8> sum{};
  for (int k = b.lo[2]; k <= b.hi[2]; ++k)
    for (int j = b.lo[1]; j <= b.hi[1]; ++j)
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double s = sigma[v.index(i, j, k)];
        const double x = i - c[0], y = j - c[1], z = k - c[2];
        sum[0] += s;
        sum[1] += x * s;
        sum[2] += y * s;
        sum[3] += x * y * s;
        sum[4] += z * s;
        sum[5] += x * z * s;
        sum[6] += y * z * s;
        sum[7] += x * y * z * s;
      }
  const auto second_moment = [&](int a) { return n[a] * (n[a] * n[a] - 1) / 12; };
  std::array<double, 8> coefficient{};
  for (int t = 0; t < 8; ++t) {
    double norm = 1;
    for (int a = 0; a < 3; ++a) norm *= (t >> a) & 1 ? second_moment(a) : n[a];
    coefficient[static_cast<std::size_t>(t)] = sum[static_cast<std::size_t>(t)] / norm;
  }
  // The model's values at the box corners (X = ±half), stored as floats.
  StoredMultilinear m{};
  for (int corner = 0; corner < 8; ++corner) {
    double value = 0;
    for (int t = 0; t < 8; ++t) {
      double phi = coefficient[static_cast<std::size_t>(t)];
      for (int a = 0; a < 3; ++a)
        if ((t >> a) & 1) phi *= (corner >> a) & 1 ? half[a] : -half[a];
      value += phi;
    }
    m.corner[corner] = static_cast<float>(value);
  }
  // The deviation of the float model, evaluated in double as its users do (trilinear weights
  // from u = (x − lo)/(hi − lo)): a few dozen roundings of magnitudes up to Σ|corner| and |s|;
  // 2^-46 of their sum covers them with room.
  double magnitude = 0;
  for (float f : m.corner) magnitude += std::fabs(static_cast<double>(f));
  double deviation = 0;
  for (int k = b.lo[2]; k <= b.hi[2]; ++k)
    for (int j = b.lo[1]; j <= b.hi[1]; ++j)
      for (int i = b.lo[0]; i <= b.hi[0]; ++i) {
        const double s = sigma[v.index(i, j, k)];
        const double u[3] = {(i - b.lo[0]) / (2 * half[0]), (j - b.lo[1]) / (2 * half[1]),
                             (k - b.lo[2]) / (2 * half[2])};
        double model = 0;
        for (int corner = 0; corner < 8; ++corner) {
          double w = m.corner[corner];
          for (int a = 0; a < 3; ++a) w *= (corner >> a) & 1 ? u[a] : 1 - u[a];
          model += w;
        }
        deviation =
            std::max(deviation, std::fabs(s - model) + 0x1p-46 * (magnitude + std::fabs(s)));
      }
  m.deviation = render::float_up(render::next_up(deviation));
  return m;
}

}  // namespace echo4d::recon
