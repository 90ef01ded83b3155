// Snyder–Barr traversal against a brute-force crossing search (tests/recon/ray_reference.h) and
// against hand-worked special cases: axis-aligned rays, zero direction components, rays in a
// face or along an edge, through corners, origin inside, misses.
#include "recon/rectilinear/rect_traversal.h"

#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "tests/recon/ray_reference.h"

namespace echo4d::recon {
namespace {

using grid::RectVolume;
using render::Ray;

std::vector<CellSegment> walk(const RectVolume& v, const Ray& ray) {
  std::vector<CellSegment> out;
  traverse(v, ray, [&](const CellSegment& s) { out.push_back(s); });
  return out;
}

Ray make_ray(Eigen::Vector3d origin, Eigen::Vector3d direction) {
  return Ray{origin, direction.normalized()};
}

// Checks the invariants every traversal must satisfy: segments contiguous in t, non-empty,
// cell coordinates in [0,1]^3, the crossed face coordinate exactly 0/1, entry/exit points on
// the ray (to `tol` in grid units), consecutive segments meeting at the same world point.
void expect_consistent(const RectVolume& v, const Ray& ray, const std::vector<CellSegment>& segs,
                       double tol, const std::string& context) {
  for (std::size_t n = 0; n < segs.size(); ++n) {
    const CellSegment& s = segs[n];
    ASSERT_GT(s.t_exit, s.t_enter) << context << " segment " << n;
    if (n > 0) {
      ASSERT_EQ(s.t_enter, segs[n - 1].t_exit) << context << " segment " << n;
    }
    for (int a = 0; a < 3; ++a) {
      ASSERT_GE(s.from[a], 0.0) << context;
      ASSERT_LE(s.from[a], 1.0) << context;
      ASSERT_GE(s.to[a], 0.0) << context;
      ASSERT_LE(s.to[a], 1.0) << context;
    }
    const Eigen::Vector3d cell(s.cell[0], s.cell[1], s.cell[2]);
    const Eigen::Vector3d g_from = v.to_grid(ray.origin + s.t_enter * ray.direction) - cell;
    const Eigen::Vector3d g_to = v.to_grid(ray.origin + s.t_exit * ray.direction) - cell;
    EXPECT_LT((g_from - s.from).cwiseAbs().maxCoeff(), tol) << context << " segment " << n;
    EXPECT_LT((g_to - s.to).cwiseAbs().maxCoeff(), tol) << context << " segment " << n;
    if (n > 0) {
      const Eigen::Vector3d prev_world =
          Eigen::Vector3d(segs[n - 1].cell[0], segs[n - 1].cell[1], segs[n - 1].cell[2]) +
          segs[n - 1].to;
      EXPECT_EQ(prev_world, cell + s.from) << context << " segment " << n;
    }
  }
}

// position_error and PositionErrors bound the l1 distance of every segment end from the exact
// ray's point at the same t, computed independently in long double (tests/recon/ray_reference.h's
// grid line), and stay tiny.
void expect_positions_bounded(const RectVolume& v, const Ray& ray,
                              const std::vector<CellSegment>& segs, const std::string& context) {
  std::array<testing::Real, 3> g0, dg;
  testing::grid_line(v, ray, g0, dg);
  const GridLine line = grid_line(v, ray);
  const BoxClip clip = clip_to_volume(v, line);
  const PositionErrors fast(line, std::max(std::fabs(clip.t_enter), std::fabs(clip.t_exit)),
                            v.dims());
  for (std::size_t n = 0; n < segs.size(); ++n) {
    const CellSegment& s = segs[n];
    for (const auto& [t, p] : {std::pair{s.t_enter, s.from}, std::pair{s.t_exit, s.to}}) {
      testing::Real distance = 0;
      for (int a = 0; a < 3; ++a)
        distance += std::fabs(s.cell[a] + static_cast<testing::Real>(p[a]) -
                              (g0[a] + static_cast<testing::Real>(t) * dg[a]));
      for (const double bound : {position_error(line, t, s.cell, p), fast(t, s.cell, p)}) {
        ASSERT_LE(distance, bound) << context << " segment " << n << " t " << t;
        ASSERT_LT(bound, 1e-12) << context << " segment " << n;
      }
    }
  }
}

// The traversal's segments (ignoring pieces shorter than `tiny`, which rounding may create at
// near-coincident crossings) equal the brute-force pieces: same cells, same t to 1e-9.
void expect_matches_brute_force(const RectVolume& v, const Ray& ray, const std::string& context) {
  const auto segs = walk(v, ray);
  const testing::RefRay ref = testing::reference_cells(v, ray);
  ASSERT_EQ(ref.hit, !segs.empty()) << context;
  if (!ref.hit) return;
  constexpr double tiny = 1e-9;
  std::vector<CellSegment> kept;
  for (const auto& s : segs)
    if (s.length() > tiny) kept.push_back(s);
  std::vector<testing::RefSegment> ref_kept;
  for (const auto& s : ref.segments)
    if (s.t1 - s.t0 > tiny) ref_kept.push_back(s);
  ASSERT_EQ(kept.size(), ref_kept.size()) << context;
  for (std::size_t n = 0; n < kept.size(); ++n) {
    EXPECT_EQ(kept[n].cell, ref_kept[n].cell) << context << " piece " << n;
    EXPECT_NEAR(kept[n].t_enter, static_cast<double>(ref_kept[n].t0), 1e-9) << context;
    EXPECT_NEAR(kept[n].t_exit, static_cast<double>(ref_kept[n].t1), 1e-9) << context;
  }
  // The clip's t_error bounds its distance from the exact crossings (long double, ~1e-19
  // relative: far inside t_error's own margin of a few ulps).
  const BoxClip clip = clip_to_volume(v, ray);
  EXPECT_LE(std::fabs(clip.t_enter - ref.t_enter), clip.t_error) << context;
  EXPECT_LE(std::fabs(clip.t_exit - ref.t_exit), clip.t_error) << context;
  EXPECT_LT(clip.t_error, 1e-12 * (1 + ref.t_exit)) << context;  // and is tiny
  EXPECT_EQ(segs.front().t_enter, clip.t_enter) << context;
  expect_positions_bounded(v, ray, segs, context);
  expect_consistent(v, ray, segs, 1e-9, context);
}

TEST(RectTraversal, RandomRaysMatchBruteForce) {
  const unsigned seed = 20240611;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  int hits = 0;
  for (int trial = 0; trial < 3000; ++trial) {
    const std::array<int, 3> dims{2 + int(u(rng) * 6), 2 + int(u(rng) * 6), 2 + int(u(rng) * 6)};
    const Eigen::Vector3d spacing(0.3 + 2 * u(rng), 0.3 + 2 * u(rng), 0.3 + 2 * u(rng));
    const Eigen::Vector3d origin(4 * u(rng) - 2, 4 * u(rng) - 2, 4 * u(rng) - 2);
    RectVolume v(dims, origin, spacing);
    const Eigen::Vector3d lo = v.bounds().min(), hi = v.bounds().max(), ext = hi - lo;
    Eigen::Vector3d o, target;
    for (int a = 0; a < 3; ++a) {
      o[a] = lo[a] - ext[a] + 3 * ext[a] * u(rng);  // often outside, sometimes inside
      target[a] = lo[a] + ext[a] * u(rng);          // aim into the box mostly
    }
    Eigen::Vector3d d = trial % 5 == 0 ? Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5)
                                       : Eigen::Vector3d(target - o);
    if (trial % 7 == 0) d[trial % 3] = 0;  // zero components
    if (d.norm() == 0) continue;
    const Ray ray = make_ray(o, d);
    const std::string context = "seed " + std::to_string(seed) + " trial " + std::to_string(trial) +
                                " (replay: set trial loop start to this trial)";
    expect_matches_brute_force(v, ray, context);
    if (HasFatalFailure() || HasNonfatalFailure()) return;
    hits += !walk(v, ray).empty();
  }
  EXPECT_GT(hits, 1500);  // the sample really exercises hitting rays
}

// skip_to(t) restarts the walk at t: the segments from there are the traversal of the rest of
// the ray (contiguous from exactly t to the exit, every consistency invariant, positions within
// their bounds) and their cells are the brute-force cells of [t, t_exit]; a t at or past the exit
// ends the walk, and a t before the current position changes nothing.
TEST(RectTraversal, SkipToRestartsAtTheGivenParameter) {
  const unsigned seed = 20261213;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  int restarted = 0;
  for (int trial = 0; trial < 500; ++trial) {
    const std::array<int, 3> dims{3 + int(u(rng) * 8), 3 + int(u(rng) * 8), 3 + int(u(rng) * 8)};
    const RectVolume v(dims, Eigen::Vector3d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5),
                       Eigen::Vector3d(0.3 + u(rng), 0.3 + u(rng), 0.3 + u(rng)));
    const Eigen::Vector3d lo = v.bounds().min(), ext = v.bounds().diagonal();
    Eigen::Vector3d o, target;
    for (int a = 0; a < 3; ++a) {
      o[a] = lo[a] - ext[a] + 3 * ext[a] * u(rng);
      target[a] = lo[a] + ext[a] * u(rng);
    }
    Eigen::Vector3d d = target - o;
    if (trial % 4 == 0) d[trial % 3] = 0;
    if (d.norm() == 0) continue;
    const Ray ray = make_ray(o, d);
    const std::string context =
        "seed " + std::to_string(seed) + " trial " + std::to_string(trial) +
        " (replay: --gtest_filter=RectTraversal.SkipToRestartsAtTheGivenParameter)";
    RectTraversal walk(v, ray);
    if (!walk.hit()) {
      EXPECT_FALSE(walk.skip_to(1.0)) << context;
      continue;
    }
    const BoxClip clip = walk.clip();
    CellSegment first;
    ASSERT_TRUE(walk.next(first)) << context;
    // Somewhere after the first segment, sometimes exactly on a crossing.
    const double t =
        trial % 3 == 0 ? first.t_exit : first.t_exit + u(rng) * (clip.t_exit - first.t_exit);
    if (!(t < clip.t_exit)) continue;
    walk.skip_to(first.t_enter);  // backwards: changes nothing
    ASSERT_TRUE(walk.skip_to(t)) << context;
    std::vector<CellSegment> rest;
    CellSegment s;
    while (walk.next(s)) rest.push_back(s);
    ASSERT_FALSE(rest.empty()) << context;
    EXPECT_EQ(rest.front().t_enter, t) << context;
    // (The last crossing may round a hair before the exit and end the walk there, as always.)
    EXPECT_LE(rest.back().t_exit, clip.t_exit) << context;
    EXPECT_NEAR(rest.back().t_exit, clip.t_exit, 1e-9 * (1 + clip.t_exit)) << context;
    expect_consistent(v, ray, rest, 1e-9, context);
    expect_positions_bounded(v, ray, rest, context);
    // Cells against brute force: every piece of the reference longer than rounding that lies
    // in [t, t_exit] is one of the restarted walk's cells at the same parameters.
    const testing::RefRay ref = testing::reference_cells(v, ray);
    for (const testing::RefSegment& r : ref.segments) {
      if (r.t1 - r.t0 < 1e-9 || r.t0 < t - 1e-9) continue;
      const double mid = static_cast<double>(0.5L * (r.t0 + r.t1));
      bool found = false;
      for (const CellSegment& c : rest)
        found |= c.t_enter <= mid && mid <= c.t_exit && c.cell == r.cell;
      EXPECT_TRUE(found) << context << " piece at " << mid;
    }
    // After the last segment nothing restarts inside it (no overlap), nor at the exit.
    EXPECT_FALSE(walk.skip_to(0.5 * (rest.back().t_enter + rest.back().t_exit))) << context;
    EXPECT_FALSE(walk.skip_to(clip.t_exit)) << context;
    EXPECT_FALSE(walk.next(s)) << context;
    ++restarted;
    if (HasFailure()) return;
  }
  EXPECT_GT(restarted, 150);
}

