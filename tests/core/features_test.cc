#include "ptsil/features.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <string>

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

// The roof's one-rings with every interior ridge point's ring split at its two ridge neighbours
// into two partial umbrellas, one per roof plane, as §4.4 builds them at a crease; the ridge point
// `lone` keeps only its fan on the x ≤ 0 side, and the x > 0 side's rings leave it out (open
// there), as §4.5 would have them.
void SplitRidge(const Points& points, const Umbrellas& mesh, PointId lone, Umbrellas* out) {
  Umbrellas& u = *out;
  u = Umbrellas();
  u.ring_begin = {0};
  for (PointId p = 0; p < points.size(); ++p) {
    u.first_umbrella.push_back(static_cast<std::uint32_t>(u.owner.size()));
    const std::uint32_t b = mesh.ring_begin[mesh.first_umbrella[p]];
    const std::uint32_t m = mesh.ring_begin[mesh.first_umbrella[p] + 1] - b;
    std::vector<std::uint32_t> ridge;  // ring positions of p's ridge neighbours
    for (std::uint32_t j = 0; j < m; ++j)
      if (points[mesh.ring[b + j]].x() == 0) ridge.push_back(j);
    const bool split =
        points[p].x() == 0 && ridge.size() == 2 && mesh.IsComplete(mesh.first_umbrella[p]);
    auto add = [&](std::uint32_t from, std::uint32_t to, bool partial) {
      for (std::uint32_t j = from;; j = (j + 1) % m) {
        u.ring.push_back(mesh.ring[b + j]);
        u.open.push_back(partial && j == to);
        if (j == to || (!partial && (j + 1) % m == from)) break;
      }
      u.owner.push_back(p);
      u.ring_begin.push_back(static_cast<std::uint32_t>(u.ring.size()));
    };
    std::uint32_t at_lone = 0;
    while (at_lone < m && mesh.ring[b + at_lone] != lone) ++at_lone;
    if (points[p].x() > 0 && at_lone < m) {
      ASSERT_TRUE(mesh.IsComplete(mesh.first_umbrella[p]));
      // The ring from after `lone` around to before it, the slot over `lone` open.
      for (std::uint32_t s = 1; s < m; ++s) {
        u.ring.push_back(mesh.ring[b + (at_lone + s) % m]);
        u.open.push_back(s == m - 1);
      }
      u.owner.push_back(p);
      u.ring_begin.push_back(static_cast<std::uint32_t>(u.ring.size()));
    } else if (!split) {
      add(0, m - 1, mesh.open[b + m - 1] != 0);
    } else {
      for (int side = 0; side < 2; ++side) {
        const std::uint32_t from = ridge[side], to = ridge[1 - side];
        const bool left = points[mesh.ring[b + (from + 1) % m]].x() < 0;
        if (p != lone || left) add(from, to, true);
      }
    }
    u.umbrella_count.push_back(static_cast<std::uint8_t>(u.owner.size() - u.first_umbrella[p]));
  }
  u.flags.assign(points.size(), 0);
  u.normals.assign(points.size(), Eigen::Vector3f::UnitZ());
}

TEST(FeatureWeights, ACreasePointWithOneFlatFanHasTheCreaseOfItsNeighbours) {
  // On a crease, §4.4 gives each point two partial umbrellas; one that got only the fan on one
  // side is flat in itself, but its crease neighbours' umbrellas end at it on both planes.
  for (double phi_deg : {20.0, 45.0}) {
    Points points;
    std::vector<std::array<PointId, 3>> faces;
    Roof(phi_deg * kPi / 180, &points, &faces);
    const PointId lone = 5 * 11 + 5;  // (0, 5, 0), the ridge's middle
    ASSERT_EQ(points[lone], Eigen::Vector3d(0, 5, 0));
    Umbrellas u;
    SplitRidge(points, UmbrellasFromMesh(points, faces), lone, &u);
    ASSERT_EQ(u.umbrella_count[lone], 1);
    ASSERT_EQ(u.umbrella_count[lone + 11], 2);
    const std::vector<float> w = FeatureWeights(points, u, 1);
    const double fold = std::min(2 * phi_deg, 180 - 2 * phi_deg);
    EXPECT_NEAR(w[lone], fold / 90, 1e-5);
    for (PointId p : {lone - 11, lone + 11}) EXPECT_NEAR(w[p], fold / 90, 1e-5) << p;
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

TEST(FeatureWeights, OfSomePointsEqualsTheWholeCloudsWeights) {
  for (const char* shape : {"cube", "torus"}) {
    SyntheticOptions o;
    o.n = 3000;
    o.sampling = Sampling::kUniform;
    o.seed = 3;
    const SyntheticCloud c = MakeShape(shape, o);
    const Umbrellas u = Build(c.points);
    const std::vector<float> all = FeatureWeights(c.points, u, 2);
    std::vector<PointId> ids;
    for (PointId p = 5; p < c.points.size(); p += 7) ids.push_back(p);
    ids.push_back(0);  // any order
    const std::vector<float> some = FeatureWeightsOf(c.points, u, ids, 2);
    ASSERT_EQ(some.size(), ids.size());
    std::size_t sharp = 0;
    for (std::size_t i = 0; i < ids.size(); ++i) {
      EXPECT_EQ(some[i], all[ids[i]]) << shape << " point " << ids[i];
      sharp += some[i] > 0.3f;
    }
    if (std::string(shape) == "cube") {
      EXPECT_GT(sharp, 0u);
    }
    EXPECT_TRUE(FeatureWeightsOf(c.points, u, {}, 2).empty());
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
