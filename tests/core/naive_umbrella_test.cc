#include "ptsil/naive_umbrella.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <random>
#include <set>

#include <gtest/gtest.h>

#include "ptsil/error.h"

namespace ptsil {
namespace {

KnnGraph Knn(const Points& points, int k = 16) {
  KnnOptions o;
  o.k = k;
  o.threads = 2;
  return ComputeKnn(points, o);
}

std::vector<PointId> Ring(const Umbrellas& u, PointId p) {
  const std::size_t w = u.first_umbrella[p];
  return {u.ring.begin() + u.ring_begin[w], u.ring.begin() + u.ring_begin[w + 1]};
}

TEST(NaiveUmbrellas, TriangularLatticeGivesTheSixLatticeNeighbours) {
  // A slightly rotated, tilted triangular lattice (no exactly cocircular quadruples of a square
  // grid): every interior point's Delaunay one-ring is its six lattice neighbours.
  const int m = 20;
  Points points;
  const Eigen::Matrix3d rot = (Eigen::AngleAxisd(0.3, Eigen::Vector3d::UnitX()) *
                               Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()))
                                  .toRotationMatrix();
  for (int j = 0; j < m; ++j) {
    for (int i = 0; i < m; ++i) {
      points.push_back(rot * Eigen::Vector3d(i + 0.5 * j, j * std::sqrt(3.0) / 2, 0));
    }
  }
  const Umbrellas u = BuildNaiveUmbrellas(points, Knn(points), 16, 2);
  for (int j = 2; j < m - 2; ++j) {
    for (int i = 2; i < m - 2; ++i) {
      const PointId p = j * m + i;
      std::vector<PointId> ring = Ring(u, p);
      std::sort(ring.begin(), ring.end());
      std::vector<PointId> expected{p - m, p - m + 1, p - 1, p + 1, p + m - 1, p + m};
      std::sort(expected.begin(), expected.end());
      EXPECT_EQ(ring, expected) << p;
      EXPECT_TRUE(u.open[u.ring_begin[u.first_umbrella[p]] + 5] == 0);
      EXPECT_FALSE(u.flags[p] & kBoundary);
    }
  }
  // Corners of the lattice are on the hull of their neighbourhoods: partial umbrellas.
  EXPECT_TRUE(u.flags[0] & kBoundary);
  EXPECT_TRUE(u.flags[m * m - 1] & kBoundary);
}

TEST(NaiveUmbrellas, FacesAreEmptyCircleTrianglesAndFansAreConsistent) {
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> unit(0, 1);
  Points points;
  for (int i = 0; i < 1500; ++i) points.emplace_back(unit(rng), unit(rng), 0);
  const KnnGraph knn = Knn(points);
  const Umbrellas u = BuildNaiveUmbrellas(points, knn, 16, 2);
  std::size_t complete = 0;
  for (PointId p = 0; p < points.size(); ++p) {
    ASSERT_EQ(u.umbrella_count[p], 1);
    const Eigen::Vector3d n = u.normals[p].cast<double>();
    EXPECT_NEAR(std::abs(n.z()), 1.0, 1e-9);
    double turn = 0;
    bool open = false;
    ForEachFace(u, u.first_umbrella[p], [&](PointId o, PointId a, PointId b) {
      // Counter-clockwise about the normal, and Delaunay among the k neighbours: the
      // circumcircle of (o, a, b) holds none of them.
      const Eigen::Vector3d x = points[a] - points[o], y = points[b] - points[o];
      EXPECT_GT(x.cross(y).dot(n), 0) << p;
      turn += std::atan2(x.cross(y).norm(), x.dot(y));
      const Eigen::Vector2d A = points[o].head<2>(), B = points[a].head<2>(),
                            C = points[b].head<2>();
      const double d =
          2 * (A.x() * (B.y() - C.y()) + B.x() * (C.y() - A.y()) + C.x() * (A.y() - B.y()));
      const Eigen::Vector2d centre(
          (A.squaredNorm() * (B.y() - C.y()) + B.squaredNorm() * (C.y() - A.y()) +
           C.squaredNorm() * (A.y() - B.y())) /
              d,
          (A.squaredNorm() * (C.x() - B.x()) + B.squaredNorm() * (A.x() - C.x()) +
           C.squaredNorm() * (B.x() - A.x())) /
              d);
      const double r = (A - centre).norm();
      for (int i = 0; i < knn.k; ++i) {
        const PointId q = knn.Row(o)[i];
        if (q == a || q == b) continue;
        EXPECT_GE((points[q].head<2>() - centre).norm(), r * (1 - 1e-9)) << p;
      }
    });
    for (std::uint32_t s = u.ring_begin[u.first_umbrella[p]];
         s < u.ring_begin[u.first_umbrella[p] + 1]; ++s) {
      open = open || u.open[s];
    }
    if (!open) {
      EXPECT_NEAR(turn, 2 * kPi, 1e-9) << p;  // a complete fan turns once around p
      ++complete;
    } else {
      EXPECT_LT(turn, kPi + 1e-9);
      EXPECT_TRUE(u.open[u.ring_begin[u.first_umbrella[p] + 1] - 1]);  // the last slot is open
    }
  }
  // Points well inside the square have complete umbrellas; those on the hull do not.
  for (PointId p = 0; p < points.size(); ++p) {
    const double margin =
        std::min({points[p].x(), points[p].y(), 1 - points[p].x(), 1 - points[p].y()});
    if (margin > 0.1) {
      EXPECT_FALSE(u.flags[p] & kBoundary) << p;
    }
  }
  EXPECT_GT(complete, 1200u);
}

TEST(NaiveUmbrellas, ClosedSphereHasCompleteUmbrellasAndIsThreadIndependent) {
  std::mt19937_64 rng(4);
  std::normal_distribution<double> g;
  Points points;
  for (int i = 0; i < 3000; ++i)
    points.push_back(Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
  const KnnGraph knn = Knn(points);
  const Umbrellas one = BuildNaiveUmbrellas(points, knn, 16, 1);
  const Umbrellas two = BuildNaiveUmbrellas(points, knn, 16, 2);
  EXPECT_EQ(one.ring, two.ring);
  EXPECT_EQ(one.open, two.open);
  std::size_t boundary = 0;
  for (PointId p = 0; p < points.size(); ++p) {
    boundary += (one.flags[p] & kBoundary) != 0;
    // The PCA normal of a unit-sphere point is its position (up to sign and sampling).
    EXPECT_GT(std::abs(one.normals[p].cast<double>().dot(points[p])), 0.95);
  }
  EXPECT_EQ(boundary, 0u);
}

TEST(NaiveUmbrellas, SkipsDuplicatesAndRejectsBadArguments) {
  Points points{{0, 0, 0}, {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {-1, 0.5, 0}};
  const KnnGraph knn = Knn(points, 5);
  const Umbrellas u = BuildNaiveUmbrellas(points, knn, 5, 1);
  for (PointId p = 0; p < points.size(); ++p) {
    if (u.umbrella_count[p] == 0) continue;
    for (PointId q : Ring(u, p)) EXPECT_GT((points[q] - points[p]).norm(), 0) << p;
  }
  EXPECT_THROW(BuildNaiveUmbrellas(points, knn, 6, 1), Error);
  Points more = points;
  more.emplace_back(5, 5, 5);
  EXPECT_THROW(BuildNaiveUmbrellas(more, knn, 5, 1), Error);
}

TEST(UmbrellasFromMesh, OneRingsFollowTheFaces) {
  // An octahedron: every vertex has a closed ring of 4.
  const Points points{{1, 0, 0}, {-1, 0, 0}, {0, 1, 0}, {0, -1, 0}, {0, 0, 1}, {0, 0, -1}};
  const std::vector<std::array<PointId, 3>> faces{{0, 2, 4}, {2, 1, 4}, {1, 3, 4}, {3, 0, 4},
                                                  {2, 0, 5}, {1, 2, 5}, {3, 1, 5}, {0, 3, 5}};
  const Umbrellas u = UmbrellasFromMesh(points, faces);
  for (PointId v = 0; v < 6; ++v) {
    ASSERT_EQ(u.umbrella_count[v], 1);
    EXPECT_EQ(u.RingSize(u.first_umbrella[v]), 4u);
    EXPECT_NEAR(std::abs(u.normals[v].cast<double>().dot(points[v])), 1.0, 1e-6);
    ForEachFace(u, u.first_umbrella[v], [&](PointId o, PointId a, PointId b) {
      EXPECT_GT((points[a] - points[o]).cross(points[b] - points[o]).dot(points[o]), 0);
    });
  }
  // Remove one face: its three vertices get open rings with the last slot open.
  std::vector<std::array<PointId, 3>> open_faces(faces.begin() + 1, faces.end());
  const Umbrellas o = UmbrellasFromMesh(points, open_faces);
  for (PointId v : {0u, 2u, 4u}) {
    EXPECT_TRUE(o.flags[v] & kBoundary);
    EXPECT_EQ(o.RingSize(o.first_umbrella[v]), 4u);
    EXPECT_TRUE(o.open[o.ring_begin[o.first_umbrella[v] + 1] - 1]);
  }
  EXPECT_FALSE(o.flags[1] & kBoundary);
}

TEST(UmbrellasFromMesh, RejectsBadMeshes) {
  const Points points{{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  EXPECT_THROW(UmbrellasFromMesh(points, {{0, 1, 9}}), Error);
  EXPECT_THROW(UmbrellasFromMesh(points, {{0, 1, 1}}), Error);
  // Two faces with the same orientation of a shared edge: inconsistent.
  try {
    UmbrellasFromMesh(points, {{0, 1, 2}, {0, 1, 3}});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("vertex"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ptsil
