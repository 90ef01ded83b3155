// cp with exact empty-space skipping (cast_cp with a RectOccupancy,
// recon/rectilinear/rect_raycast.h): on random sparse volumes, with and without skipping, the
// certified intervals both contain the independent long-double reference of the exact ray
// (tests/recon/ray_reference.h) for random rays and for the rays where skipping could go wrong:
// axis-aligned and in block faces (a few ulps either side), along block edges, through block
// corners, starting inside a clear block, grazing the box. Skipping never visits more segments. An
// occupancy without the halo is caught by the same containment check (so the check has the power to
// see a wrong skip), and an occupancy whose spacing is not exactly the volume's times the block is
// ignored.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "recon/rectilinear/rect_occupancy.h"
#include "recon/rectilinear/rect_raycast.h"
#include "tests/recon/ray_reference.h"

namespace echo4d::recon {
namespace {

using grid::RectVolume;
using render::Ray;
using testing::Real;

// Zero except a few random boxes of random positive σ and ε (some corners zero in one field).
RectVolume sparse_volume(std::mt19937_64& rng, const std::array<int, 3>& dims,
                         const Eigen::Vector3d& origin, const Eigen::Vector3d& spacing) {
  RectVolume v(dims, origin, spacing);
  std::uniform_real_distribution<double> u(0, 1);
  const int boxes = 1 + static_cast<int>(rng() % 3);
  for (int b = 0; b < boxes; ++b) {
    std::array<int, 3> lo{}, hi{};
    for (int a = 0; a < 3; ++a) {
      lo[a] = static_cast<int>(rng() % static_cast<unsigned>(dims[a]));
      hi[a] = std::min(dims[a] - 1, lo[a] + static_cast<int>(rng() % 3));
    }
    const double sigma_scale = u(rng) < 0.5 ? 0.5 : 4.0;
    for (int k = lo[2]; k <= hi[2]; ++k)
      for (int j = lo[1]; j <= hi[1]; ++j)
        for (int i = lo[0]; i <= hi[0]; ++i)
          v.set(i, j, k, u(rng) < 0.2 ? 0.0 : sigma_scale * u(rng), u(rng) < 0.2 ? 0.0 : u(rng));
  }
  return v;
}

struct TaggedRay {
  std::string tag;
  Ray ray;
};

Ray make_ray(const Eigen::Vector3d& origin, const Eigen::Vector3d& direction) {
  return Ray{origin, direction.normalized()};
}

// The rays where skipping meets the geometry: in block faces and along block edges (world
// coordinates of block planes, nudged one ulp either way), axis-aligned through block corners,
// diagonally through block corners, from inside a clear block, grazing the box; plus random ones.
std::vector<TaggedRay> block_rays(const RectVolume& v, const RectOccupancy& occupancy,
                                  std::mt19937_64& rng, int random_count) {
  const int b = occupancy.block();
  const Eigen::Vector3d vo = v.origin(), sp = v.spacing();
  const Eigen::Vector3d lo = v.bounds().min(), hi = v.bounds().max(), mid = v.bounds().center();
  const auto plane = [&](int a, int m) { return vo[a] + m * sp[a]; };
  std::uniform_real_distribution<double> u(0, 1);
  // A few block planes per axis: the first two, a middle one and the last.
  const auto block_planes = [&](int a) {
    std::vector<int> planes{0, b, (v.dims()[a] / 2 / b) * b, ((v.dims()[a] - 1) / b) * b};
    std::sort(planes.begin(), planes.end());
    planes.erase(std::unique(planes.begin(), planes.end()), planes.end());
    return planes;
  };
  std::vector<TaggedRay> out;
  for (int a = 0; a < 3; ++a) {
    const int c = (a + 1) % 3, e = (a + 2) % 3;
    for (int m : block_planes(a)) {
      for (int nudge : {-1, 0, 1}) {
        double face = plane(a, m);
        if (nudge != 0) face = std::nextafter(face, static_cast<float>(nudge) * INFINITY);
        const std::string where =
            " a" + std::to_string(a) + " m" + std::to_string(m) + " nudge " + std::to_string(nudge);
        // In the block face, along c, both ways.
        Eigen::Vector3d o = mid;
        o[a] = face;
        o[c] = lo[c] - 1;
        Eigen::Vector3d d = Eigen::Vector3d::Zero();
        d[c] = 1;
        out.push_back({"block face" + where, make_ray(o, d)});
        o[c] = hi[c] + 1;
        out.push_back({"block face back" + where, make_ray(o, -d)});
        // Along a block edge (also in a block plane of e), and slightly tilted out of the face.
        for (int k : block_planes(e)) {
          Eigen::Vector3d p = o;
          p[e] = plane(e, k);
          p[c] = lo[c] - 0.5;
          out.push_back({"block edge" + where + " e" + std::to_string(k), make_ray(p, d)});
          Eigen::Vector3d q = d;
          q[a] = 1e-3 * (nudge == 0 ? 1 : nudge);
          out.push_back({"near block edge" + where + " e" + std::to_string(k), make_ray(p, q)});
        }
      }
    }
  }
  // Diagonally through block corners, and axis-aligned along block-corner lines.
  for (int m = 0; m * b < v.dims()[0]; ++m) {
    const Eigen::Vector3d corner(plane(0, m * b), plane(1, std::min(m * b, v.dims()[1] - 1)),
                                 plane(2, std::min(m * b, v.dims()[2] - 1)));
    for (const Eigen::Vector3d& d : {Eigen::Vector3d(1, 1, 1), Eigen::Vector3d(1, -1, 1),
                                     Eigen::Vector3d(sp[0], sp[1], sp[2])}) {
      out.push_back({"block corner diagonal m" + std::to_string(m), make_ray(corner - 50 * d, d)});
    }
    for (int a = 0; a < 3; ++a) {
      Eigen::Vector3d o = corner, d = Eigen::Vector3d::Zero();
      o[a] = lo[a] - 1;
      d[a] = 1;
      out.push_back(
          {"block corner line a" + std::to_string(a) + " m" + std::to_string(m), make_ray(o, d)});
    }
  }
  // From inside clear blocks (their centres and a corner), random directions.
  const auto cells = occupancy.grid().cells();
  int inside = 0;
  for (int k = 0; k < cells[2] && inside < 6; ++k)
    for (int j = 0; j < cells[1] && inside < 6; ++j)
      for (int i = 0; i < cells[0] && inside < 6; ++i) {
        if (!occupancy.clear({i, j, k})) continue;
        const Eigen::Vector3d centre =
            vo + (Eigen::Vector3d(i + 0.5, j + 0.5, k + 0.5) * b).cwiseProduct(sp);
        if (!v.bounds().contains(centre)) continue;
        const Eigen::Vector3d d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
        out.push_back({"inside clear block " + std::to_string(inside), make_ray(centre, d)});
        const Eigen::Vector3d corner = vo + (Eigen::Vector3d(i, j, k) * b).cwiseProduct(sp);
        out.push_back({"clear block corner " + std::to_string(inside), make_ray(corner, d)});
        ++inside;
      }
  // Grazing the box edge where planes x = 0 and y = 0 meet, a few ulps either side.
  for (double offset : {-1e-15, 0.0, 1e-15}) {
    const Eigen::Vector3d d(1, -1, 0.1);
    Eigen::Vector3d edge = mid;
    edge[0] = lo[0] + offset;
    edge[1] = lo[1] + offset;
    out.push_back({"graze offset " + std::to_string(offset), make_ray(edge - 3 * d, d)});
  }
  const Eigen::Vector3d ext = v.bounds().diagonal();
  for (int n = 0; n < random_count; ++n) {
    Eigen::Vector3d o, target;
    for (int a = 0; a < 3; ++a) {
      o[a] = lo[a] - ext[a] + 3 * ext[a] * u(rng);
      target[a] = lo[a] + ext[a] * u(rng);
    }
    if ((target - o).norm() == 0) continue;
    out.push_back({"random", make_ray(o, target - o)});
  }
  return out;
}

bool contains(const render::Amended& a, Real exact) {
  return static_cast<Real>(a.lower) <= exact && exact <= static_cast<Real>(a.upper) &&
         a.lower <= a.estimate && a.estimate <= a.upper;
}

// Both intervals (skipping and not) contain the exact ray's integral, for every ray; skipping
// visits at most as many segments and meets the tolerance wherever the full traversal does.
TEST(CpSkip, ContainsTheReferenceWithAndWithoutSkipping) {
  const unsigned seed = 20261213;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  long rays = 0, skipped = 0;
  for (int trial = 0; trial < 6; ++trial) {
    const std::array<int, 3> dims{9 + static_cast<int>(rng() % 12),
                                  9 + static_cast<int>(rng() % 12),
                                  9 + static_cast<int>(rng() % 12)};
    // Odd trials: a non-dyadic origin and spacing (inexact world-to-grid conversion).
    const bool dyadic = trial % 2 == 0;
    const Eigen::Vector3d origin =
        dyadic ? Eigen::Vector3d(-2, 0.5, 1.25) : Eigen::Vector3d(u(rng) - 0.5, u(rng), -u(rng));
    const Eigen::Vector3d spacing =
        dyadic ? Eigen::Vector3d(0.5, 1, 0.75) : Eigen::Vector3d(0.3 + u(rng), 0.3 + u(rng), 0.7);
    const RectVolume v = sparse_volume(rng, dims, origin, spacing);
    const int block = std::array<int, 3>{2, 4, 8}[trial % 3];
    const RectOccupancy occupancy(v, block);
    ASSERT_GT(occupancy.clear_fraction(), 0) << "seed " << seed << " trial " << trial;
    const CpOptions base = [&] {
      CpOptions o;
      o.limits = field_limits(v);
      o.emission_bound = o.limits->emission_max;
      return o;
    }();
    for (const TaggedRay& t : block_rays(v, occupancy, rng, 20)) {
      const auto ref = testing::reference_integral(v, t.ray);
      for (double tol : {1e-3, 1e-8}) {
        CpOptions options = base;  // (the reference, not cp, is the cost of each ray)
        options.tolerance = tol;
        const render::CertifiedRay with = cast_cp(v, t.ray, options, &occupancy);
        const render::CertifiedRay without = cast_cp(v, t.ray, options);
        const std::string ctx = "seed " + std::to_string(seed) + " trial " + std::to_string(trial) +
                                " block " + std::to_string(block) + " " + t.tag + " tol " +
                                std::to_string(tol) +
                                " (replay: --gtest_filter=CpSkip.ContainsTheReferenceWithAndWith"
                                "outSkipping)";
        EXPECT_TRUE(contains(with.intensity, ref.intensity))
            << ctx << ": skipping [" << with.intensity.lower << ", " << with.intensity.upper
            << "] exact " << static_cast<double>(ref.intensity);
        EXPECT_TRUE(contains(with.transparency, ref.transparency)) << ctx;
        EXPECT_TRUE(contains(without.intensity, ref.intensity)) << ctx;
        EXPECT_TRUE(contains(without.transparency, ref.transparency)) << ctx;
        EXPECT_LE(with.segments, without.segments) << ctx;
        if (without.met) {
          EXPECT_TRUE(with.met) << ctx << " width " << with.intensity.width();
        }
        ++rays;
        skipped += with.segments < without.segments ? 1 : 0;
        if (HasFailure()) return;
      }
    }
  }
  EXPECT_GT(rays, 1000);
  EXPECT_GT(skipped, rays / 4);  // the skipping is not vacuous
}

// The halo is what makes skipping exact, and the containment check sees its absence. A ray lies
// in the face x = 256 between blocks 31 and 32 (block 8) as computed, while the exact ray is
// ~2e-14 below it, inside fine cell 255, whose lower samples (plane 255, in block 32's halo)
// carry a huge emission: the exact integral is far from 0. Block 32 is clear only if the halo is
// ignored (an occupancy built from a copy with plane 255 zeroed): skipping over that occupancy
// returns bounds that miss the reference; over the true occupancy block 32 is not clear, and the
// interval contains it. (The plane is far from the origin so that the conversion's rounding,
// which the exact ray's offset is, outweighs the clip's: the slack costs ~2·t_error·ε̄.)
TEST(CpSkip, AnOccupancyWithoutTheHaloIsCaught) {
  constexpr int plane = 256;
  // Only x converts inexactly (y and z are dyadic), and the ray starts on the box face.
  const Eigen::Vector3d origin(0.1, -0.5, 0), spacing(0.3, 0.5, 0.25);
  RectVolume v({plane + 14, 20, 10}, origin, spacing);
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 20; ++j) v.set(plane - 1, j, k, 0.0, 1e16);
  RectVolume halo_less = v;
  for (auto& e : halo_less.emission_values()) e = 0;
  for (int k = 0; k < 10; ++k)
    for (int j = 0; j < 20; ++j) halo_less.set(plane - 6, j, k, 0.0, 1.0);  // block 31 busy
  const RectOccupancy truth(v, 8), wrong(halo_less, 8);
  ASSERT_FALSE(truth.clear({plane / 8, 0, 0}));
  ASSERT_TRUE(wrong.clear({plane / 8, 0, 0}));
  // A world x whose computed grid coordinate is exactly the plane while the exact one is below
  // it (for this origin and spacing the nearest double to the plane itself is one).
  double x = 0;
  bool found = false;
  for (const double direction : {-INFINITY, INFINITY}) {
    double candidate = origin[0] + plane * spacing[0];
    for (int step = 0; step < 64 && !found; ++step) {
      const Real exact = (static_cast<Real>(candidate) - origin[0]) / spacing[0];
      found = (candidate - origin[0]) / spacing[0] == plane && exact < plane;
      x = candidate;
      candidate = std::nextafter(candidate, direction);
    }
  }
  ASSERT_TRUE(found) << "no world x rounds onto the plane from below";
  const Ray ray{Eigen::Vector3d(x, origin[1], origin[2] + 4.5 * spacing[2]), {0, 1, 0}};
  const auto ref = testing::reference_integral(v, ray);
  ASSERT_GT(ref.intensity, 1.0L);  // the exact ray really sees the halo's emission
  CpOptions options;
  options.tolerance = 1e-6;
  const render::CertifiedRay right = cast_cp(v, ray, options, &truth);
  EXPECT_TRUE(contains(right.intensity, ref.intensity))
      << "[" << right.intensity.lower << ", " << right.intensity.upper << "] exact "
      << static_cast<double>(ref.intensity);
  const render::CertifiedRay skipped_wrongly = cast_cp(v, ray, options, &wrong);
  EXPECT_FALSE(contains(skipped_wrongly.intensity, ref.intensity))
      << "a halo-less occupancy went unnoticed: [" << skipped_wrongly.intensity.lower << ", "
      << skipped_wrongly.intensity.upper << "] exact " << static_cast<double>(ref.intensity);
}

// An occupancy whose coarse spacing is not exactly the block times the volume's (block 3 of a
// spacing of 0.1: 3 × 0.1 rounds), or that belongs to another volume's geometry, is ignored:
// the result is the unskipped one, bit for bit.
TEST(CpSkip, AnInexactOrForeignOccupancyIsIgnored) {
  std::mt19937_64 rng(99);
  const RectVolume v = sparse_volume(rng, {13, 11, 12}, {0.05, 0.1, -0.2}, {0.1, 0.1, 0.1});
  const RectVolume other = sparse_volume(rng, {13, 11, 12}, {0.05, 0.1, -0.3}, {0.1, 0.1, 0.1});
  ASSERT_NE(std::fma(0.1, 3, -(0.1 * 3)), 0.0);
  for (const RectOccupancy& occupancy : {RectOccupancy(v, 3), RectOccupancy(other, 4)}) {
    for (const TaggedRay& t : block_rays(v, RectOccupancy(v, 4), rng, 10)) {
      const render::CertifiedRay with = cast_cp(v, t.ray, CpOptions{1e-6}, &occupancy);
      const render::CertifiedRay without = cast_cp(v, t.ray, CpOptions{1e-6});
      EXPECT_EQ(with.segments, without.segments) << t.tag;
      EXPECT_EQ(with.intensity.lower, without.intensity.lower) << t.tag;
      EXPECT_EQ(with.intensity.upper, without.intensity.upper) << t.tag;
    }
  }
}

// render_cp skips over the occupancy it builds (or is given) and stays certified per pixel.
TEST(CpSkip, RenderedPixelsContainTheReference) {
  std::mt19937_64 rng(7);
  const RectVolume v = sparse_volume(rng, {17, 15, 16}, {0, 0, 0}, {1, 1, 1});
  const render::Camera camera = render::Camera::framing(v.bounds(), 1.0);
  const int w = 12;
  render::RenderStats built_stats, given_stats;
  const render::Image built = render_cp(v, camera, w, w, CpOptions{1e-6}, &built_stats);
  const RectOccupancy occupancy(v, kCpSkipBlock);
  const render::Image given =
      render_cp(v, camera, w, w, CpOptions{1e-6}, &given_stats, {}, &occupancy);
  EXPECT_EQ(built.layer("lower"), given.layer("lower"));
  EXPECT_EQ(built.layer("upper"), given.layer("upper"));
  EXPECT_EQ(built_stats.unmet_pixels, 0);
  for (int y = 0; y < w; ++y)
    for (int x = 0; x < w; ++x) {
      const auto ref = testing::reference_integral(v, camera.pixel_ray(x, y, w, w));
      EXPECT_LE(static_cast<Real>(built.at("lower", x, y)), ref.intensity) << x << " " << y;
      EXPECT_GE(static_cast<Real>(built.at("upper", x, y)), ref.intensity) << x << " " << y;
    }
}

}  // namespace
}  // namespace echo4d::recon
