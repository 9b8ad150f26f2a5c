#include "ptsil/threshold.h"

#include <Eigen/Geometry>
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "ptsil/baselines.h"
#include "ptsil/error.h"
#include "ptsil/umbrella.h"

namespace ptsil {
namespace {

TEST(Threshold, DecidesByTheGrazingAngle) {
  // Eyes placed at a known angle α above the tangent plane: on the silhouette iff sin α < t.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> unit(-1, 1);
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3d p(unit(rng), unit(rng), unit(rng));
    const Eigen::Vector3d n = Eigen::Vector3d(unit(rng), unit(rng), unit(rng)).normalized();
    const Eigen::Vector3d tangent =
        n.cross(Eigen::Vector3d(unit(rng), unit(rng), unit(rng))).normalized();
    const double alpha = 0.5 * kPi * (unit(rng) + 1) / 2;  // [0, π/4]
    const double t = 0.3;
    if (std::abs(std::sin(alpha) - t) < 1e-3) continue;
    const double dist = 0.1 + 10 * (unit(rng) + 1);
    const double side = i % 2 ? 1 : -1;  // unoriented: both sides of the plane
    const Eigen::Vector3d eye = p + dist * (std::cos(alpha) * tangent + side * std::sin(alpha) * n);
    EXPECT_EQ(IsThresholdSilhouette(p, n.cast<float>(), eye, t), std::sin(alpha) < t);
  }
}

TEST(Threshold, ZeroNormalsAndEyeAtThePointAreNeverSilhouettes) {
  EXPECT_FALSE(IsThresholdSilhouette({0, 0, 0}, Eigen::Vector3f::Zero(), {1, 0, 0}, 1.0));
  EXPECT_FALSE(IsThresholdSilhouette({1, 2, 3}, Eigen::Vector3f(0, 0, 1), {1, 2, 3}, 1.0));
  EXPECT_FALSE(IsThresholdSilhouette({0, 0, 0}, Eigen::Vector3f(0, 0, 1), {1, 0, 0}, 0.0));
}

TEST(Threshold, SphereSilhouetteIsTheBandAroundTheTangentCircle) {
  // Unit sphere, exact normals, eye at distance D: the silhouette points are those whose angle
  // from the eye direction is within the band around acos(1/D) that the threshold allows.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> g;
  Points points;
  std::vector<Eigen::Vector3f> normals;
  for (int i = 0; i < 20000; ++i) {
    points.push_back(Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
    normals.push_back(points.back().cast<float>());
  }
  const Eigen::Vector3d eye(0, 0, 4);
  const double t = 0.1;
  const std::vector<PointId> s = ThresholdSilhouette(points, normals, eye, t, 2);
  EXPECT_EQ(s, ThresholdSilhouette(points, normals, eye, t, 1));
  const double theta0 = std::acos(1.0 / 4);  // polar angle of the true silhouette circle
  for (PointId p : s) {
    const double theta = std::acos(points[p].z());
    EXPECT_LT(std::abs(theta - theta0), 0.2) << p;
  }
  EXPECT_GT(s.size(), 200u);
}

TEST(Threshold, WorksWithPcaNormals) {
  Points points;
  for (int i = 0; i < 30; ++i) {
    for (int j = 0; j < 30; ++j) points.emplace_back(i * 0.1, j * 0.1, 0.0);
  }
  KnnOptions k;
  k.threads = 1;
  const PcaResult pca = ComputePca(points, ComputeKnn(points, k));
  // A grazing eye (almost in the plane) sees every point on the silhouette; one above sees none.
  EXPECT_EQ(ThresholdSilhouette(points, pca.normals, {100, 50, 0.5}, 0.05).size(), points.size());
  EXPECT_TRUE(ThresholdSilhouette(points, pca.normals, {1, 1, 10}, 0.05).empty());
}

TEST(Threshold, RejectsBadArguments) {
  const Points points{{0, 0, 0}};
  const std::vector<Eigen::Vector3f> normals{{0, 0, 1}};
  EXPECT_THROW(ThresholdSilhouette(points, {}, {1, 0, 0}, 0.1), Error);
  EXPECT_THROW(ThresholdSilhouette(points, normals, {1, 0, 0}, 1.5), Error);
  EXPECT_THROW(ThresholdSilhouette(points, normals, {1, 0, 0}, std::nan("")), Error);
  EXPECT_THROW(ThresholdSilhouette(points, normals, {INFINITY, 0, 0}, 0.1), Error);
}

}  // namespace
}  // namespace ptsil
