#include "ptsil/onering.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

namespace ptsil {
namespace {

std::vector<PointId> AllBut0(const Points& pts) {
  std::vector<PointId> ids;
  for (PointId i = 1; i < pts.size(); ++i) ids.push_back(i);
  return ids;
}

// Brute force: q is a Delaunay neighbour of p (point 0, in the plane z = 0, surrounded by the
// others) iff some triangle (p, q, r) has a circumcircle with no other point strictly inside.
std::set<PointId> DelaunayNeighbours(const Points& pts) {
  std::set<PointId> result;
  const int n = static_cast<int>(pts.size());
  for (int q = 1; q < n; ++q) {
    for (int r = 1; r < n && !result.count(q); ++r) {
      if (r == q) continue;
      const Eigen::Vector2d a = pts[0].head<2>(), b = pts[q].head<2>(), c = pts[r].head<2>();
      const double d =
          2 * (a.x() * (b.y() - c.y()) + b.x() * (c.y() - a.y()) + c.x() * (a.y() - b.y()));
      if (std::abs(d) < 1e-12) continue;
      const Eigen::Vector2d centre(
          (a.squaredNorm() * (b.y() - c.y()) + b.squaredNorm() * (c.y() - a.y()) +
           c.squaredNorm() * (a.y() - b.y())) /
              d,
          (a.squaredNorm() * (c.x() - b.x()) + b.squaredNorm() * (a.x() - c.x()) +
           c.squaredNorm() * (b.x() - a.x())) /
              d);
      const double radius = (a - centre).norm();
      bool empty = true;
      for (int s = 1; s < n && empty; ++s)
        if (s != q && s != r && (pts[s].head<2>() - centre).norm() < radius - 1e-12) empty = false;
      if (empty) result.insert(q);
    }
  }
  return result;
}

// p at the origin inside a jittered 5x5 grid in the plane z = 0: a well-spread neighbourhood.
Points JitteredGrid(std::mt19937& rng) {
  std::uniform_real_distribution<double> jitter(-0.35, 0.35);
  Points pts = {Eigen::Vector3d::Zero()};
  for (int i = -2; i <= 2; ++i)
    for (int j = -2; j <= 2; ++j)
      if (i != 0 || j != 0) pts.emplace_back(i + jitter(rng), j + jitter(rng), 0.0);
  return pts;
}

TEST(OneringTest, FlipsReachTheDelaunayOneRingOnAPlane) {
  std::mt19937 rng(11);
  UmbrellaOptions o;
  o.gamma = 1e6;  // no circumradius boundaries: this test is about the flips
  for (int trial = 0; trial < 100; ++trial) {
    const Points pts = JitteredGrid(rng);
    const std::vector<PointId> cands = AllBut0(pts);
    const Onering ring = BuildOnering(pts, 0, cands.data(), static_cast<int>(cands.size()),
                                      Eigen::Vector3d::UnitZ(), 1.0, o);
    ASSERT_TRUE(ring.IsComplete()) << trial;
    const std::set<PointId> got(ring.ids, ring.ids + ring.size);
    EXPECT_EQ(got, DelaunayNeighbours(pts)) << trial;
    // Counter-clockwise about +z.
    for (int j = 0; j < ring.size; ++j) {
      const Eigen::Vector3d a = pts[ring.ids[j]], b = pts[ring.ids[(j + 1) % ring.size]];
      EXPECT_GT(a.cross(b).z(), 0) << trial;
    }
  }
}

// The fills sort every candidate into one fan (SortedFan); FlipToDelaunay then flips it to the
// Delaunay one-ring, here on a plane against the brute force, and on a half plane it keeps the
// open slot and its two ends. On a curved patch (a paraboloid), sorted about a normal 27° off the
// surface's as a fill sorts about a partial ring's, the star's slivers between a near and a far
// neighbour face away from the surface in nearly every trial; the flipped fan's faces never do.
TEST(OneringTest, FlipToDelaunayTurnsASortedStarIntoTheDelaunayOneRing) {
  std::mt19937 rng(17);
  int sorted_with_reversed_face = 0;
  for (int trial = 0; trial < 100; ++trial) {
    const Points pts = JitteredGrid(rng);
    const std::vector<PointId> all = AllBut0(pts);
    const Onering star =
        SortedFan(pts, 0, all.data(), static_cast<int>(all.size()), Eigen::Vector3d::UnitZ());
    ASSERT_TRUE(star.IsComplete()) << trial;
    const Onering ring = FlipToDelaunay(pts, 0, star);
    ASSERT_TRUE(ring.IsComplete()) << trial;
    EXPECT_EQ(std::set<PointId>(ring.ids, ring.ids + ring.size), DelaunayNeighbours(pts)) << trial;

    // The half plane y >= 0: the fan stays open between its two ends.
    std::vector<PointId> upper;
    for (PointId q : all)
      if (pts[q].y() >= 0) upper.push_back(q);
    const Onering half_star =
        SortedFan(pts, 0, upper.data(), static_cast<int>(upper.size()), Eigen::Vector3d::UnitZ());
    ASSERT_FALSE(half_star.IsComplete()) << trial;
    const Onering half = FlipToDelaunay(pts, 0, half_star);
    ASSERT_FALSE(half.IsComplete()) << trial;
    EXPECT_EQ(half.ids[0], half_star.ids[0]) << trial;
    EXPECT_EQ(half.ids[half.size - 1], half_star.ids[half_star.size - 1]) << trial;
    EXPECT_EQ(half.open[half.size - 1], 1) << trial;

    // The same points lifted onto z = 0.4 (x² + y²).
    Points curved = pts;
    for (Eigen::Vector3d& x : curved) x.z() = 0.4 * x.head<2>().squaredNorm();
    const Onering curved_star = SortedFan(curved, 0, all.data(), static_cast<int>(all.size()),
                                          Eigen::Vector3d(0.5, 0, 1).normalized());
    const Onering curved_ring = FlipToDelaunay(curved, 0, curved_star);
    auto reversed_faces = [&](const Onering& r) {
      int reversed = 0;
      for (int j = 0; j < r.size; ++j) {
        if (r.open[j]) continue;
        const Eigen::Vector3d n = curved[r.ids[j]].cross(curved[r.ids[(j + 1) % r.size]]);
        reversed += n.z() < 0;
      }
      return reversed;
    };
    sorted_with_reversed_face += reversed_faces(curved_star) > 0;
    EXPECT_EQ(reversed_faces(curved_ring), 0) << trial;
  }
  EXPECT_GT(sorted_with_reversed_face, 50);  // the case the flips are for does occur
}

TEST(OneringTest, HalfPlaneGivesOnePartialFanEndingInItsOpenSlot) {
  Points pts = {Eigen::Vector3d::Zero()};
  for (int i = 0; i <= 8; ++i) {
    const double a = kPi * i / 8;
    pts.emplace_back(std::cos(a), std::sin(a), 0.0);
  }
  const std::vector<PointId> cands = AllBut0(pts);
  const Onering ring = BuildOnering(pts, 0, cands.data(), static_cast<int>(cands.size()),
                                    Eigen::Vector3d::UnitZ(), 0.5, UmbrellaOptions());
  ASSERT_FALSE(ring.empty());
  EXPECT_FALSE(ring.IsComplete());
  EXPECT_EQ(ring.size, 9);
  EXPECT_EQ(ring.NumFaces(), 8);
  EXPECT_EQ(ring.open[ring.size - 1], 1);
  EXPECT_EQ(ring.ids[0], 1u);  // angle 0
  EXPECT_EQ(ring.ids[8], 9u);  // angle π
  EXPECT_TRUE(ring.IsBoundaryVertex(0));
  EXPECT_TRUE(ring.IsBoundaryVertex(8));
  EXPECT_FALSE(ring.IsBoundaryVertex(4));
}

// A corner of a box sampled along its edges, seen on one face's plane: the nearest sample of each
// of the face's two edges, two far samples of the face between them, and the edges' farther
// samples on the same rays. The circle through p and the two edge samples holds no other sample,
// so the Delaunay fan is that one face. Stopping the flips at three vertices kept a far sample,
// and the γ test then opened both of its faces: the corner had no umbrella at all.
TEST(OneringTest, APartialFanFlipsDownToOneFace) {
  const Points pts = {Eigen::Vector3d::Zero(), {-0.04, 0, 0}, {-0.08, 0, 0},
                      {0, -0.04, 0},           {0, -0.08, 0}, {-0.045, -0.154, 0},
                      {-0.086, -0.154, 0},     {-0.12, 0, 0}, {0, -0.12, 0}};
  const std::vector<PointId> cands = AllBut0(pts);
  const double r_tg = Circumradius(pts[0], pts[1], pts[3]);
  const Onering ring = BuildOnering(pts, 0, cands.data(), static_cast<int>(cands.size()),
                                    Eigen::Vector3d::UnitZ(), r_tg, UmbrellaOptions());
  ASSERT_EQ(ring.size, 2);
  EXPECT_EQ(ring.NumFaces(), 1);
  EXPECT_EQ(std::set<PointId>(ring.ids, ring.ids + 2), (std::set<PointId>{1, 3}));
}

// The fills of §4.5 sort candidates without the φ test. Where p lies on the segment between two
// of them, as on a straight rim whose samples are exactly collinear (mesh vertices along a
// straight border), the slot between them is a half turn in any projection, which rounding
// closed either way: a zero-area face across the rim (4 of mushroom's 64 rim vertices were
// missed so). It is open, in the plane and on a tilted reference normal.
TEST(OneringTest, SortedFanKeepsAStraightRimOpen) {
  const Points pts = {Eigen::Vector3d::Zero(), {0.7, 0, 0},    {0.5, 0.6, 0},
                      {-0.1, 0.9, 0},          {-0.6, 0.4, 0}, {-1.3, 0, 0}};
  const std::vector<PointId> cands = AllBut0(pts);
  for (const Eigen::Vector3d& normal :
       {Eigen::Vector3d(Eigen::Vector3d::UnitZ()), Eigen::Vector3d(0.3, -0.2, 1).normalized(),
        Eigen::Vector3d(-0.1, 0.25, 1).normalized()}) {
    const Onering ring = SortedFan(pts, 0, cands.data(), static_cast<int>(cands.size()), normal);
    ASSERT_EQ(ring.size, 5) << normal.transpose();
    EXPECT_FALSE(ring.IsComplete()) << normal.transpose();
    EXPECT_EQ(ring.NumFaces(), 4) << normal.transpose();
    EXPECT_EQ(ring.ids[0], 1u);  // the rim's two samples end the fan
    EXPECT_EQ(ring.ids[4], 5u);
  }
}

TEST(OneringTest, LargeCircumradiusOpensAndEnlargesTheBoundary) {
  // A fan over a quarter disc of radius 1 plus one far sample: its triangles are huge compared
  // with r_tG, so the far sample is dropped (boundary enlargement, Figure 9d).
  Points pts = {Eigen::Vector3d::Zero()};
  for (int i = 0; i <= 6; ++i) {
    const double a = 0.5 * kPi * i / 6;
    pts.emplace_back(std::cos(a), std::sin(a), 0.0);
  }
  pts.emplace_back(-3.0, -3.0, 0.0);
  const std::vector<PointId> cands = AllBut0(pts);
  const Onering ring = BuildOnering(pts, 0, cands.data(), static_cast<int>(cands.size()),
                                    Eigen::Vector3d::UnitZ(), 0.5, UmbrellaOptions());
  EXPECT_FALSE(ring.IsComplete());
  EXPECT_LT(ring.Find(8), 0);
  EXPECT_EQ(ring.NumFaces(), 6);
}

TEST(OneringTest, LargeFacesHeldByBothOtherVerticesStay) {
  // Eight samples around p, the last two (7, 8) three times farther out: they are no Delaunay
  // neighbours of p and flip away, and the face (p, 6, 1) left over that sparse sector exceeds γ
  // times the ring's median circumradius, which opens the ring, unless both of its other
  // vertices hold p (their umbrellas have p; pass 1b passes them as `holders`).
  Points pts = {Eigen::Vector3d::Zero()};
  for (int i = 0; i < 8; ++i) {
    const double a = 2 * kPi * i / 8, r = i >= 6 ? 3.0 : 1.0;
    pts.emplace_back(r * std::cos(a), r * std::sin(a), 0.0);
  }
  const std::vector<PointId> cands = AllBut0(pts);
  const int count = static_cast<int>(cands.size());
  auto build = [&](const std::vector<PointId>& holders) {
    return BuildOnering(
        pts, 0, cands.data(), count, Eigen::Vector3d::UnitZ(), 0.3, UmbrellaOptions(), nullptr,
        nullptr, holders.empty() ? nullptr : holders.data(), static_cast<int>(holders.size()));
  };
  const std::set<PointId> delaunay = DelaunayNeighbours(pts);
  EXPECT_EQ(delaunay, (std::set<PointId>{1, 2, 3, 4, 5, 6}));
  const Onering open = build({});
  EXPECT_FALSE(open.IsComplete());
  EXPECT_EQ(open.NumFaces(), 5);
  const Onering held = build(cands);
  EXPECT_TRUE(held.IsComplete());
  EXPECT_EQ(std::set<PointId>(held.ids, held.ids + held.size), delaunay);
  // One of the face's vertices does not hold p: it opens.
  EXPECT_FALSE(build({2, 3, 4, 5, 6, 7, 8}).IsComplete());
  EXPECT_FALSE(build({1, 2, 3, 4, 5, 7, 8}).IsComplete());
}

TEST(OneringTest, RemovalSparesHeldFacesOfACoarseCurvedPatch) {
  // Eight samples around p, two adjacent ones (2, 3) raised by 0.8: the faces at them tilt beyond
  // ω from p's plane and triangle removal drops them, unless their vertices hold p and estimated
  // normals within 2ω of p's and of each other (a coarse curved patch, 40° here). Estimated 80°
  // off (a crease), they still go.
  Points pts = {Eigen::Vector3d::Zero()};
  for (int i = 0; i < 8; ++i) {
    const double a = 2 * kPi * i / 8;
    pts.emplace_back(std::cos(a), std::sin(a), i == 1 || i == 2 ? 0.8 : 0.0);
  }
  const std::vector<PointId> cands = AllBut0(pts);
  const int count = static_cast<int>(cands.size());
  auto build = [&](double tilt_deg, bool held, bool* removed) {
    std::vector<Eigen::Vector3f> estimates(pts.size(), Eigen::Vector3f::UnitZ());
    const double t = tilt_deg * kPi / 180, towards = 2 * kPi * 1.5 / 8;  // away from 2 and 3
    estimates[2] = estimates[3] = Eigen::Vector3f(-std::sin(t) * std::cos(towards),
                                                  -std::sin(t) * std::sin(towards), std::cos(t));
    return BuildOnering(pts, 0, cands.data(), count, Eigen::Vector3d::UnitZ(), 0.5,
                        UmbrellaOptions(), estimates.data(), removed, held ? cands.data() : nullptr,
                        held ? count : 0);
  };
  bool removed = false;
  Onering ring = build(40, false, &removed);
  EXPECT_TRUE(removed);
  EXPECT_LT(ring.Find(2), 0);
  EXPECT_LT(ring.Find(3), 0);
  ring = build(40, true, &removed);
  EXPECT_FALSE(removed);
  EXPECT_TRUE(ring.IsComplete());
  EXPECT_EQ(ring.size, 8);
  ring = build(80, true, &removed);
  EXPECT_TRUE(removed);
  EXPECT_LT(ring.Find(2), 0);
  EXPECT_LT(ring.Find(3), 0);
}

TEST(OneringTest, SharpEdgeKeepsOnlyTheGabrielSide) {
  // p on the edge between the plane z = 0 (y ≥ 0) and the plane y = 0 (z ≤ 0), a right angle.
  Points pts = {Eigen::Vector3d::Zero()};
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> u(0.2, 1.0), s(-1.0, 1.0);
  for (int i = 0; i < 10; ++i) pts.emplace_back(s(rng), u(rng), 0.0);   // face A
  for (int i = 0; i < 10; ++i) pts.emplace_back(s(rng), 0.0, -u(rng));  // face B
  pts.emplace_back(-0.5, 0.0, 0.0);                                     // on the edge
  pts.emplace_back(0.5, 0.0, 0.0);
  std::vector<PointId> nbrs = AllBut0(pts);
  PointId kept[kMaxRing];
  UmbrellaOptions o;
  const int count = FilterNeighbours(pts, 0, nbrs.data(), static_cast<int>(nbrs.size()),
                                     Eigen::Vector3d::UnitZ(), 0.3, o, kept);
  const Onering ring = BuildOnering(pts, 0, kept, count, Eigen::Vector3d::UnitZ(), 0.3, o);
  ASSERT_FALSE(ring.empty());
  EXPECT_FALSE(ring.IsComplete());
  for (int j = 0; j < ring.size; ++j) EXPECT_NEAR(pts[ring.ids[j]].z(), 0.0, 1e-12) << j;
}

TEST(OneringTest, FilterUsesOmegaAndTheMarginalBand) {
  // Neighbours at known elevations above the plane z = 0, at distance 1 (far) or 0.1 (near).
  UmbrellaOptions o;  // ω = 30°, γ = 2
  o.omega_t = 5 * kPi / 180;
  auto at = [](double deg, double len) {
    const double a = deg * kPi / 180;
    return Eigen::Vector3d(len * std::cos(a), 0, len * std::sin(a));
  };
  Points pts = {Eigen::Vector3d::Zero(),
                at(10, 1),
                at(27, 1),
                at(33, 1),
                at(40, 1),
                at(27, 0.1),
                at(33, 0.1),
                at(40, 0.1)};
  std::vector<PointId> nbrs = AllBut0(pts);
  PointId kept[kMaxRing];
  const double r_tg = 0.1;  // γ·r_tG = 0.2: only the near ones pass the marginal test
  const int count =
      FilterNeighbours(pts, 0, nbrs.data(), 7, Eigen::Vector3d::UnitZ(), r_tg, o, kept);
  EXPECT_EQ(std::vector<PointId>(kept, kept + count), (std::vector<PointId>{1, 5, 6}));
}

TEST(OneringTest, CircumradiusOfKnownTriangles) {
  EXPECT_NEAR(
      Circumradius(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(3, 0, 0), Eigen::Vector3d(0, 4, 0)),
      2.5, 1e-12);
  const double s = 2.0;  // equilateral: R = s / √3
  EXPECT_NEAR(Circumradius(Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(s, 0, 1),
                           Eigen::Vector3d(s / 2, s * std::sqrt(3.0) / 2, 1)),
              s / std::sqrt(3.0), 1e-12);
  EXPECT_TRUE(std::isinf(
      Circumradius(Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(2, 0, 0))));
}

}  // namespace
}  // namespace ptsil
