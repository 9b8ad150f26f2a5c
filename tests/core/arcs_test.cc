#include "ptsil/arcs.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "mesh_test_util.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/sgs.h"

namespace ptsil {
namespace {

using testing::IntOrient;
using testing::TorusMesh;
using testing::Tri;

// Mesh edges (a < b) with their faces' facing for eye e.
struct MeshEdges {
  std::map<Arc, std::vector<bool>> faces;
};

MeshEdges EdgesOf(const Points& points, const std::vector<Tri>& triangles,
                  const Eigen::Vector3d& e) {
  MeshEdges m;
  for (const Tri& t : triangles) {
    const bool f = IntOrient(points[t[0]], points[t[1]], points[t[2]], e) > 0;
    for (int c = 0; c < 3; ++c) {
      const PointId a = t[c], b = t[(c + 1) % 3];
      m.faces[{std::min(a, b), std::max(a, b)}].push_back(f);
    }
  }
  return m;
}

TEST(ConsensusArcs, AreTheMeshSilhouetteEdgesOnAClosedMesh) {
  Points points;
  std::vector<Tri> triangles;
  TorusMesh(48, 24, false, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  std::mt19937_64 rng(1);
  std::uniform_int_distribution<long long> coord(-40000, 40000);
  for (int view = 0; view < 60; ++view) {
    const Eigen::Vector3d e(coord(rng), coord(rng), coord(rng) / 2);
    std::vector<Arc> truth;
    for (const auto& [edge, f] : EdgesOf(points, triangles, e).faces) {
      ASSERT_EQ(f.size(), 2u);
      if (f[0] != f[1]) truth.push_back(edge);
    }
    const std::vector<PointId> s = BruteForceSilhouette(points, u, e, BoundaryMode::kNone);
    const std::vector<Arc> arcs = ConsensusArcs(points, u, s, e, BoundaryMode::kNone);
    EXPECT_EQ(arcs, truth);
    EXPECT_FALSE(arcs.empty());
    // The arcs at a subset are the arcs touching it.
    std::vector<PointId> at;
    for (std::size_t i = 0; i < s.size(); i += 3) at.push_back(s[i]);
    std::vector<Arc> expected;
    for (const Arc& a : arcs) {
      if (std::binary_search(at.begin(), at.end(), a[0]) ||
          std::binary_search(at.begin(), at.end(), a[1])) {
        expected.push_back(a);
      }
    }
    EXPECT_EQ(ConsensusArcsAt(points, u, at, s, e, BoundaryMode::kNone), expected);
  }
}

TEST(ConsensusArcs, BoundaryEdgesFollowTheBoundaryMode) {
  std::mt19937_64 rng(2);
  std::uniform_int_distribution<long long> coord(-40000, 40000);
  for (const bool cylinder : {false, true}) {
    Points points;
    std::vector<Tri> triangles;
    if (cylinder) {
      testing::CylinderMesh(40, 5, /*inward=*/true, &points, &triangles);
    } else {
      TorusMesh(40, 20, true, &points, &triangles);
    }
    const Umbrellas u = UmbrellasFromMesh(points, triangles);
    for (BoundaryMode mode :
         {BoundaryMode::kNone, BoundaryMode::kFrontFacing, BoundaryMode::kAlwaysOn}) {
      for (int view = 0; view < 30; ++view) {
        const Eigen::Vector3d e(coord(rng), coord(rng), coord(rng));
        std::vector<Arc> truth;
        for (const auto& [edge, f] : EdgesOf(points, triangles, e).faces) {
          const bool on = f.size() == 2                        ? f[0] != f[1]
                          : mode == BoundaryMode::kAlwaysOn    ? true
                          : mode == BoundaryMode::kFrontFacing ? f[0]
                                                               : false;
          if (on) truth.push_back(edge);
        }
        const std::vector<PointId> s = BruteForceSilhouette(points, u, e, mode);
        EXPECT_EQ(ConsensusArcs(points, u, s, e, mode), truth) << static_cast<int>(mode);
        // The arcs at the boundary points are the true arcs touching them.
        std::vector<PointId> at;
        for (PointId p : s) {
          if (HasBoundaryEdge(u, p)) at.push_back(p);
        }
        std::vector<Arc> expected;
        for (const Arc& a : truth) {
          if (std::binary_search(at.begin(), at.end(), a[0]) ||
              std::binary_search(at.begin(), at.end(), a[1])) {
            expected.push_back(a);
          }
        }
        EXPECT_EQ(ConsensusArcsAt(points, u, at, s, e, mode), expected) << static_cast<int>(mode);
      }
    }
  }
}

TEST(ConsensusArcs, OpenEndsOfAPointNotFlaggedAsBoundaryAreNoBoundaryEdges) {
  // The boundary modes read the flags (IsBoundaryEdge): with no point flagged, every mode's arcs
  // are the contour's, as for a point whose open ends are held fans' (umbrella.h).
  Points points;
  std::vector<Tri> triangles;
  TorusMesh(40, 20, true, &points, &triangles);
  Umbrellas u = UmbrellasFromMesh(points, triangles);
  std::fill(u.flags.begin(), u.flags.end(), std::uint8_t{0});
  std::mt19937_64 rng(3);
  std::uniform_int_distribution<long long> coord(-40000, 40000);
  std::size_t arcs_at_open_ends = 0;
  for (int view = 0; view < 30; ++view) {
    const Eigen::Vector3d e(coord(rng), coord(rng), coord(rng));
    std::vector<Arc> contour;
    for (const auto& [edge, f] : EdgesOf(points, triangles, e).faces) {
      if (f.size() == 2 && f[0] != f[1]) contour.push_back(edge);
    }
    for (BoundaryMode mode : {BoundaryMode::kFrontFacing, BoundaryMode::kAlwaysOn}) {
      const std::vector<PointId> s = BruteForceSilhouette(points, u, e, mode);
      EXPECT_EQ(s, BruteForceSilhouette(points, u, e, BoundaryMode::kNone));
      EXPECT_EQ(ConsensusArcs(points, u, s, e, mode), contour) << static_cast<int>(mode);
      for (PointId p : s) arcs_at_open_ends += !u.IsComplete(u.first_umbrella[p]);
    }
  }
  EXPECT_GT(arcs_at_open_ends, 0u);  // the contour reaches the open rim
}

TEST(BoundaryArcs, AreTheMeshBoundaryEdges) {
  Points points;
  std::vector<Tri> triangles;
  TorusMesh(40, 20, true, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  std::vector<Arc> truth;
  for (const auto& [edge, f] : EdgesOf(points, triangles, {0, 0, 1}).faces) {
    if (f.size() == 1) truth.push_back(edge);
  }
  EXPECT_EQ(truth.size(), 80u);  // two loops of 40
  EXPECT_EQ(BoundaryArcs(u), truth);
  // A boundary edge only one end reports is not an arc.
  Umbrellas one_sided = u;
  const PointId p = truth[0][0];
  const std::size_t w = one_sided.first_umbrella[p];
  std::fill(one_sided.open.begin() + one_sided.ring_begin[w],
            one_sided.open.begin() + one_sided.ring_begin[w + 1], 0);
  const std::vector<Arc> fewer = BoundaryArcs(one_sided);
  EXPECT_LT(fewer.size(), truth.size());
  for (const Arc& a : fewer) EXPECT_TRUE(a[0] != p && a[1] != p);
}

TEST(MutualEdgeArcs, AreTheMeshEdgesAmongMembers) {
  Points points;
  std::vector<Tri> triangles;
  TorusMesh(24, 12, false, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  std::vector<PointId> members;
  for (PointId p = 0; p < points.size(); p += 2) members.push_back(p);
  std::vector<Arc> truth;
  for (const auto& [edge, f] : EdgesOf(points, triangles, {0, 0, 1}).faces) {
    if (edge[0] % 2 == 0 && edge[1] % 2 == 0) truth.push_back(edge);
  }
  EXPECT_EQ(MutualEdgeArcs(u, members), truth);
}

TEST(ConsensusArcs, OnNaiveSphereLieAlongTheSilhouetteCircle) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> g;
  Points points;
  for (int i = 0; i < 6000; ++i)
    points.push_back(Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
  KnnOptions k;
  k.threads = 2;
  const Umbrellas u = BuildNaiveUmbrellas(points, ComputeKnn(points, k), 16, 2);
  const double spacing = std::sqrt(4 * kPi / points.size());
  const Eigen::Vector3d e(0.5, -2.0, 2.5);
  const Eigen::Vector3d axis = e.normalized();
  const double h = 1 / e.norm();  // the silhouette circle: x·axis = h on the unit sphere
  const std::vector<PointId> s = BruteForceSilhouette(points, u, e, BoundaryMode::kAlwaysOn);
  const std::vector<Arc> arcs = ConsensusArcs(points, u, s, e, BoundaryMode::kAlwaysOn);
  ASSERT_GT(arcs.size(), 50u);
  const Eigen::Vector3d x0 = axis.unitOrthogonal(), y0 = axis.cross(x0);
  std::vector<bool> covered(72, false);
  for (const Arc& a : arcs) {
    for (PointId p : a) {
      // Distance from the point to the circle.
      const Eigen::Vector3d c =
          h * axis + std::sqrt(1 - h * h) * (points[p] - points[p].dot(axis) * axis).normalized();
      EXPECT_LT((points[p] - c).norm(), 2.5 * spacing) << p;
      const double angle = std::atan2(points[p].dot(y0), points[p].dot(x0));
      covered[static_cast<int>((angle + kPi) / (2 * kPi) * 72) % 72] = true;
    }
  }
  // The arcs go all the way around (every 5° sector has one).
  EXPECT_EQ(std::count(covered.begin(), covered.end(), true), 72);
}

}  // namespace
}  // namespace ptsil
