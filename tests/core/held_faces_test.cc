#include "ptsil/held_faces.h"

#include <cmath>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "ptsil/features.h"

namespace ptsil {
namespace {

// Appends an umbrella of `owner` with ring `ring`, open after its last vertex when `partial`.
void AddUmbrella(Umbrellas* u, PointId owner, const std::vector<PointId>& ring, bool partial) {
  u->first_umbrella[owner] = static_cast<std::uint32_t>(u->owner.size());
  u->umbrella_count[owner] = 1;
  u->owner.push_back(owner);
  for (std::size_t j = 0; j < ring.size(); ++j) {
    u->ring.push_back(ring[j]);
    u->open.push_back(partial && j + 1 == ring.size());
  }
  u->ring_begin.push_back(static_cast<std::uint32_t>(u->ring.size()));
}

// Point 0 at the origin with a complete flat hexagon ring 1..6 on z = 0 (counter-clockwise about
// +z), and above the ring's first sectors samples whose partial umbrellas hold 0 in faces that
// rise from its plane: 7 holds (7, 0, 1) and (7, 9, 0), 8 holds (8, 0, 2). `lift` scales the
// heights of 7, 8 and 9; without `with_8`, 8 has no umbrella; with `partial`, 0's ring is open
// from 6 to 1.
struct Bend {
  Points points;
  Umbrellas umbrellas;
};
Bend MakeBend(double lift, bool with_8 = true, bool partial = false) {
  Bend b;
  b.points.push_back(Eigen::Vector3d::Zero());
  for (int k = 0; k < 6; ++k)
    b.points.emplace_back(std::cos(k * kPi / 3), std::sin(k * kPi / 3), 0.0);
  const Eigen::Vector3d s(0.6, 0.5, 0.45 * lift);
  b.points.push_back(s);                                                         // 7
  b.points.push_back(Eigen::AngleAxisd(kPi / 3, Eigen::Vector3d::UnitZ()) * s);  // 8
  b.points.emplace_back(0.0, 0.9, 0.6 * lift);                                   // 9
  Umbrellas& u = b.umbrellas;
  u.first_umbrella.assign(b.points.size(), 0);
  u.umbrella_count.assign(b.points.size(), 0);
  u.flags.assign(b.points.size(), 0);
  u.ring_begin.push_back(0);
  AddUmbrella(&u, 0, {1, 2, 3, 4, 5, 6}, partial);  // partial: open from 6 to 1
  AddUmbrella(&u, 7, {9, 0, 1}, true);              // faces (7, 9, 0), (7, 0, 1)
  if (with_8) AddUmbrella(&u, 8, {0, 2, 3}, true);  // faces (8, 0, 2), (8, 2, 3)
  return b;
}

TEST(HeldFans, APointWhoseRingStaysFlatAtABendTakesTheFacesItsNeighboursHoldItIn) {
  const Bend b = MakeBend(1.0);
  // The faces at 0: (0, 1, 7) and (0, 7, 9) stand 42° and 35° on 0's plane, (0, 2, 8) 42°; the
  // links 0–7 and 0–8 make 0 a sharp point.
  ASSERT_GE(FeatureWeights(b.points, b.umbrellas)[0], 1.0 / 3);
  const std::vector<HeldFan> fans = FindHeldFans(b.points, b.umbrellas, kPi / 6, 1);
  ASSERT_EQ(fans.size(), 2u);
  EXPECT_EQ(fans[0].point, 0u);
  EXPECT_EQ(fans[0].ring, (std::vector<PointId>{1, 7, 9}));  // two faces chained through 0–7
  EXPECT_FALSE(fans[0].closed);
  EXPECT_EQ(fans[1].point, 0u);
  EXPECT_EQ(fans[1].ring, (std::vector<PointId>{2, 8}));
  EXPECT_FALSE(fans[1].closed);
  // Oriented like 0's own faces: every fan face's normal points up.
  for (const HeldFan& f : fans) {
    for (std::size_t j = 0; j + 1 < f.ring.size(); ++j) {
      EXPECT_GT(b.points[f.ring[j]].cross(b.points[f.ring[j + 1]]).z(), 0) << j;
    }
  }
}

TEST(HeldFans, NoneWhereTheFacesStandBeyondTwoOmegaOrWithinOmega) {
  // Raised: the faces stand 64–70° on 0's plane (two sheets or a knife edge, not a bend).
  const Bend high = MakeBend(3.0);
  EXPECT_GE(FeatureWeights(high.points, high.umbrellas)[0], 1.0 / 3);
  EXPECT_TRUE(FindHeldFans(high.points, high.umbrellas, kPi / 6, 1).empty());
  // Lowered: 19–24°, within ω of the plane: 0's ring follows such a surface itself.
  const Bend low = MakeBend(0.5);
  EXPECT_LT(FeatureWeights(low.points, low.umbrellas)[0], 1.0 / 3);
  EXPECT_TRUE(FindHeldFans(low.points, low.umbrellas, kPi / 6, 1).empty());
}

TEST(HeldFans, NoneAtAPointThatNoSecondNeighbourConfirmsSharp) {
  // Only 7 holds 0: one link, so 0's feature weight (the second largest edge angle) stays 0.
  const Bend b = MakeBend(1.0, false);
  ASSERT_LT(FeatureWeights(b.points, b.umbrellas)[0], 1.0 / 3);
  EXPECT_TRUE(FindHeldFans(b.points, b.umbrellas, kPi / 6, 1).empty());
}

TEST(HeldFans, APartialRingTakesThemUnlessItsPointIsABoundaryPoint) {
  // The same bend with 0's ring open from 6 to 1: an open slot of a point not flagged as boundary
  // is no boundary, and the faces above its sectors are held as before.
  Bend b = MakeBend(1.0, true, true);
  ASSERT_GE(FeatureWeights(b.points, b.umbrellas)[0], 1.0 / 3);
  const std::vector<HeldFan> fans = FindHeldFans(b.points, b.umbrellas, kPi / 6, 1);
  ASSERT_EQ(fans.size(), 2u);
  EXPECT_EQ(fans[0].ring, (std::vector<PointId>{1, 7, 9}));
  EXPECT_EQ(fans[1].ring, (std::vector<PointId>{2, 8}));
  // Flagged as boundary, 0 gets none: a fan's open ends would be boundary edges there.
  b.umbrellas.flags[0] = kBoundary;
  EXPECT_TRUE(FindHeldFans(b.points, b.umbrellas, kPi / 6, 1).empty());
}

}  // namespace
}  // namespace ptsil