TEST(RectTraversal, AxisAlignedRaysVisitEveryCellOnce) {
  RectVolume v({6, 4, 5}, Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0.5, 2, 1.25));
  // +x through the interior of cells (1, 2) in y, z.
  const Eigen::Vector3d p(0, 2 + 1.3 * 2, 3 + 2.6 * 1.25);
  auto segs = walk(v, make_ray(p, Eigen::Vector3d(1, 0, 0)));
  ASSERT_EQ(segs.size(), 5u);
  for (int i = 0; i < 5; ++i) {
    EXPECT_EQ(segs[i].cell, (std::array<int, 3>{i, 1, 2}));
    EXPECT_DOUBLE_EQ(segs[i].length(), 0.5);
    EXPECT_EQ(segs[i].from[0], 0.0);
    EXPECT_EQ(segs[i].to[0], 1.0);
  }
  EXPECT_DOUBLE_EQ(segs.front().t_enter, 1.0);
  // -z: cells visited in decreasing k.
  const Eigen::Vector3d q(1 + 0.7 * 0.5, 2 + 0.5 * 2, 100);
  segs = walk(v, make_ray(q, Eigen::Vector3d(0, 0, -3)));
  ASSERT_EQ(segs.size(), 4u);
  for (int n = 0; n < 4; ++n) {
    EXPECT_EQ(segs[n].cell, (std::array<int, 3>{0, 0, 3 - n}));
    EXPECT_DOUBLE_EQ(segs[n].length(), 1.25);
    EXPECT_EQ(segs[n].from[2], 1.0);
    EXPECT_EQ(segs[n].to[2], 0.0);
  }
}

