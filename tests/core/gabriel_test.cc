#include "ptsil/gabriel.h"

#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "ptsil/umbrella.h"

namespace ptsil {
namespace {

// p at the origin, its neighbours sorted by distance.
struct Neighbourhood {
  Points points;
  std::vector<PointId> nbrs;
};

Neighbourhood Sorted(const Points& around) {
  Neighbourhood h;
  h.points.push_back(Eigen::Vector3d::Zero());
  for (const auto& q : around) h.points.push_back(q);
  for (PointId i = 1; i < h.points.size(); ++i) h.nbrs.push_back(i);
  std::sort(h.nbrs.begin(), h.nbrs.end(),
            [&](PointId a, PointId b) { return h.points[a].norm() < h.points[b].norm(); });
  return h;
}

TEST(GabrielTest, PicksNearestNeighbourAndLargestAngle) {
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> c(-1, 1);
  for (int trial = 0; trial < 200; ++trial) {
    Points around;
    for (int i = 0; i < 16; ++i) around.emplace_back(c(rng), c(rng), 0.3 * c(rng));
    Neighbourhood h = Sorted(around);
    const GabrielTriangle t = CanonicalGabrielTriangle(h.points, 0, h.nbrs.data(), 16);
    ASSERT_TRUE(t.valid);
    EXPECT_EQ(t.q, h.nbrs[0]);
    // Brute force: the angle at u subtending pq is the largest over all other neighbours.
    auto angle_at = [&](PointId u) {
      const Eigen::Vector3d a = h.points[0] - h.points[u], b = h.points[t.q] - h.points[u];
      return std::acos(a.normalized().dot(b.normalized()));
    };
    for (PointId u : h.nbrs) {
      if (u == t.q) continue;
      EXPECT_LE(angle_at(u), angle_at(t.u) + 1e-12);
    }
    // Its circumradius, and the Gabriel property: no neighbour strictly inside the smallest
    // circumball (centred at the circumcentre, in the triangle's plane).
    const Eigen::Vector3d P = h.points[0], Q = h.points[t.q], U = h.points[t.u];
    const Eigen::Vector3d a = Q - P, b = U - P, n = a.cross(b);
    const Eigen::Vector3d centre =
        P + (b.squaredNorm() * n.cross(a) + a.squaredNorm() * b.cross(n)) / (2 * n.squaredNorm());
    EXPECT_NEAR((centre - P).norm(), t.circumradius, 1e-9);
    EXPECT_NEAR((centre - Q).norm(), t.circumradius, 1e-9);
    EXPECT_NEAR((centre - U).norm(), t.circumradius, 1e-9);
    for (PointId s : h.nbrs) EXPECT_GE((h.points[s] - centre).norm(), t.circumradius - 1e-9);
    EXPECT_NEAR(t.normal.norm(), 1.0, 1e-12);
    EXPECT_NEAR(t.normal.dot(a), 0.0, 1e-9);
    EXPECT_NEAR(t.normal.dot(b), 0.0, 1e-9);
  }
}

TEST(GabrielTest, PlaneNormalOnAPlane) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> c(-1, 1);
  const Eigen::Vector3d n = Eigen::Vector3d(1, 2, 3).normalized();
  const Eigen::Vector3d e1 = n.unitOrthogonal(), e2 = n.cross(e1);
  Points around;
  for (int i = 0; i < 16; ++i) around.push_back(c(rng) * e1 + c(rng) * e2);
  Neighbourhood h = Sorted(around);
  const GabrielTriangle t = CanonicalGabrielTriangle(h.points, 0, h.nbrs.data(), 16);
  ASSERT_TRUE(t.valid);
  EXPECT_NEAR(std::abs(t.normal.dot(n)), 1.0, 1e-12);
  EXPECT_TRUE(IsTrustworthy(h.points, 0, h.nbrs.data(), 16, t.normal, kPi / 6));
}

TEST(GabrielTest, TrustTestCountsHalfOfTheNeighbours) {
  // 8 neighbours in the plane z = 0 and 8 steeply above it: exactly half within ω → trusted;
  // 7 and 9 → not trusted.
  for (int in_plane : {7, 8, 9}) {
    Points around;
    for (int i = 0; i < 16; ++i) {
      const double a = 2 * kPi * i / 16;
      around.emplace_back(std::cos(a), std::sin(a), i < in_plane ? 0.0 : 1.5);
    }
    Neighbourhood h = Sorted(around);
    EXPECT_EQ(IsTrustworthy(h.points, 0, h.nbrs.data(), 16, Eigen::Vector3d::UnitZ(), kPi / 6),
              in_plane >= 8)
        << in_plane;
  }
}

TEST(GabrielTest, CoincidentAndCollinearNeighboursAreSkipped) {
  Points pts = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 0),
                Eigen::Vector3d(2, 0, 0), Eigen::Vector3d(0.5, 1, 0)};
  std::vector<PointId> nbrs = {1, 2, 4, 3};
  const GabrielTriangle t = CanonicalGabrielTriangle(pts, 0, nbrs.data(), 4);
  ASSERT_TRUE(t.valid);
  EXPECT_EQ(t.q, 2u);  // the coincident point 1 is no neighbour
  EXPECT_EQ(t.u, 4u);  // point 3 is collinear with p and q
  EXPECT_TRUE(std::isfinite(t.circumradius));
  // All coincident or collinear: no triangle, no NaN.
  Points line = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero(), Eigen::Vector3d(1, 0, 0),
                 Eigen::Vector3d(2, 0, 0)};
  std::vector<PointId> ln = {1, 2, 3};
  EXPECT_FALSE(CanonicalGabrielTriangle(line, 0, ln.data(), 3).valid);
}

