#include "recon/measure/cavity.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <string>

#include "render/util/error.h"

namespace echo4d::measure {

double cell_volume_mm3(const grid::CylindricalGrid& g, int i, int j) {
  const double r_max = g.r(g.nr - 1), y_min = g.y0, y_max = g.y(g.ny - 1);
  const double r_lo = std::max(0.0, g.r(i) - 0.5 * g.dr),
               r_hi = std::min(r_max, g.r(i) + 0.5 * g.dr);
  const double y_lo = std::max(y_min, g.y(j) - 0.5 * g.dy),
               y_hi = std::min(y_max, g.y(j) + 0.5 * g.dy);
  return 0.5 * (r_hi * r_hi - r_lo * r_lo) * g.dphi() * (y_hi - y_lo);
}

Eigen::Vector3d default_seed_mm(const grid::CylindricalGrid& g) {
  return {0.0, 0.5 * (g.y0 + g.y(g.ny - 1)), 0.0};
}

namespace {

std::string mm_text(const Eigen::Vector3d& p) {
  char text[96];
  std::snprintf(text, sizeof text, "(%.4g, %.4g, %.4g) mm", p.x(), p.y(), p.z());
  return text;
}

// Speckle multiplies every echo by a random factor, so single samples of blood and of the
// surrounding tissue overlap and a region grown on raw samples leaks through them. The region is
// grown on the median of each sample's 3 x 3 x 3 neighbourhood (data samples only, φ periodic):
// it removes isolated bright and dark samples, and unlike a mean it keeps a flat boundary where
// it is (next to a wall, 18 of the 27 samples are still blood), so the volume is not biased
// inward by a layer of samples.
std::vector<float> despeckled(const grid::CylindricalVolume& volume, int field) {
  const grid::CylindricalGrid& g = volume.grid();
  const std::span<const float> values = volume.field(field);
  const std::span<const std::uint8_t> coverage = volume.coverage();
  std::vector<float> out(values.size(), 0.0f);
#pragma omp parallel for schedule(static)
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        std::array<float, 27> near{};
        int count = 0;
        for (int dk = -1; dk <= 1; ++dk)
          for (int dj = -1; dj <= 1; ++dj)
            for (int di = -1; di <= 1; ++di) {
              const int ii = i + di, jj = j + dj;
              if (ii < 0 || ii >= g.nr || jj < 0 || jj >= g.ny) continue;
              const std::size_t at = g.index(ii, jj, k + dk);
              if (coverage[at] == grid::kNotData) continue;
              near[static_cast<std::size_t>(count++)] = values[at];
            }
        if (count == 0) continue;  // not data, nor any neighbour: never grown into
        std::nth_element(near.begin(), near.begin() + count / 2, near.begin() + count);
        out[g.index(i, j, k)] = near[static_cast<std::size_t>(count / 2)];
      }
  return out;
}

// The median of `v` (reordered), 0 for none.
double median(std::vector<float>& v) {
  if (v.empty()) return 0.0;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2), v.end());
  return v[v.size() / 2];
}

// Calls f(neighbour) for the 6 neighbours of sample `at` (i, j, k) that exist: φ periodic, and
// every copy of an axis sample (i = 0) one point, so their neighbours are all theirs.
template <class F>
void for_each_neighbour(const grid::CylindricalGrid& g, std::size_t at, F&& f) {
  const std::size_t nr = static_cast<std::size_t>(g.nr), ny = static_cast<std::size_t>(g.ny);
  const int i = static_cast<int>(at % nr), j = static_cast<int>((at / nr) % ny),
            k = static_cast<int>(at / (nr * ny));
  if (i + 1 < g.nr) f(g.index(i + 1, j, k));
  if (i > 0) f(g.index(i - 1, j, k));
  if (j + 1 < g.ny) f(g.index(i, j + 1, k));
  if (j > 0) f(g.index(i, j - 1, k));
  f(g.index(i, j, k + 1));
  f(g.index(i, j, k - 1));
  if (i == 0)
    for (int kk = 0; kk < g.nphi; ++kk) {
      f(g.index(0, j, kk));
      if (g.nr > 1) f(g.index(1, j, kk));
    }
}

// Breadth-first flood from the samples in `queue` (already marked) into every unmarked
// neighbour `accept` takes, marking each.
template <class Accept>
void flood(const grid::CylindricalGrid& g, std::vector<std::size_t>& queue,
           std::vector<std::uint8_t>& marked, Accept&& accept) {
  for (std::size_t next = 0; next < queue.size(); ++next)
    for_each_neighbour(g, queue[next], [&](std::size_t n) {
      if (marked[n] || !accept(n)) return;
      marked[n] = 1;
      queue.push_back(n);
    });
}

}  // namespace

