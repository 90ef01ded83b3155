// cylpc's empty-space skipping (recon/cylindrical/cyl_occupancy.h, cast_cylpc) and early ray
// termination:
// - skipping is exact: the skipped march equals the plain march (render::march_piecewise_constant)
//   bit for bit, on random sparse volumes, blob volumes and hard rays, for several block sizes;
// - the occupancy grid is conservative, checked by brute force on the raw samples;
// - the cutoff only lowers the intensity, by at most T_stop·ε_max·(clip length).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <numbers>
#include <random>
#include <sstream>
#include <string>

#include "recon/cylindrical/cyl_occupancy.h"
#include "recon/cylindrical/cyl_raycast.h"
#include "recon/cylindrical/cyl_traversal.h"
#include "tests/recon/cyl_reference.h"

namespace echo4d::recon {
namespace {

using cyl_reference::describe;
using cyl_reference::random_volume;

constexpr unsigned kSeed = 20261213;

// A grid large enough for several coarse cells per axis at every block tested (nphi = 24 has
// divisors 1, 2, 3, 4, 6, 8: blocks 5 and 7 fall back to 4 and 6 along φ).
grid::CylindricalGrid medium_grid() {
  grid::CylindricalGrid g;
  g.nr = 19;
  g.ny = 14;
  g.nphi = 24;
  g.dr = 0.7;
  g.y0 = -3.0;
  g.dy = 0.5;
  g.phi0 = -0.4;
  return g;
}

// Zero except random boxes of random samples: large clear regions with sharp edges, the case
// skipping is for.
grid::CylindricalVolume blob_volume(const grid::CylindricalGrid& g, unsigned seed, int blobs) {
  grid::CylindricalVolume v(g, {"absorption", "emission"});
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  for (int b = 0; b < blobs; ++b) {
    const int i0 = static_cast<int>(u(rng) * g.nr), j0 = static_cast<int>(u(rng) * g.ny),
              k0 = static_cast<int>(u(rng) * g.nphi);
    const int ni = 1 + static_cast<int>(u(rng) * 4), nj = 1 + static_cast<int>(u(rng) * 4),
              nk = 1 + static_cast<int>(u(rng) * 4);
    for (int k = k0; k < k0 + nk; ++k)
      for (int j = j0; j < std::min(g.ny, j0 + nj); ++j)
        for (int i = i0; i < std::min(g.nr, i0 + ni); ++i) {
          v.at(0, i, j, g.wrap_k(k)) = static_cast<float>(2 * u(rng));
          v.at(1, i, j, g.wrap_k(k)) = static_cast<float>(3 * u(rng));
        }
  }
  for (auto& c : v.coverage()) c = grid::kMeasured;
  v.unify_axis();
  return v;
}

bool same_bits(double a, double b) {
  return std::memcmp(&a, &b, sizeof a) == 0;
}

// A ray from a random point on a sphere around the volume (or inside it) towards a random
// point inside the volume's bounding box.
render::Ray random_ray(const grid::CylindricalGrid& g, std::mt19937_64& rng, bool inside) {
  std::uniform_real_distribution<double> u(-1, 1);
  const double R = g.r(g.nr - 1), ymid = 0.5 * (g.y(0) + g.y(g.ny - 1));
  const double half = 0.5 * (g.y(g.ny - 1) - g.y(0));
  Eigen::Vector3d target(R * u(rng), ymid + half * u(rng), R * u(rng));
  Eigen::Vector3d origin;
  if (inside) {
    origin = Eigen::Vector3d(0.6 * R * u(rng), ymid + 0.8 * half * u(rng), 0.6 * R * u(rng));
  } else {
    Eigen::Vector3d d(u(rng), u(rng), u(rng));
    if (d.norm() < 1e-3) d = Eigen::Vector3d(1, 0, 0);
    origin = Eigen::Vector3d(0, ymid, 0) + 3 * (R + half) * d.normalized();
  }
  if ((target - origin).norm() < 1e-9) target.x() += 1;
  return render::Ray{origin, (target - origin).normalized()};
}

// Both ways, every cutoff-free option: bit-identical intensity and transparency.
using Levels = std::vector<CylOccupancy>;

std::string blocks_of(const Levels& levels) {
  std::string s;
  for (const CylOccupancy& o : levels) {
    if (!s.empty()) s += ",";
    s += std::to_string(o.block()[0]);
  }
  return s;
}

void expect_skip_exact(const CylField& field, const Levels& occupancy, const render::Ray& ray,
                       double step, const std::string& what) {
  render::PcOptions plain;
  plain.step = step;
  plain.skip_empty = false;
  render::PcOptions skip = plain;
  skip.skip_empty = true;
  const render::PcResult a = cast_cylpc(field, ray, plain);
  const render::PcResult b = cast_cylpc(field, ray, skip, &occupancy);
  EXPECT_TRUE(same_bits(a.intensity, b.intensity) && same_bits(a.transparency, b.transparency))
      << what << ": step " << step << " blocks " << blocks_of(occupancy) << " " << describe(ray)
      << "\n  plain I " << a.intensity << " T " << a.transparency << "\n  skip  I " << b.intensity
      << " T " << b.transparency;
  EXPECT_LE(b.samples, a.samples) << what;
}

CylOccupancy occupancy_of(const CylField& field, int block) {
  return CylOccupancy(field.grid(), block,
                      [&](int i, int j, int k) { return field.clear(i, j, k); });
}

// Occupancy levels, finest first (any blocks: nesting is not required for exactness).
Levels levels_of(const CylField& field, std::initializer_list<int> blocks) {
  Levels levels;
  for (int b : blocks) levels.push_back(occupancy_of(field, b));
  return levels;
}

// One level per block, two-level and three-level hierarchies, and the field's default.
std::vector<Levels> all_levels(const CylField& field) {
  std::vector<Levels> all;
  for (int b : {1, 2, 3, 4, 5, 8}) all.push_back(levels_of(field, {b}));
  all.push_back(levels_of(field, {2, 4}));
  all.push_back(levels_of(field, {3, 8}));
  all.push_back(levels_of(field, {1, 2, 5}));
  all.push_back(field.occupancy());
  return all;
}

std::string replay(const char* test) {
  return std::string(" (replay: --gtest_filter=CylPcSkip.") + test + ")";
}

TEST(CylPcSkip, EqualsThePlainMarchOnRandomVolumes) {
  int skipped_somewhere = 0;
  for (int trial = 0; trial < 16; ++trial) {
    const unsigned seed = kSeed + trial;
    const bool blobs = trial % 2 == 0;
    const grid::CylindricalGrid g = trial % 3 == 0 ? cyl_reference::small_grid() : medium_grid();
    const grid::CylindricalVolume v =
        blobs ? blob_volume(g, seed, 1 + trial % 4)
              : random_volume(g, seed, 2.0, 3.0, true, 0.9 + 0.1 * (trial % 4) / 4.0);
    const CylField field(v);
    std::mt19937_64 rng(seed);
    for (const Levels& occupancy : all_levels(field)) {
      for (int r = 0; r < 30; ++r) {
        const render::Ray ray = random_ray(g, rng, r % 5 == 0);
        const double step = std::array<double, 4>{0.013, 0.09, 0.37, 1.9}[r % 4] * g.dr;
        std::ostringstream what;
        what << "seed " << seed << (blobs ? " blobs" : " sparse") << " ray " << r
             << replay("EqualsThePlainMarchOnRandomVolumes");
        expect_skip_exact(field, occupancy, ray, step, what.str());
        render::PcOptions o;
        o.step = step;
        o.skip_empty = false;
        skipped_somewhere += cast_cylpc(field, ray, render::PcOptions{step}, &occupancy).samples <
                             cast_cylpc(field, ray, o).samples;
      }
    }
  }
  // The test must exercise skipping, not only the fallback.
  EXPECT_GT(skipped_somewhere, 1000);
}

// Rays the cylindrical DDA treats specially, on the coarse and the fine grid alike.
TEST(CylPcSkip, EqualsThePlainMarchOnHardRays) {
  const grid::CylindricalGrid g = medium_grid();
  const double R = g.r(g.nr - 1);
  for (unsigned trial = 0; trial < 6; ++trial) {
    const unsigned seed = kSeed + 100 + trial;
    const grid::CylindricalVolume v =
        trial < 3 ? blob_volume(g, seed, 3) : random_volume(g, seed, 2.0, 3.0, true, 0.97);
    const CylField field(v);
    std::mt19937_64 rng(seed);
    std::uniform_real_distribution<double> u(-1, 1);
    for (const Levels& occ : {levels_of(field, {2}), levels_of(field, {4}), levels_of(field, {8}),
                              levels_of(field, {2, 8})}) {
      const auto& cg = occ.back().grid();
      std::vector<std::pair<render::Ray, std::string>> rays;
      for (int n = 0; n < 8; ++n) {
        const double y = g.y(0) + (g.ny - 1) * g.dy * 0.5 * (1 + u(rng));
        const double phi = std::numbers::pi * u(rng);
        const Eigen::Vector3d across(std::cos(phi), 0, std::sin(phi));
        // Through the axis (the line meets r = 0), exactly and within rounding.
        rays.push_back({{Eigen::Vector3d(0, y, 0) - 2 * R * across, across}, "through the axis"});
        rays.push_back(
            {{Eigen::Vector3d(0, y, 0) - 2 * R * across + Eigen::Vector3d(1e-15, 0, -1e-15),
              across},
             "grazing the axis"});
        // Along y: on the axis, at a coarse cylinder, at a random radius; both senses.
        for (double r : {0.0, cg.r(1), cg.r(cg.nr - 2), R * 0.5 * (1 + u(rng))})
          rays.push_back({{Eigen::Vector3d(r * std::cos(phi), g.y(0) - 1, r * std::sin(phi)),
                           Eigen::Vector3d(0, n % 2 ? 1 : -1, 0)},
                          "along y"});
        // Tangent to a coarse cylinder and to the outer cylinder (closest approach = radius).
        const Eigen::Vector3d side(-std::sin(phi), 0, std::cos(phi));
        for (double r : {cg.r(1), cg.r(2), R, R * (1 - 1e-14)})
          rays.push_back({{r * across - 2 * R * side + Eigen::Vector3d(0, y, 0), side}, "tangent"});
        // Crossing the φ = φ0 half-plane (where φ wraps) and a coarse half-plane, slanted in y.
        const Eigen::Vector3d at0(std::cos(g.phi0), 0, std::sin(g.phi0));
        const Eigen::Vector3d perp0(-std::sin(g.phi0), 0.3 * u(rng), std::cos(g.phi0));
        rays.push_back(
            {{0.5 * R * (1 + 0.5 * u(rng)) * at0 - 2 * R * perp0 + Eigen::Vector3d(0, y, 0),
              perp0.normalized()},
             "phi wrap"});
        // Eye inside the volume, random direction.
        Eigen::Vector3d d(u(rng), u(rng), u(rng));
        rays.push_back({{Eigen::Vector3d(0.5 * R * u(rng), y, 0.5 * R * u(rng)), d.normalized()},
                        "eye inside"});
        rays.push_back({{Eigen::Vector3d(0, y, 0), d.normalized()}, "eye on the axis"});
      }
      for (const auto& [ray, kind] : rays)
        for (double step : {0.05, 0.3, 1.1}) {
          std::ostringstream what;
          what << "seed " << seed << " " << kind << replay("EqualsThePlainMarchOnHardRays");
          expect_skip_exact(field, occ, ray, step * g.dr, what.str());
        }
    }
  }
}

// Brute force on the raw samples: a clear coarse cell has every sample within one fine index
// unit of its fine cells zero in both fields (the samples any rounded point in it can weigh),
// and at I = 0 also the samples i <= 1 of every half-plane (rounding near the axis moves φ).
TEST(CylPcSkip, OccupancyIsConservative) {
  long clear_cells = 0;
  for (unsigned trial = 0; trial < 8; ++trial) {
    const unsigned seed = kSeed + 200 + trial;
    const grid::CylindricalGrid g = trial % 2 ? medium_grid() : cyl_reference::small_grid();
    const grid::CylindricalVolume v =
        trial < 4 ? blob_volume(g, seed, 1 + trial) : random_volume(g, seed, 1.0, 1.0, true, 0.95);
    const CylField field(v);
    for (int block : {1, 2, 3, 4, 6, 8}) {
      const CylOccupancy occ = occupancy_of(field, block);
      const auto& cg = occ.grid();
      const auto& b = occ.block();
      // The coarse grid covers the fine one, one fine cell beyond in r and y.
      EXPECT_GE((cg.nr - 1) * b[0], g.nr) << "block " << block;
      EXPECT_GE((cg.ny - 1) * b[1], g.ny) << "block " << block;
      EXPECT_EQ(cg.nphi * b[2], g.nphi);
      EXPECT_DOUBLE_EQ(cg.dr, b[0] * g.dr);
      auto zero = [&](int i, int j, int k) {
        return v.at(0, i, j, g.wrap_k(k)) == 0 && v.at(1, i, j, g.wrap_k(k)) == 0;
      };
      for (int kc = 0; kc < cg.nphi; ++kc)
        for (int jc = 0; jc < cg.ny - 1; ++jc)
          for (int ic = 0; ic < cg.nr - 1; ++ic) {
            if (!occ.clear(ic, jc, kc)) continue;
            ++clear_cells;
            // Fine cells of the coarse cell, clamped into the grid as the interpolant clamps.
            const int ilo = std::min(ic * b[0], g.nr - 2),
                      ihi = std::min(ic * b[0] + b[0], g.nr - 1);
            const int jlo = std::min(jc * b[1], g.ny - 2),
                      jhi = std::min(jc * b[1] + b[1], g.ny - 1);
            bool ok = true;
            for (int k = kc * b[2] - 1; k <= (kc + 1) * b[2] + 1; ++k)
              for (int j = std::max(0, jlo - 1); j <= std::min(g.ny - 1, jhi + 1); ++j)
                for (int i = std::max(0, ilo - 1); i <= std::min(g.nr - 1, ihi + 1); ++i)
                  ok = ok && zero(i, j, k);
            if (ic == 0)
              for (int k = 0; k < g.nphi; ++k)
                for (int j = std::max(0, jlo - 1); j <= std::min(g.ny - 1, jhi + 1); ++j)
                  ok = ok && zero(0, j, k) && zero(1, j, k);
            EXPECT_TRUE(ok) << "seed " << seed << " block " << block << " coarse cell (" << ic
                            << ", " << jc << ", " << kc << ") marked clear over a nonzero sample"
                            << replay("OccupancyIsConservative");
          }
    }
  }
  EXPECT_GT(clear_cells, 100);  // the brute force checked something
}

// Early termination: the same stop with and without skipping (skipped steps leave T unchanged),
// an intensity that only drops, by at most T_stop·ε_max·(clip length), and a stop only once T is
// below the cutoff.
TEST(CylPcSkip, CutoffErrorWithinItsBound) {
  long stopped = 0;
  for (unsigned trial = 0; trial < 8; ++trial) {
    const unsigned seed = kSeed + 300 + trial;
    const grid::CylindricalGrid g = medium_grid();
    const grid::CylindricalVolume v =
        trial % 2 ? blob_volume(g, seed, 4) : random_volume(g, seed, 4.0, 3.0, true, 0.5);
    const CylField field(v);
    std::mt19937_64 rng(seed);
    for (int r = 0; r < 60; ++r) {
      const render::Ray ray = random_ray(g, rng, r % 6 == 0);
      const double step = (r % 3 == 0 ? 0.05 : 0.4) * g.dr;
      const double cutoff = std::array<double, 3>{0.3, 0.02, 1e-4}[r % 3];
      render::PcOptions full;
      full.step = step;
      render::PcOptions cut = full;
      cut.cutoff = cutoff;
      render::PcOptions cut_plain = cut;
      cut_plain.skip_empty = false;
      const render::PcResult a = cast_cylpc(field, ray, full);
      const render::PcResult b = cast_cylpc(field, ray, cut);
      const render::PcResult c = cast_cylpc(field, ray, cut_plain);
      std::ostringstream what;
      what << "seed " << seed << " ray " << r << " cutoff " << cutoff << " " << describe(ray)
           << replay("CutoffErrorWithinItsBound");
      EXPECT_TRUE(same_bits(b.intensity, c.intensity) && same_bits(b.transparency, c.transparency))
          << what.str();
      const CylClip clip = clip_to_cylinder(g, ray);
      const double length = clip.hit ? clip.t_exit - clip.t_enter : 0;
      // The full march adds terms >= 0 after the stop, each rounded: a relative 1e-12 covers the
      // different rounding of the two sums (at most a few hundred additions).
      const double bound = b.transparency * field.emission_max() * length;
      const double slack = 1e-12 * (a.intensity + bound);
      EXPECT_LE(b.intensity, a.intensity + slack) << what.str();
      EXPECT_LE(a.intensity - b.intensity, bound + slack) << what.str();
      if (b.transparency >= cutoff) {
        EXPECT_TRUE(same_bits(a.intensity, b.intensity)) << "no stop, same result: " << what.str();
      } else {
        ++stopped;
        EXPECT_GE(b.transparency, a.transparency) << what.str();
      }
    }
  }
  EXPECT_GT(stopped, 50);  // the cutoff was exercised
}

// The sampling both marches share (CylField::sample, rewritten for speed) against the long-double
// interpolant of tests/recon/cyl_reference.h, inside the grid, clamped outside it in r and y, and
// wrapping in φ: equal up to the rounding of seven double lerps of values <= 3.
TEST(CylPcSkip, FieldSampleMatchesTheReferenceInterpolant) {
  const grid::CylindricalGrid g = medium_grid();
  const grid::CylindricalVolume v = random_volume(g, kSeed + 400, 2.0, 3.0);
  const CylField field(v);
  std::mt19937_64 rng(kSeed + 400);
  std::uniform_real_distribution<double> u(0, 1);
  for (int n = 0; n < 20000; ++n) {
    double ri = (g.nr - 1) * u(rng), yj = (g.ny - 1) * u(rng), pk = g.nphi * u(rng);
    if (n % 7 == 0) ri = std::floor(ri);            // on sample planes
    if (n % 11 == 0) yj = g.ny - 1 + u(rng);        // beyond the last plane: clamped
    if (n % 13 == 0) ri = -u(rng);                  // below r = 0 (rounding): clamped
    if (n % 17 == 0) pk = g.nphi - 1e-12 * u(rng);  // the wrap
    double sigma = 0, emission = 0;
    field.sample(ri, yj, pk, sigma, emission);
    cyl_reference::Real rs = 0, re = 0;
    cyl_reference::interpolate(v, ri, yj, pk, rs, re);
    ASSERT_NEAR(sigma, static_cast<double>(rs), 1e-14)
        << "at (" << ri << ", " << yj << ", " << pk << ") seed " << kSeed + 400
        << replay("FieldSampleMatchesTheReferenceInterpolant");
    ASSERT_NEAR(emission, static_cast<double>(re), 1e-14)
        << "at (" << ri << ", " << yj << ", " << pk << ")";
  }
}

TEST(CylPcSkip, RejectsBadOptions) {
  const grid::CylindricalVolume v = random_volume(cyl_reference::small_grid(), kSeed, 1, 1);
  const CylField field(v);
  const render::Ray ray{{-20, 0, 0.3}, {1, 0, 0}};
  render::PcOptions o;
  o.cutoff = 1;
  EXPECT_ANY_THROW(cast_cylpc(field, ray, o));
  o.cutoff = -0.1;
  EXPECT_ANY_THROW(cast_cylpc(field, ray, o));
  o.cutoff = 0;
  o.step = 0;
  EXPECT_ANY_THROW(cast_cylpc(field, ray, o));
}

}  // namespace
}  // namespace echo4d::recon
