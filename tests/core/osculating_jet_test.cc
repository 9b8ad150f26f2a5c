// JetNormals on triangle meshes whose surfaces are known: umbrellas read off the mesh
// (UmbrellasFromMesh), ring normals their area-weighted face normals, the truth analytic.

#include "ptsil/osculating_jet.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/synthetic.h"
#include "ptsil/umbrella.h"

namespace ptsil {
namespace {

constexpr int kThreads = 2;

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double c = std::abs(a.normalized().dot(b.normalized()));
  return std::acos(std::min(1.0, c)) * 180 / kPi;
}

std::vector<Eigen::Vector3f> Jet(const Points& points, const Umbrellas& u,
                                 const std::vector<Eigen::Vector3f>& ring_normals,
                                 int threads = kThreads) {
  std::vector<Eigen::Vector3f> out;
  JetNormals(points, u, ring_normals, kPi / 6, threads, &out);
  return out;
}

double Median(std::vector<double> v) {
  std::nth_element(v.begin(), v.begin() + v.size() / 2, v.end());
  return v[v.size() / 2];
}

// A (2m+1)² grid over [−1, 1]², vertices jittered in the plane by up to a quarter of the step and
// lifted by z(x, y) plus Gaussian noise of `noise` × step along z; each cell split into two
// triangles along alternating diagonals. Vertex id = row * (2m+1) + column.
template <typename Z>
void GridMesh(int m, Z z, double noise, std::uint32_t seed, Points* points,
              std::vector<std::array<PointId, 3>>* triangles) {
  const int side = 2 * m + 1;
  const double h = 1.0 / m;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> jitter(-h / 4, h / 4);
  std::normal_distribution<double> gauss(0, noise * h);
  points->clear();
  triangles->clear();
  for (int r = 0; r < side; ++r) {
    for (int c = 0; c < side; ++c) {
      const double x = -1 + c * h + jitter(rng), y = -1 + r * h + jitter(rng);
      points->emplace_back(x, y, z(x, y) + (noise > 0 ? gauss(rng) : 0));
    }
  }
  for (int r = 0; r + 1 < side; ++r) {
    for (int c = 0; c + 1 < side; ++c) {
      const PointId a = r * side + c, b = a + 1, d = a + side, e = d + 1;
      if ((r + c) % 2 == 0) {
        triangles->push_back({a, b, e});
        triangles->push_back({a, e, d});
      } else {
        triangles->push_back({a, b, d});
        triangles->push_back({b, e, d});
      }
    }
  }
}

// The unit normal of the height field z(x, y) at (x, y), by its analytic gradient.
Eigen::Vector3d HeightNormal(double zx, double zy) {
  return Eigen::Vector3d(-zx, -zy, 1).normalized();
}

// Errors (°) of the ring normals and of the jet normals at vertices with |x|, |y| < 0.75 (two
// rings from the grid's rim), against `truth`.
template <typename Truth>
void InteriorErrors(const Points& points, const std::vector<Eigen::Vector3f>& ring,
                    const std::vector<Eigen::Vector3f>& jet, Truth truth,
                    std::vector<double>* ring_errors, std::vector<double>* jet_errors) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    const Eigen::Vector3d& p = points[i];
    if (std::abs(p.x()) >= 0.75 || std::abs(p.y()) >= 0.75) continue;
    const Eigen::Vector3d t = truth(p);
    ring_errors->push_back(AngleDeg(ring[i].cast<double>(), t));
    jet_errors->push_back(AngleDeg(jet[i].cast<double>(), t));
  }
}

