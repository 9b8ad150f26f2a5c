#include "ptsil/baselines.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Geometry>

#include "ptsil/error.h"
#include "ptsil/knn.h"

namespace ptsil {
namespace {

// Angle in radians between two unoriented directions.
double AxisAngle(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::min(1.0, std::abs(a.normalized().dot(b.normalized()))));
}

PcaResult Pca(const Points& points, int k, int threads = 0) {
  KnnOptions options;
  options.k = k;
  options.threads = threads;
  const KnnGraph knn = ComputeKnn(points, options);
  PcaOptions pca;
  pca.threads = threads;
  return ComputePca(points, knn, pca);
}

TEST(PcaTest, PlaneGivesItsNormalAndNoVariation) {
  const Eigen::Vector3d normal = Eigen::Vector3d(1, 2, 3).normalized();
  const Eigen::Vector3d u = normal.unitOrthogonal(), v = normal.cross(u);
  const Eigen::Vector3d origin(5, -2, 7);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> coord(-1, 1);
  Points points(5000);
  for (auto& p : points) p = origin + coord(rng) * u + coord(rng) * v;
  const PcaResult pca = Pca(points, 16);
  ASSERT_EQ(pca.normals.size(), points.size());
  ASSERT_EQ(pca.surface_variation.size(), points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    ASSERT_NEAR(pca.normals[i].norm(), 1.0, 1e-6);
    ASSERT_LT(AxisAngle(pca.normals[i].cast<double>(), normal), 1e-4) << "point " << i;
    ASSERT_LT(pca.surface_variation[i], 1e-6) << "point " << i;
    ASSERT_GE(pca.surface_variation[i], 0.0f);
  }
}

TEST(PcaTest, SphereGivesTheRadialDirection) {
  // Uniform samples of the unit sphere: the truth at p is p itself. A k-neighbourhood spans
  // about 2.3° of arc here, and its centroid-based plane tilts by a fraction of that.
  std::mt19937_64 rng(2);
  std::normal_distribution<double> g(0, 1);
  Points points(20000);
  for (auto& p : points) p = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  const PcaResult pca = Pca(points, 16);
  std::vector<double> errors(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    errors[i] = AxisAngle(pca.normals[i].cast<double>(), points[i]) * 180 / M_PI;
    // A sphere cap is curved, so the variation is small but not zero.
    ASSERT_LT(pca.surface_variation[i], 0.002) << "point " << i;
  }
  std::sort(errors.begin(), errors.end());
  EXPECT_LT(errors[errors.size() / 2], 0.5) << "median error in degrees";
  EXPECT_LT(errors.back(), 3.0) << "largest error in degrees";
}

// Grid samples (spacing h) of the three faces x = 0, y = 0, z = 0 of the cube [0, 0.4]^3 that
// meet at the origin, each grid point once.
Points CubeCorner(double h) {
  Points points;
  const int m = static_cast<int>(std::lround(0.4 / h));
  for (int x = 0; x <= m; ++x)
    for (int y = 0; y <= m; ++y)
      for (int z = 0; z <= m; ++z)
        if (x == 0 || y == 0 || z == 0) points.push_back(Eigen::Vector3d(x, y, z) * h);
  return points;
}

std::size_t Find(const Points& points, const Eigen::Vector3d& p) {
  for (std::size_t i = 0; i < points.size(); ++i)
    if ((points[i] - p).norm() < 1e-12) return i;
  ADD_FAILURE() << "no sample at " << p.transpose();
  return 0;
}

TEST(PcaTest, SurfaceVariationAtACubeCornerAndEdge) {
  // For a dense neighbourhood the k nearest neighbours fill a ball, whose intersection with the
  // surface is three quarter-disks at a corner and two half-disks at an edge. Their covariance
  // is analytic and scale-free (moments of quarter and half disks of radius 1):
  //   corner: var = 1/6 − (8/(9π))², cov = 1/(6π) − (8/(9π))²; eigenvalues var + 2cov (along
  //           (1,1,1)) and var − cov twice: λ0 / Σλ = 0.12548;
  //   edge:   along the edge 1/4; across, 1/8 − a²/4 ∓ a²/4 with a = 4/(3π): λ0 / Σλ = 0.08522,
  //           normal the bisector of the two faces;
  //   face:   0, normal the face normal.
  const double a = 4 / (3 * M_PI);
  const double var = 1.0 / 6 - std::pow(2 * a / 3, 2),
               cov = 1 / (6 * M_PI) - std::pow(2 * a / 3, 2);
  const double corner_truth = (var + 2 * cov) / (3 * var);
  const double edge_small = 0.125 - a * a / 2;
  const double edge_truth = edge_small / (edge_small + 0.125 + 0.25);
  ASSERT_NEAR(corner_truth, 0.12548, 1e-5);
  ASSERT_NEAR(edge_truth, 0.08522, 1e-5);

  // 300 grid neighbours approximate the disks to within about 0.003 in variation.
  const Points points = CubeCorner(0.01);
  const PcaResult pca = Pca(points, 300);
  const std::size_t corner = Find(points, {0, 0, 0});
  const std::size_t edge = Find(points, {0.2, 0, 0});
  const std::size_t face = Find(points, {0, 0.2, 0.2});

  EXPECT_NEAR(pca.surface_variation[corner], corner_truth, 0.006);
  EXPECT_NEAR(pca.surface_variation[edge], edge_truth, 0.006);
  EXPECT_LT(pca.surface_variation[face], 1e-6);
  EXPECT_LT(AxisAngle(pca.normals[corner].cast<double>(), {1, 1, 1}), 2 * M_PI / 180);
  EXPECT_LT(AxisAngle(pca.normals[edge].cast<double>(), {0, 1, 1}), 2 * M_PI / 180);
  EXPECT_LT(AxisAngle(pca.normals[face].cast<double>(), {1, 0, 0}), 1e-4);
}

TEST(PcaTest, CoincidentPointsGiveZeroNormalAndNoNaN) {
  const Points same(30, Eigen::Vector3d(1, 2, 3));
  const PcaResult pca = Pca(same, 16);
  for (std::size_t i = 0; i < same.size(); ++i) {
    EXPECT_EQ(pca.normals[i], Eigen::Vector3f::Zero());
    EXPECT_EQ(pca.surface_variation[i], 0.0f);
  }

  // Points on a line: the normal is some unit direction across the line; no plane is favoured.
  Points line(40);
  const Eigen::Vector3d dir = Eigen::Vector3d(1, -1, 2).normalized();
  for (std::size_t i = 0; i < line.size(); ++i) line[i] = Eigen::Vector3d(3, 0, 1) + 0.1 * i * dir;
  const PcaResult on_line = Pca(line, 8);
  for (std::size_t i = 0; i < line.size(); ++i) {
    ASSERT_TRUE(on_line.normals[i].allFinite());
    EXPECT_NEAR(on_line.normals[i].norm(), 1.0, 1e-6);
    EXPECT_NEAR(on_line.normals[i].cast<double>().dot(dir), 0.0, 1e-6);
    EXPECT_LT(on_line.surface_variation[i], 1e-6);
  }

  // Half of a cloud duplicated: still finite everywhere.
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> c(-1, 1);
  Points mixed(400);
  for (auto& p : mixed) p = {c(rng), c(rng), 0.1 * c(rng)};
  for (std::size_t i = 0; i < 200; ++i) mixed.push_back(mixed[i]);
  const PcaResult m = Pca(mixed, 16);
  for (std::size_t i = 0; i < mixed.size(); ++i) {
    ASSERT_TRUE(m.normals[i].allFinite());
    ASSERT_TRUE(std::isfinite(m.surface_variation[i]));
    ASSERT_LE(m.surface_variation[i], 1.0f / 3 + 1e-6f);
  }

  // No neighbours at all (a single point): zero normal.
  const PcaResult single = Pca({Eigen::Vector3d(1, 1, 1)}, 16);
  ASSERT_EQ(single.normals.size(), 1u);
  EXPECT_EQ(single.normals[0], Eigen::Vector3f::Zero());
}

TEST(PcaTest, IdenticalForAnyThreadCount) {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> c(-1, 1);
  Points points(20000);
  for (auto& p : points) p = {c(rng), c(rng), c(rng)};
  const PcaResult one = Pca(points, 16, 1);
  for (int threads : {2, 3}) {
    const PcaResult many = Pca(points, 16, threads);
    EXPECT_EQ(one.normals, many.normals);
    EXPECT_EQ(one.surface_variation, many.surface_variation);
  }
}

TEST(PcaTest, UsesTheFirstKNeighboursOfALargerGraph) {
  std::mt19937_64 rng(6);
  std::uniform_real_distribution<double> c(-1, 1);
  Points points(2000);
  for (auto& p : points) p = {c(rng), c(rng), 0.2 * c(rng)};
  KnnOptions knn_options;
  knn_options.k = 8;
  const PcaResult small = ComputePca(points, ComputeKnn(points, knn_options));
  knn_options.k = 20;
  PcaOptions options;
  options.k = 8;
  const PcaResult prefix = ComputePca(points, ComputeKnn(points, knn_options), options);
  EXPECT_EQ(small.normals, prefix.normals);
  EXPECT_EQ(small.surface_variation, prefix.surface_variation);
}

TEST(PcaTest, RejectsAMismatchedGraphOrK) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> c(-1, 1);
  Points points(100);
  for (auto& p : points) p = {c(rng), c(rng), c(rng)};
  const KnnGraph knn = ComputeKnn(points);
  Points fewer(points.begin(), points.begin() + 50);
  try {
    ComputePca(fewer, knn);
    FAIL() << "mismatched graph accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("100 rows for 50 points"), std::string::npos) << e.what();
  }
  for (int k : {-1, 17}) {
    PcaOptions options;
    options.k = k;
    try {
      ComputePca(points, knn, options);
      FAIL() << "k=" << k << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("k must be in [0, 16]"), std::string::npos) << e.what();
    }
  }
  KnnGraph broken = knn;
  broken.neighbors[5 * 16 + 3] = 1000;
  try {
    ComputePca(points, broken);
    FAIL() << "out-of-range neighbour accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("point 5 has neighbour id 1000"), std::string::npos)
        << e.what();
  }
}

}  // namespace
}  // namespace ptsil