CavityMeasure measure_cavity(const grid::CylindricalVolume& volume, int field, double level,
                             const Eigen::Vector3d& seed_mm) {
  const grid::CylindricalGrid& g = volume.grid();
  const Eigen::Vector3d rpk = grid::cylindrical_from_cartesian(seed_mm);
  const Eigen::Vector3d index = g.to_index(rpk.x(), rpk.y(), rpk.z());
  if (!(index.x() >= -0.5 && index.x() <= g.nr - 0.5 && index.y() >= -0.5 &&
        index.y() <= g.ny - 0.5)) {
    char text[200];
    std::snprintf(text, sizeof text,
                  "the seed %s lies outside the study's grid (r up to %.4g mm, depth %.4g to %.4g "
                  "mm)",
                  mm_text(seed_mm).c_str(), g.r(g.nr - 1), g.y0, g.y(g.ny - 1));
    throw InputError(text);
  }
  // The nearest sample (rounding inside the range just checked).
  const int si = std::clamp(static_cast<int>(std::lround(index.x())), 0, g.nr - 1);
  const int sj = std::clamp(static_cast<int>(std::lround(index.y())), 0, g.ny - 1);
  const int sk = g.wrap_k(static_cast<int>(std::lround(index.z())));
  if (volume.coverage_at(si, sj, sk) == grid::kNotData)
    throw InputError("the seed " + mm_text(seed_mm) +
                     " lies in no data (outside every slice's sector): move it into the cavity");
  const std::vector<float> values = despeckled(volume, field);
  if (!(values[g.index(si, sj, sk)] < level)) {
    char text[160];
    std::snprintf(text, sizeof text,
                  "the seed %s has intensity %.3g, not below the level %.3g: "
                  "it is not in the cavity (move it, or raise --level)",
                  mm_text(seed_mm).c_str(), values[g.index(si, sj, sk)], level);
    throw InputError(text);
  }

  // The region: data samples below the level, connected to the seed.
  std::vector<std::uint8_t> region(g.sample_count(), 0);
  std::vector<std::size_t> queue{g.index(si, sj, sk)};
  region[queue[0]] = 1;
  flood(g, queue, region, [&](std::size_t at) {
    return volume.coverage()[at] != grid::kNotData && values[at] < level;
  });
  // The region's edge. The acquisition blurs the blood-wall step over a sample or two, and the
  // samples on that slope lie above a level chosen low enough to stay out of the surrounding
  // tissue, which would bias the volume inward. The boundary is put half-way up the step, as a
  // width is measured at half maximum: the two layers of data samples around the region are
  // added where their value is below the middle between the blood (the region's median) and the
  // wall (the median of the outer layer, past the slope). Two layers at most, so that where the
  // region touches tissue darker than the middle (an open valve plane) it cannot leak.
  {
    std::vector<std::uint8_t> seen(region);
    const auto next_layer = [&](const std::vector<std::size_t>& from) {
      std::vector<std::size_t> layer;
      for (std::size_t at : from)
        for_each_neighbour(g, at, [&](std::size_t n) {
          if (seen[n] || volume.coverage()[n] == grid::kNotData) return;
          seen[n] = 1;
          layer.push_back(n);
        });
      return layer;
    };
    std::vector<std::size_t> core;
    std::vector<float> blood;
    for (std::size_t at = 0; at < region.size(); ++at)
      if (region[at]) {
        core.push_back(at);
        blood.push_back(values[at]);
      }
    const std::vector<std::size_t> slope = next_layer(core), outer = next_layer(slope);
    std::vector<float> wall;
    for (std::size_t n : outer) wall.push_back(values[n]);
    const double edge = 0.5 * (median(blood) + median(wall));
    for (std::size_t n : slope)
      if (values[n] < edge) region[n] = 1;
    for (std::size_t n : outer)
      if (values[n] < edge) {
        // Only where the layer inside it joined too: the region stays connected.
        bool touches = false;
        for_each_neighbour(g, n, [&](std::size_t m) { touches = touches || region[m] != 0; });
        if (touches) region[n] = 1;
      }
  }
  // Its holes: what the region encloses (speckle brighter than the level inside the blood, the
  // leaflet) is cavity too. Everything not in the region that is connected to the grid's outer
  // faces or to no data is outside; the rest is enclosed.
  std::vector<std::uint8_t> outside(g.sample_count(), 0);
  queue.clear();
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const std::size_t at = g.index(i, j, k);
        const bool border =
            i == g.nr - 1 || j == 0 || j == g.ny - 1 || volume.coverage()[at] == grid::kNotData;
        if (border && !region[at]) {
          outside[at] = 1;
          queue.push_back(at);
        }
      }
  flood(g, queue, outside, [&](std::size_t at) { return !region[at]; });

  CavityMeasure m;
  std::vector<std::uint8_t> counted(g.sample_count(), 0);
  for (int k = 0; k < g.nphi; ++k)
    for (int j = 0; j < g.ny; ++j)
      for (int i = 0; i < g.nr; ++i) {
        const std::size_t at = g.index(i, j, k);
        if (outside[at]) continue;
        ++m.samples;
        m.volume_ml += cell_volume_mm3(g, i, j) / 1000.0;
        // Not-data samples next to the cavity: excluded, reported.
        for_each_neighbour(g, at, [&](std::size_t n) {
          if (volume.coverage()[n] != grid::kNotData || counted[n]) return;
          counted[n] = 1;
          ++m.no_data_border;
          const int ni = static_cast<int>(n % static_cast<std::size_t>(g.nr));
          const int nj = static_cast<int>((n / static_cast<std::size_t>(g.nr)) %
                                          static_cast<std::size_t>(g.ny));
          m.no_data_border_ml += cell_volume_mm3(g, ni, nj) / 1000.0;
        });
      }
  return m;
}

EjectionFraction ejection_fraction(std::span<const double> volumes_ml) {
  if (volumes_ml.empty()) throw InputError("no phases to compute an ejection fraction from");
  EjectionFraction e;
  const auto [lo, hi] = std::minmax_element(volumes_ml.begin(), volumes_ml.end());
  e.es_phase = static_cast<int>(lo - volumes_ml.begin());
  e.ed_phase = static_cast<int>(hi - volumes_ml.begin());
  e.esv_ml = *lo;
  e.edv_ml = *hi;
  if (!(e.edv_ml > 0)) throw InputError("every phase's cavity volume is 0: no ejection fraction");
  e.ef = (e.edv_ml - e.esv_ml) / e.edv_ml;
  return e;
}

}  // namespace echo4d::measure
