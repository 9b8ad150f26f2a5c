#include "ptsil/cloud.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "ptsil/error.h"

namespace ptsil {
namespace {

TEST(ValidatePointsTest, AcceptsFiniteClouds) {
  EXPECT_NO_THROW(ValidatePoints({}));
  EXPECT_NO_THROW(
      ValidatePoints({Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(-1e300, 1e300, 5e-324)}));
}

TEST(ValidatePointsTest, NamesTheFirstNonFinitePoint) {
  const double kNaN = std::numeric_limits<double>::quiet_NaN();
  const double kInf = std::numeric_limits<double>::infinity();
  for (double bad : {kNaN, kInf, -kInf}) {
    for (int axis = 0; axis < 3; ++axis) {
      Points points(10, Eigen::Vector3d(1, 2, 3));
      points[4][axis] = bad;
      points[8][0] = kNaN;  // a later bad point is not the one reported
      try {
        ValidatePoints(points);
        FAIL() << "accepted " << bad << " on axis " << axis;
      } catch (const Error& e) {
        EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
        const std::string message = e.what();
        EXPECT_NE(message.find("point 4 "), std::string::npos) << message;
        EXPECT_EQ(message.find("point 8"), std::string::npos) << message;
      }
    }
  }
}

TEST(ComputeBoundsTest, EmptyAndSinglePoint) {
  const Bounds empty = ComputeBounds({});
  EXPECT_EQ(empty.min, Eigen::Vector3d::Zero());
  EXPECT_EQ(empty.max, Eigen::Vector3d::Zero());
  EXPECT_EQ(empty.Diagonal(), 0.0);

  const Bounds one = ComputeBounds({Eigen::Vector3d(-4, 5, 6)});
  EXPECT_EQ(one.min, Eigen::Vector3d(-4, 5, 6));
  EXPECT_EQ(one.max, Eigen::Vector3d(-4, 5, 6));
  EXPECT_EQ(one.Center(), Eigen::Vector3d(-4, 5, 6));
  EXPECT_EQ(one.Diagonal(), 0.0);
}

TEST(ComputeBoundsTest, KnownBox) {
  // The corners of the box [-1, 3] x [2, 4] x [-6, -5] plus interior points.
  Points points;
  for (double x : {-1.0, 3.0})
    for (double y : {2.0, 4.0})
      for (double z : {-6.0, -5.0}) points.push_back({x, y, z});
  points.push_back({0, 3, -5.5});
  points.insert(points.begin(), Eigen::Vector3d(1, 3, -5.2));
  const Bounds b = ComputeBounds(points);
  EXPECT_EQ(b.min, Eigen::Vector3d(-1, 2, -6));
  EXPECT_EQ(b.max, Eigen::Vector3d(3, 4, -5));
  EXPECT_EQ(b.Center(), Eigen::Vector3d(1, 3, -5.5));
  EXPECT_DOUBLE_EQ(b.Diagonal(), std::sqrt(16.0 + 4.0 + 1.0));
}

TEST(ComputeBoundsTest, MatchesPerAxisMinMaxOnRandomClouds) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-100, 100);
  for (std::size_t n : {2u, 10u, 1000u}) {
    Points points(n);
    for (auto& p : points) p = {u(rng), u(rng), u(rng)};
    const Bounds b = ComputeBounds(points);
    for (int axis = 0; axis < 3; ++axis) {
      double lo = points[0][axis], hi = points[0][axis];
      for (const auto& p : points) {
        lo = std::min(lo, p[axis]);
        hi = std::max(hi, p[axis]);
      }
      EXPECT_EQ(b.min[axis], lo);
      EXPECT_EQ(b.max[axis], hi);
    }
    for (const auto& p : points) {
      EXPECT_TRUE((p.array() >= b.min.array()).all() && (p.array() <= b.max.array()).all());
    }
  }
}

}  // namespace
}  // namespace ptsil
