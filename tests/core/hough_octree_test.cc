#include "ptsil/hough_octree.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "mesh_test_util.h"
#include "ptsil/arcs.h"
#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/sgs.h"

namespace ptsil {
namespace {

using testing::Includes;
using testing::Minus;
using testing::TorusMesh;
using testing::Tri;

// Views of every kind issue 3 asks for, in one sequence (consecutive pairs are the updates).
std::vector<Eigen::Vector3d> Views(const Points& points, const Umbrellas& umbrellas,
                                   std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1, 1);
  const Bounds b = ComputeBounds(points);
  const Eigen::Vector3d c = b.Center();
  const double s = b.Diagonal();
  auto random_dir = [&] {
    Eigen::Vector3d d;
    do d = Eigen::Vector3d(unit(rng), unit(rng), unit(rng));
    while (d.norm() < 0.1 || d.norm() > 1);
    return d.normalized();
  };
  std::vector<Eigen::Vector3d> eyes;
  for (double step_deg : {0.25, 1.0, 5.0}) {  // orbits, outside and inside the cloud
    for (double radius : {0.3 * s, 1.5 * s, 4 * s}) {
      const Eigen::Vector3d axis = random_dir();
      const Eigen::Vector3d start = axis.cross(random_dir()).normalized() * radius;
      for (int k = 0; k < 40; ++k) {
        eyes.push_back(c + Eigen::AngleAxisd(k * step_deg * kPi / 180, axis) * start);
      }
    }
  }
  for (int k = 0; k < 120; ++k)
    eyes.push_back(c + 3 * s * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)));
  for (int k = 0; k < 120; ++k) {  // inside the bounding box
    eyes.push_back(
        (b.min.array() +
         (b.max - b.min).array() * (0.5 + 0.5 * Eigen::Array3d(unit(rng), unit(rng), unit(rng))))
            .matrix());
  }
  std::uniform_int_distribution<std::size_t> pick(0, points.size() - 1);
  for (int k = 0; k < 120; ++k) eyes.push_back(points[pick(rng)]);  // on all of a point's planes
  for (int k = 0; k < 120;) {  // on (or within rounding of) one face plane, near and far
    const PointId p = static_cast<PointId>(pick(rng));
    if (umbrellas.umbrella_count[p] == 0) continue;
    ++k;
    const std::size_t u = umbrellas.first_umbrella[p];
    const std::size_t j =
        std::uniform_int_distribution<std::size_t>(0, umbrellas.RingSize(u) - 2)(rng);
    const Eigen::Vector3d& a = points[umbrellas.ring[umbrellas.ring_begin[u] + j]];
    const Eigen::Vector3d& bb = points[umbrellas.ring[umbrellas.ring_begin[u] + j + 1]];
    const double x = 10 * unit(rng), y = (k % 2 ? 1000 : 10) * unit(rng);
    eyes.push_back(points[p] + x * (a - points[p]) + y * (bb - points[p]));
  }
  for (int k = 0; k < 120; ++k) eyes.push_back(c + (k % 2 ? 1e6 : 1e12) * s * random_dir());
  // Alternate far and near: long jumps.
  for (int k = 0; k < 60; ++k) eyes.push_back(c + (k % 2 ? 1e9 * s : 0.2 * s) * random_dir());
  return eyes;
}

// The index answers the contour generator: BoundaryMode::kNone throughout. Returns how many
// status changes the views made.
std::size_t ExpectIncrementalEqualsBruteForce(const Points& points, const Umbrellas& umbrellas,
                                              std::uint64_t seed, int leaf_size = 8) {
  constexpr BoundaryMode mode = BoundaryMode::kNone;
  HoughOctreeOptions options;
  options.threads = 2;
  options.leaf_size = leaf_size;
  const HoughOctree index(points, umbrellas, options);
  const std::vector<Eigen::Vector3d> eyes = Views(points, umbrellas, seed);
  EXPECT_GE(eyes.size(), 1000u);
  std::vector<PointId> prev = BruteForceSilhouette(points, umbrellas, eyes[0], mode);
  EXPECT_EQ(index.Extract(eyes[0]), prev);
  std::size_t changes = 0;
  std::vector<PointId> edges0, edges1;
  for (std::size_t i = 1; i < eyes.size(); ++i) {
    const std::vector<PointId> now = BruteForceSilhouette(points, umbrellas, eyes[i], mode);
    const HoughChange change = index.Update(eyes[i - 1], eyes[i], /*want_touched=*/true);
    EXPECT_EQ(change.entered, Minus(now, prev)) << "view " << i;
    EXPECT_EQ(change.left, Minus(prev, now)) << "view " << i;
    const std::vector<PointId> candidates = index.Candidates(eyes[i - 1], eyes[i]);
    EXPECT_TRUE(Includes(candidates, change.entered) && Includes(candidates, change.left));
    EXPECT_TRUE(Includes(change.touched, change.entered) && Includes(change.touched, change.left));
    if (i % 10 == 0) {
      EXPECT_EQ(index.Extract(eyes[i]), now) << "view " << i;
    }
    if (::testing::Test::HasFailure()) return 0;
    if (i % 50 == 0) {  // untouched points keep their silhouette edges
      for (PointId p = 0; p < points.size(); ++p) {
        if (std::binary_search(change.touched.begin(), change.touched.end(), p)) continue;
        SilhouetteEdges(points, umbrellas, p, eyes[i - 1], mode, &edges0);
        SilhouetteEdges(points, umbrellas, p, eyes[i], mode, &edges1);
        EXPECT_EQ(edges0, edges1) << "point " << p << " view " << i;
        if (edges0 != edges1) return 0;
      }
    }
    changes += change.entered.size() + change.left.size();
    prev = now;
  }
  return changes;
}