// A t_G whose plane few neighbours lie near (the sliver of mesh-vertex rows, where u sits beside
// q and [p, q, u] stands across the surface): the reference plane is the neighbours' plane.
TEST(GabrielTest, ReferencePlaneReplacesAPoorlySupportedTriangleByTheSurfacePlane) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> c(-1, 1);
  const Eigen::Vector3d surface = Eigen::Vector3d(0.2, -0.1, 1).normalized();
  const Eigen::Vector3d e1 = surface.cross(Eigen::Vector3d::UnitX()).normalized();
  const Eigen::Vector3d e2 = surface.cross(e1);
  Points around;
  for (int i = 0; i < 16; ++i)
    around.push_back(c(rng) * e1 + c(rng) * e2 + 0.02 * c(rng) * surface);
  const Neighbourhood h = Sorted(around);
  GabrielTriangle sliver;
  sliver.valid = true;
  sliver.normal = e1;  // a plane standing across the surface
  ASSERT_FALSE(IsTrustworthy(h.points, 0, h.nbrs.data(), 16, sliver.normal, kPi / 6));
  const Eigen::Vector3d n =
      ReferencePlane(h.points, 0, h.nbrs.data(), 16, sliver, kPi / 6 - kPi / 18);
  EXPECT_GT(std::abs(n.dot(surface)), std::cos(10 * kPi / 180));
  EXPECT_TRUE(IsTrustworthy(h.points, 0, h.nbrs.data(), 16, n, kPi / 6));
}

TEST(GabrielTest, ReferencePlaneKeepsAWellSupportedGabrielTriangle) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> c(-1, 1);
  Points around;
  for (int i = 0; i < 16; ++i) around.emplace_back(c(rng), c(rng), 0.01 * c(rng));
  const Neighbourhood h = Sorted(around);
  const GabrielTriangle t = CanonicalGabrielTriangle(h.points, 0, h.nbrs.data(), 16);
  ASSERT_TRUE(t.valid);
  const Eigen::Vector3d n = ReferencePlane(h.points, 0, h.nbrs.data(), 16, t, kPi / 6 - kPi / 18);
  EXPECT_GT(std::abs(n.z()), std::cos(5 * kPi / 180));
  GabrielTriangle invalid;
  EXPECT_EQ(ReferencePlane(h.points, 0, h.nbrs.data(), 16, invalid, kPi / 9),
            Eigen::Vector3d::Zero());
}

}  // namespace
}  // namespace ptsil
