#include "ptsil/features.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>

#include <gtest/gtest.h>

#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/synthetic.h"

namespace ptsil {
namespace {

// Exact ROC AUC of `score` for positives against the others, ties ½ (Mann–Whitney).
double Auc(const std::vector<float>& score, const std::vector<bool>& positive) {
  double pos = 0, neg = 0, wins = 0;
  std::vector<float> neg_scores;
  for (std::size_t i = 0; i < score.size(); ++i) {
    if (!positive[i]) neg_scores.push_back(score[i]);
  }
  std::sort(neg_scores.begin(), neg_scores.end());
  neg = static_cast<double>(neg_scores.size());
  for (std::size_t i = 0; i < score.size(); ++i) {
    if (!positive[i]) continue;
    ++pos;
    const auto lo = std::lower_bound(neg_scores.begin(), neg_scores.end(), score[i]);
    const auto hi = std::upper_bound(neg_scores.begin(), neg_scores.end(), score[i]);
    wins += (lo - neg_scores.begin()) + 0.5 * (hi - lo);
  }
  return wins / (pos * neg);
}

Umbrellas Build(const Points& points, int threads = 2) {
  KnnOptions ko;
  ko.k = 16;
  ko.threads = threads;
  UmbrellaOptions uo;
  uo.threads = threads;
  return BuildUmbrellas(points, ComputeKnn(points, ko), uo);
}

// Samples on two or more of the cube's faces: its edges and corners.
std::vector<bool> OnEdges(const SyntheticCloud& c) {
  std::vector<bool> edge;
  for (std::uint32_t bits : c.patches) edge.push_back((bits & (bits - 1)) != 0);
  return edge;
}

// A grid folded along x = 0 into two planes at slope angle φ: z = tan φ · |x|. The two planes'
// normals differ by 2φ, so the unoriented dihedral angle is min(2φ, π − 2φ).
void Roof(double phi, Points* points, std::vector<std::array<PointId, 3>>* faces) {
  const int m = 11;  // x from −5 to 5
  for (int j = 0; j < m; ++j) {
    for (int i = 0; i < m; ++i) {
      const double x = i - 5;
      points->emplace_back(x, j, std::tan(phi) * std::abs(x));
    }
  }
  for (int j = 0; j + 1 < m; ++j) {
    for (int i = 0; i + 1 < m; ++i) {
      const PointId a = j * m + i, b = a + 1, c = a + m + 1, d = a + m;
      faces->push_back({a, b, c});
      faces->push_back({a, c, d});
    }
  }
}

TEST(FeatureWeights, RoofRidgeHasTheFoldAngleAndFlatPartsZero) {
  for (double phi_deg : {10.0, 30.0, 45.0, 60.0}) {
    Points points;
    std::vector<std::array<PointId, 3>> faces;
    Roof(phi_deg * kPi / 180, &points, &faces);
    const Umbrellas u = UmbrellasFromMesh(points, faces);
    const std::vector<float> w = FeatureWeights(points, u, 2);
    const double fold = std::min(2 * phi_deg, 180 - 2 * phi_deg);
    for (PointId p = 0; p < points.size(); ++p) {
      const double x = points[p].x();
      if (x == 0) {
        // Two ridge edges with the fold angle; where the ridge meets the grid's border one is
        // left, and the umbrella at its other end confirms it.
        EXPECT_NEAR(w[p], fold / 90, 1e-5) << p;
      } else if (std::abs(x) >= 2) {
        EXPECT_NEAR(w[p], 0.0, 1e-5) << p;  // all faces of its umbrella lie in one plane
      }
      EXPECT_GE(w[p], 0.0f);
      EXPECT_LE(w[p], 1.0f);
    }
  }
}

TEST(FeatureWeights, AcrossTheUmbrellasOfOnePoint) {
  // Point 0 has two partial umbrellas meeting at neighbours 1 and 3: one in z = 0, one in the
  // plane through the x axis tilted by β. Each umbrella is flat; the crease is between them.
  const double beta = 100 * kPi / 180;
  const Points points{
      {0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {-1, 0, 0}, {0, -std::cos(beta), std::sin(beta)}};
  Umbrellas u;
  u.first_umbrella = {0, 2, 2, 2, 2};
  u.umbrella_count = {2, 0, 0, 0, 0};
  u.flags.assign(5, 0);
  u.normals.assign(5, Eigen::Vector3f::Zero());
  u.ring_begin = {0, 3, 6};
  u.owner = {0, 0};
  u.ring = {1, 2, 3, 3, 4, 1};
  u.open = {0, 0, 1, 0, 0, 1};
  const std::vector<float> w = FeatureWeights(points, u, 1);
  EXPECT_NEAR(w[0], (kPi - beta) / (kPi / 2), 1e-6);
  for (PointId p = 1; p < 5; ++p) EXPECT_EQ(w[p], 0.0f);  // no umbrellas
  // With one umbrella only, the point is flat.
  u.umbrella_count[0] = 1;
  EXPECT_NEAR(FeatureWeights(points, u, 1)[0], 0.0, 1e-6);
}

TEST(FeatureWeights, SphereIsSmoothAndThreadIndependent) {
  Points points;
  std::vector<std::array<PointId, 3>> faces;
  const int nu = 40, nv = 20;  // a UV sphere without the poles' fans: a band
  for (int j = 0; j < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const double u = 2 * kPi * i / nu, v = kPi * (j + 1) / (nv + 1);
      points.emplace_back(std::sin(v) * std::cos(u), std::sin(v) * std::sin(u), std::cos(v));
    }
  }
  for (int j = 0; j + 1 < nv; ++j) {
    for (int i = 0; i < nu; ++i) {
      const PointId a = j * nu + i, b = j * nu + (i + 1) % nu, c = b + nu, d = a + nu;
      faces.push_back({a, c, b});
      faces.push_back({a, d, c});
    }
  }
  const Umbrellas u = UmbrellasFromMesh(points, faces);
  const std::vector<float> one = FeatureWeights(points, u, 1), two = FeatureWeights(points, u, 2);
  EXPECT_EQ(one, two);
  for (PointId p = 0; p < points.size(); ++p) EXPECT_LT(one[p], 0.2f) << p;  // 9° steps: ≤ ~0.15
}

TEST(FeatureWeights, FlatCloudIsZero) {
  SyntheticOptions o;
  o.n = 2000;
  const SyntheticCloud disk = MakeDisk(o);  // z = 0 exactly, with a boundary circle
  const std::vector<float> w = FeatureWeights(disk.points, Build(disk.points), 2);
  for (PointId p = 0; p < w.size(); ++p) EXPECT_EQ(w[p], 0.0f) << p;
}

TEST(FeatureWeights, SmoothSphereHasSmallWeights) {
  SyntheticOptions o;
  o.n = 4000;
  const SyntheticCloud sphere = MakeSphere(o);
  std::vector<float> w = FeatureWeights(sphere.points, Build(sphere.points), 2);
  std::sort(w.begin(), w.end());
  // Neighbouring normals differ by about the spacing (0.056 rad here): weights near 0.04.
  EXPECT_LT(w[w.size() / 2], 0.06f);
  EXPECT_LT(w[w.size() * 99 / 100], 0.1f);
}

TEST(FeatureWeights, CubeEdgesOutrankFaces) {
  for (Sampling sampling : {Sampling::kBlueNoise, Sampling::kAnisotropic}) {
    SyntheticOptions o;
    o.n = 4000;
    o.sampling = sampling;
    const SyntheticCloud cube = MakeCube(o);
    const std::vector<float> w = FeatureWeights(cube.points, Build(cube.points), 2);
    const std::vector<bool> edge = OnEdges(cube);
    const double auc = Auc(w, edge);
    if (sampling == Sampling::kBlueNoise) {
      EXPECT_EQ(auc, 1.0);
    } else {
      EXPECT_GE(auc, 0.97) << SamplingShortName(sampling);
    }
    for (PointId p = 0; p < w.size(); ++p) {
      EXPECT_GE(w[p], 0.0f);
      EXPECT_LE(w[p], 1.0f);
    }
  }
}

TEST(FeatureWeights, IdenticalForAnyThreadCount) {
  SyntheticOptions o;
  o.n = 6000;
  o.sampling = Sampling::kAnisotropic;
  const SyntheticCloud csg = MakeCsgSolid(o);
  const Umbrellas u = Build(csg.points);
  const std::vector<float> one = FeatureWeights(csg.points, u, 1);
  EXPECT_EQ(one, FeatureWeights(csg.points, u, 2));
  EXPECT_EQ(one, FeatureWeights(csg.points, u, 3));
}

}  // namespace
}  // namespace ptsil