TEST(JetNormals, NearlyExactOnACurvedHeightFieldWhereRingNormalsAreNot) {
  // A saddle-like quadric with a cubic term: curved enough that face normals differ by degrees.
  auto z = [](double x, double y) {
    return 0.4 * x * x - 0.3 * x * y + 0.2 * y * y + 0.1 * x * x * x;
  };
  Points points;
  std::vector<std::array<PointId, 3>> triangles;
  GridMesh(20, z, 0, 1, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  const std::vector<Eigen::Vector3f> jet = Jet(points, u, u.normals);
  std::vector<double> ring_errors, jet_errors;
  InteriorErrors(
      points, u.normals, jet,
      [](const Eigen::Vector3d& p) {
        return HeightNormal(0.8 * p.x() - 0.3 * p.y() + 0.3 * p.x() * p.x(),
                            -0.3 * p.x() + 0.4 * p.y());
      },
      &ring_errors, &jet_errors);
  ASSERT_GT(jet_errors.size(), 500u);
  const double ring_median = Median(ring_errors), jet_median = Median(jet_errors);
  EXPECT_GT(ring_median, 0.05);
  EXPECT_LT(jet_median, 0.01);
  EXPECT_LT(*std::max_element(jet_errors.begin(), jet_errors.end()), 0.1);
  // Oriented like the ring normals.
  for (std::size_t i = 0; i < points.size(); ++i) EXPECT_GT(jet[i].dot(u.normals[i]), 0.0f) << i;
}

TEST(JetNormals, DampNoiseThatTiltsRingNormals) {
  Points points;
  std::vector<std::array<PointId, 3>> triangles;
  GridMesh(
      20, [](double, double) { return 0.0; }, 0.1, 2, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  const std::vector<Eigen::Vector3f> jet = Jet(points, u, u.normals);
  std::vector<double> ring_errors, jet_errors;
  InteriorErrors(
      points, u.normals, jet, [](const Eigen::Vector3d&) { return Eigen::Vector3d::UnitZ(); },
      &ring_errors, &jet_errors);
  ASSERT_GT(jet_errors.size(), 500u);
  EXPECT_LT(Median(jet_errors), 0.5 * Median(ring_errors));
}

TEST(JetNormals, StayOnTheirSideOfACrease) {
  // A roof: z = |x| (a 90° crease along x = 0), the middle column exactly on the crease, so every
  // face lies in one plane. The crease vertices' ring normals lie beyond ω from both sides:
  // no jet reaches across them, and each side, a plane, is fitted exactly. Without that test the
  // two-ring of a vertex next to the crease would hold the other side's vertices.
  constexpr int kSide = 21;
  Points points;
  std::vector<std::array<PointId, 3>> triangles;
  GridMesh(
      10, [](double x, double) { return std::abs(x); }, 0, 3, &points, &triangles);
  for (std::size_t i = kSide / 2; i < points.size(); i += kSide) points[i] = {0, points[i].y(), 0};
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  const std::vector<Eigen::Vector3f> jet = Jet(points, u, u.normals);
  int checked = 0;
  for (std::size_t i = 0; i < points.size(); ++i) {
    const int column = static_cast<int>(i % kSide);
    const Eigen::Vector3d left = Eigen::Vector3d(1, 0, 1).normalized();
    const Eigen::Vector3d right = Eigen::Vector3d(-1, 0, 1).normalized();
    if (column == kSide / 2) {
      ASSERT_GT(AngleDeg(u.normals[i].cast<double>(), left), 30.0) << i;
      ASSERT_GT(AngleDeg(u.normals[i].cast<double>(), right), 30.0) << i;
      EXPECT_EQ(jet[i], u.normals[i]) << i;  // too few same-patch neighbours: kept
      continue;
    }
    EXPECT_LT(AngleDeg(jet[i].cast<double>(), column < kSide / 2 ? left : right), 1e-4) << i;
    ++checked;
  }
  EXPECT_EQ(checked, kSide * (kSide - 1));
}

TEST(JetNormals, PointsWithFewNeighboursKeepTheirRingNormal) {
  // A single fan of 6 triangles: no vertex has 9 neighbours within two rings.
  Points points = {{0, 0, 0}};
  std::vector<std::array<PointId, 3>> triangles;
  for (int i = 0; i < 6; ++i) {
    const double a = 2 * kPi * i / 6;
    points.emplace_back(std::cos(a), std::sin(a), 0.1 * std::cos(3 * a));
    triangles.push_back({0, static_cast<PointId>(1 + i), static_cast<PointId>(1 + (i + 1) % 6)});
  }
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  EXPECT_EQ(Jet(points, u, u.normals), u.normals);
}

TEST(JetNormals, PointsWithSeveralUmbrellasKeepTheirNormal) {
  // The umbrellas of §4 on a cube: edge and corner samples have two or three.
  SyntheticOptions o;
  o.n = 4000;
  const SyntheticCloud c = MakeCube(o);
  const KnnGraph knn = ComputeKnn(c.points, KnnOptions{});
  const Umbrellas u = BuildUmbrellas(c.points, knn, UmbrellaOptions{});
  // Any unit normals as input: those of points with several umbrellas come back unchanged.
  std::vector<Eigen::Vector3f> input(c.points.size(), Eigen::Vector3f(0.6f, 0, 0.8f));
  const std::vector<Eigen::Vector3f> out = Jet(c.points, u, input);
  int several = 0;
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    if (u.umbrella_count[i] < 2) continue;
    ++several;
    EXPECT_EQ(out[i], input[i]) << i;
  }
  EXPECT_GT(several, 200);
}

TEST(JetNormals, SameForAnyThreadCount) {
  Points points;
  std::vector<std::array<PointId, 3>> triangles;
  GridMesh(
      30, [](double x, double y) { return 0.3 * x * y; }, 0.05, 4, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  EXPECT_EQ(Jet(points, u, u.normals, 1), Jet(points, u, u.normals, 2));
}

}  // namespace
}  // namespace ptsil