Umbrellas Naive(const Points& points) {
  KnnOptions k;
  k.threads = 2;
  return BuildNaiveUmbrellas(points, ComputeKnn(points, k), 16, 2);
}

Points RandomSphere(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Points points;
  while (points.size() < n) {
    const Eigen::Vector3d v(g(rng), g(rng), g(rng));
    if (v.norm() > 1e-3) points.push_back(v.normalized() + Eigen::Vector3d(0.3, -0.2, 0.1));
  }
  return points;
}

// Integer grid samples on the surface of the cube [−m, m]³: planes x = ±m are exact.
Points GridCube(int m) {
  Points points;
  for (int x = -m; x <= m; ++x) {
    for (int y = -m; y <= m; ++y) {
      for (int z = -m; z <= m; ++z) {
        if (std::max({std::abs(x), std::abs(y), std::abs(z)}) == m) points.emplace_back(x, y, z);
      }
    }
  }
  return points;
}

// The closed torus mesh's points and umbrellas.
Umbrellas TorusUmbrellas(int nu, int nv, Points* points) {
  std::vector<Tri> triangles;
  TorusMesh(nu, nv, false, points, &triangles);
  return UmbrellasFromMesh(*points, triangles);
}

TEST(HoughOctree, IncrementalEqualsBruteForceOnTorusMesh) {
  Points points;
  const Umbrellas u = TorusUmbrellas(64, 32, &points);
  const HoughOctree index(points, u, {8, 1});
  // The torus is centred on the origin: planes through it and mixed-σ points exist.
  EXPECT_GT(index.stats().exact_on_visit, 0u);
  EXPECT_GT(ExpectIncrementalEqualsBruteForce(points, u, 1), 1000u);  // the views really move it
}

TEST(HoughOctree, IncrementalEqualsBruteForceForOtherLeafSizes) {
  // Leaves of one group put mixed points' groups in nodes strictly between the two spheres,
  // which an update must still reach; larger leaves mix exact and plain groups.
  Points points;
  const Umbrellas u = TorusUmbrellas(48, 24, &points);
  for (int leaf : {1, 3, 64})
    EXPECT_GT(ExpectIncrementalEqualsBruteForce(points, u, 20, leaf), 1000u);
}

TEST(HoughOctree, ReportsWorkWithoutChangingAnswers) {
  Points points;
  const Umbrellas u = TorusUmbrellas(48, 24, &points);
  const HoughOctree index(points, u, {8, 1});
  const Eigen::Vector3d a(30000, 5000, 8000), b(29990, 5200, 8000);
  std::size_t work = 7;
  EXPECT_EQ(index.Extract(a, &work), index.Extract(a));
  EXPECT_GT(work, 7u + index.stats().exact_on_visit);  // adds to what is there
  const HoughChange small = index.Update(a, b),
                    large = index.Update(a, Eigen::Vector3d(b.x(), b.y(), -8000));
  EXPECT_GT(small.work, 0u);
  EXPECT_GT(large.work, small.work);  // a wider band costs more
}

TEST(HoughOctree, IncrementalEqualsBruteForceWithDegenerateFaces) {
  Points points;
  std::vector<Tri> triangles;
  TorusMesh(40, 20, false, &points, &triangles);
  points[45] = points[46];  // zero-area faces: always tested exactly
  points[300] = 0.5 * (points[299] + points[301]);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  const HoughOctree index(points, u, {8, 1});
  EXPECT_GT(index.stats().always_exact, 0u);
  EXPECT_GT(ExpectIncrementalEqualsBruteForce(points, u, 2), 1000u);
}

TEST(HoughOctree, IncrementalEqualsBruteForceOnNaiveSphere) {
  const Points points = RandomSphere(3000, 3);
  EXPECT_GT(ExpectIncrementalEqualsBruteForce(points, Naive(points), 3), 1000u);
}