TEST(RectTraversal, RayInAFacePicksTheUpperCellExceptOnTheLastPlane) {
  RectVolume v({5, 5, 5}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  // In the plane y = 2 (interior): cells with j = 2.
  auto segs = walk(v, make_ray({-1, 2, 0.5}, {1, 0, 0}));
  ASSERT_EQ(segs.size(), 4u);
  for (const auto& s : segs) {
    EXPECT_EQ(s.cell[1], 2);
    EXPECT_EQ(s.from[1], 0.0);
    EXPECT_EQ(s.to[1], 0.0);
  }
  // In the last plane y = 4: the cell below (j = 3), local y = 1.
  segs = walk(v, make_ray({-1, 4, 0.5}, {1, 0, 0}));
  ASSERT_EQ(segs.size(), 4u);
  for (const auto& s : segs) {
    EXPECT_EQ(s.cell[1], 3);
    EXPECT_EQ(s.to[1], 1.0);
  }
  // In the first plane y = 0 going in -x.
  segs = walk(v, make_ray({10, 0, 0.5}, {-1, 0, 0}));
  ASSERT_EQ(segs.size(), 4u);
  for (std::size_t n = 0; n < 4; ++n)
    EXPECT_EQ(segs[n].cell, (std::array<int, 3>{3 - int(n), 0, 0}));
}

TEST(RectTraversal, RayAlongAnEdge) {
  RectVolume v({4, 4, 4}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  const auto segs = walk(v, make_ray({1, 2, -5}, {0, 0, 1}));
  ASSERT_EQ(segs.size(), 3u);
  for (int n = 0; n < 3; ++n) {
    EXPECT_EQ(segs[n].cell, (std::array<int, 3>{1, 2, n}));
    EXPECT_EQ(segs[n].from.head<2>(), Eigen::Vector2d(0, 0));
  }
}

TEST(RectTraversal, DiagonalThroughCornersSkipsZeroLengthPieces) {
  RectVolume v({5, 5, 5}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  const auto segs = walk(v, make_ray({0, 0, 0}, {1, 1, 1}));
  ASSERT_EQ(segs.size(), 4u);
  for (int n = 0; n < 4; ++n) {
    EXPECT_EQ(segs[n].cell, (std::array<int, 3>{n, n, n}));
    EXPECT_NEAR(segs[n].length(), std::sqrt(3.0), 1e-12);
  }
  expect_matches_brute_force(v, make_ray({0, 0, 0}, {1, 1, 1}), "diagonal");
  // A diagonal in a face, crossing edges: z = 0 plane, direction (1, -1, 0) from (0, 4).
  expect_matches_brute_force(v, make_ray({0, 4, 0}, {1, -1, 0}), "face diagonal");
}

TEST(RectTraversal, OriginInsideStartsAtZero) {
  RectVolume v({5, 6, 7}, Eigen::Vector3d(-1, -1, -1), Eigen::Vector3d(0.5, 0.5, 0.5));
  const Eigen::Vector3d o(-0.2, 0.1, 0.6);  // grid (1.6, 2.2, 3.2)
  const auto segs = walk(v, make_ray(o, {0.3, -0.4, 0.5}));
  ASSERT_FALSE(segs.empty());
  EXPECT_EQ(segs.front().t_enter, 0.0);
  EXPECT_EQ(segs.front().cell, (std::array<int, 3>{1, 2, 3}));
  EXPECT_NEAR(segs.front().from[0], 0.6, 1e-12);
  EXPECT_NEAR(segs.front().from[1], 0.2, 1e-12);
  EXPECT_NEAR(segs.front().from[2], 0.2, 1e-12);
  expect_matches_brute_force(v, make_ray(o, {0.3, -0.4, 0.5}), "inside");
  // Origin exactly on an interior sample point, moving in -x: starts in the cell below in x.
  const auto segs2 = walk(v, make_ray({0, 0, 0}, {-1, 0, 0}));
  ASSERT_EQ(segs2.size(), 2u);
  EXPECT_EQ(segs2[0].cell, (std::array<int, 3>{1, 2, 2}));
}

TEST(RectTraversal, Misses) {
  RectVolume v({3, 3, 3}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  EXPECT_TRUE(walk(v, make_ray({-1, 1, 1}, {-1, 0, 0})).empty());   // pointing away
  EXPECT_TRUE(walk(v, make_ray({-1, 3.5, 1}, {1, 0, 0})).empty());  // parallel, outside
  EXPECT_TRUE(walk(v, make_ray({3, 1, 1}, {1, 0, 0})).empty());     // starts on the far face
  EXPECT_TRUE(walk(v, make_ray({-1, -1, 1}, {1, -1, 0})).empty());  // passes by the edge
  EXPECT_TRUE(walk(v, make_ray({-1, 1, 1}, {1, 5, 0})).empty());    // misses the side
  // Touching only the edge x = 0, y = 0: zero length inside, a miss.
  EXPECT_TRUE(walk(v, make_ray({-1, 1, 1}, {1, -1, 0})).empty());
  EXPECT_FALSE(clip_to_volume(v, make_ray({-1, 1, 1}, {1, -1, 0})).hit);
}

TEST(RectTraversal, IteratorAndCallbackAgreeAndCallbackCanStop) {
  RectVolume v({8, 8, 8}, Eigen::Vector3d::Zero(), Eigen::Vector3d::Ones());
  const Ray ray = make_ray({-1, 0.3, 0.7}, {1, 0.45, 0.2});
  RectTraversal it(v, ray);
  CellSegment s;
  std::vector<CellSegment> a;
  while (it.next(s)) a.push_back(s);
  const auto b = walk(v, ray);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t n = 0; n < a.size(); ++n) EXPECT_EQ(a[n].cell, b[n].cell);
  int seen = 0;
  const long visited = traverse(v, ray, [&](const CellSegment&) { return ++seen < 3; });
  EXPECT_EQ(seen, 3);
  EXPECT_EQ(visited, 3);
}

}  // namespace
}  // namespace echo4d::recon