TEST(HoughOctree, IncrementalEqualsBruteForceOnGridCubeWithEyesOnFacePlanes) {
  const Points points = GridCube(10);
  const Umbrellas u = Naive(points);
  EXPECT_GT(ExpectIncrementalEqualsBruteForce(points, u, 4), 1000u);
  // Eyes exactly on the cube's face planes, moving within and across them.
  const HoughOctree index(points, u, {});
  std::mt19937_64 rng(9);
  std::uniform_int_distribution<int> coord(-40, 40), axis(0, 2), sign(0, 1);
  Eigen::Vector3d prev(25, 3, 1);
  std::vector<PointId> prev_set = BruteForceSilhouette(points, u, prev, BoundaryMode::kNone);
  for (int k = 0; k < 1000; ++k) {
    Eigen::Vector3d e(coord(rng), coord(rng), coord(rng));
    e[axis(rng)] = sign(rng) ? 10 : -10;
    const std::vector<PointId> now = BruteForceSilhouette(points, u, e, BoundaryMode::kNone);
    const HoughChange change = index.Update(prev, e);
    ASSERT_EQ(change.entered, Minus(now, prev_set));
    ASSERT_EQ(change.left, Minus(prev_set, now));
    prev = e;
    prev_set = now;
  }
}

TEST(HoughOctree, IncrementalEqualsBruteForceOnOpenSurface) {
  // A half torus tube: open, with two boundary loops (ignored by the index: kNone).
  Points points;
  std::vector<Tri> all, half;
  TorusMesh(48, 24, false, &points, &all);
  for (const Tri& t : all) {
    bool keep = true;
    for (PointId v : t) keep = keep && (v % 24) <= 12;
    if (keep && !((t[0] % 24 == 12 && t[1] % 24 == 0) || (t[1] % 24 == 12 && t[2] % 24 == 0))) {
      half.push_back(t);
    }
  }
  const Umbrellas u = UmbrellasFromMesh(points, half);
  ASSERT_GT(BoundaryArcs(u).size(), 0u);
  EXPECT_GT(ExpectIncrementalEqualsBruteForce(points, u, 10), 1000u);
}

TEST(HoughOctree, PlanarCloudMovesTheOriginOffItsPlane) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> unit(-1, 1);
  Points points;
  while (points.size() < 2000) {
    const double x = unit(rng), y = unit(rng);
    if (x * x + y * y <= 1) points.emplace_back(x, y, 0);
  }
  const Umbrellas u = Naive(points);
  const HoughOctree index(points, u, {});
  EXPECT_GT(std::abs(index.origin().z()), 0.1);  // the centre lies on every plane
  EXPECT_EQ(index.stats().always_exact, 0u);
  // Flat: every point's faces share one plane, so the contour generator is always empty.
  EXPECT_EQ(ExpectIncrementalEqualsBruteForce(points, u, 6), 0u);
}

TEST(HoughOctree, IndexIsSmallAndSameForAnyThreadCount) {
  const Points points = RandomSphere(20000, 8);
  const Umbrellas u = Naive(points);
  const HoughOctree one(points, u, {8, 1});
  const HoughOctree two(points, u, {8, 2});
  const double per_point = static_cast<double>(one.MemoryBytes()) / points.size();
  EXPECT_LE(per_point, 150.0);
  EXPECT_EQ(one.stats().faces, two.stats().faces);
  EXPECT_EQ(one.stats().nodes, two.stats().nodes);
  const Eigen::Vector3d e(3, 1, -2), f(2.9, 1.2, -2);
  EXPECT_EQ(one.Extract(e), two.Extract(e));
  EXPECT_EQ(one.Update(e, f).entered, two.Update(e, f).entered);
  // Incremental work is local: a small step re-tests far fewer points than there are.
  EXPECT_LT(one.Candidates(e, f).size(), points.size() / 10);
}

TEST(HoughOctree, RejectsBadInput) {
  const Points points = RandomSphere(200, 1);
  const Umbrellas u = Naive(points);
  const HoughOctree index(points, u, {});
  const double nan = std::nan("");
  EXPECT_THROW(index.Extract(Eigen::Vector3d(nan, 0, 0)), Error);
  EXPECT_THROW(index.Update(Eigen::Vector3d(0, 0, 1e200), Eigen::Vector3d(0, 0, 1)), Error);
  Points fewer(points.begin(), points.end() - 1);
  EXPECT_THROW(HoughOctree(fewer, u, {}), Error);
  HoughOctreeOptions bad;
  bad.leaf_size = 0;
  EXPECT_THROW(HoughOctree(points, u, bad), Error);
}

TEST(HoughOctree, EmptyAndUmbrellaFreeClouds) {
  const Points none;
  const Umbrellas empty = UmbrellasFromMesh(none, {});
  const HoughOctree index(none, empty, {});
  EXPECT_TRUE(index.Extract(Eigen::Vector3d(1, 2, 3)).empty());
  const Points lonely{Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0)};
  const Umbrellas no_faces = UmbrellasFromMesh(lonely, {});
  const HoughOctree index2(lonely, no_faces, {});
  EXPECT_EQ(index2.stats().without_umbrella, 2u);
  EXPECT_TRUE(index2.Update(Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0, 5, 0)).entered.empty());
}

}  // namespace
}  // namespace ptsil
