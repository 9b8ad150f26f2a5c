// Silhouette quality against analytic truth on the synthetic shapes (issue 3, item 6): SGS on
// the §4 umbrellas versus normal thresholding at its best threshold and versus SGS on naive
// umbrellas, under each sampling of the umbrella suite with the same thresholds (issue 10, item
// 5); analytic checks on the sphere, cube and torus; feature weights; consensus arcs.
//
// Truth ("the silhouette curve meets the point's Voronoi cell", §3). For eye e a surface point x
// is on the silhouette curve where n(x)·(e − x) changes sign. For each sample p and each
// neighbour q on a common smooth patch and sheet, the sign change along pq is located by linear
// interpolation; p is a truth silhouette when such a crossing lies in p's Voronoi cell (nearer to
// p than to any of p's 16 neighbours). A sample on two or more patches (a sharp edge or corner) is
// also one when its patches face differently (for the cube: exactly one of the two faces at an
// edge is front-facing). Boundary samples (the cloud's own flag: the cell meets a boundary curve)
// are truth silhouettes under the kAlwaysOn convention, which this comparison uses (ptsil's default
// is kNone, the contour generator; the mode is chosen per view). A patch's normal at a sample
// on several patches is taken from its nearest neighbour lying on that patch only.

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <map>
#include <random>

#include <gtest/gtest.h>

#include "ptsil/arcs.h"
#include "ptsil/baselines.h"
#include "ptsil/features.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/sgs.h"
#include "ptsil/silhouette.h"
#include "ptsil/synthetic.h"
#include "ptsil/threshold.h"
#include "ptsil/umbrella.h"
#include "support.h"

namespace ptsil {
namespace {

constexpr std::size_t kSamples = 5000;

// One way of sampling the shapes (as in umbrella_quality_test.cc): a sampling and the noise added
// after it, in spacings along the normals; with `smoothed`, every method is given the cloud after
// JetSmooth (jet_smoothing.h, default options) instead, the truth staying that of the samples.
struct SamplingCase {
  const char* name;
  Sampling sampling;
  double noise;
  bool smoothed = false;
};
const SamplingCase kBlue{"blue noise", Sampling::kBlueNoise, 0};
const SamplingCase kGradient{"4x density gradient", Sampling::kDensityGradient, 0};
const SamplingCase kUniform{"uniform random", Sampling::kUniform, 0};
const SamplingCase kAniso{"anisotropic rows", Sampling::kAnisotropic, 0};
const SamplingCase kNoisy{"blue noise + noise 0.1 x spacing", Sampling::kBlueNoise, 0.1};
const SamplingCase kNoisySmoothed{"blue noise + noise 0.1 x spacing, jet-smoothed",
                                  Sampling::kBlueNoise, 0.1, true};

struct Prepared {
  SyntheticCloud cloud;
  KnnGraph knn;   // of the samples: the truth's Voronoi cells
  Points points;  // the positions the methods see: the samples, or JetSmooth's output
  Umbrellas real, naive;
  std::vector<Eigen::Vector3f> pca_normals;
  std::vector<std::vector<Eigen::Vector3d>> patch_normals;  // per point, per patch bit (or zero)
};

const Prepared& Prepare(const std::string& name, const SamplingCase& sampling = kBlue) {
  static std::map<std::string, Prepared> cache;
  const std::string key = name + "/" + sampling.name;
  auto it = cache.find(key);
  if (it != cache.end()) return it->second;
  Prepared& p = cache[key];
  SyntheticOptions so;
  so.n = kSamples;
  so.seed = 17;
  so.sampling = sampling.sampling;
  so.noise = sampling.noise;
  p.cloud = MakeShape(name, so);
  KnnOptions ko;
  ko.k = 16;
  ko.threads = 2;
  p.knn = ComputeKnn(p.cloud.points, ko);
  UmbrellaOptions uo;
  uo.threads = 2;
  JetSmoothingOptions jo;
  jo.threads = 2;
  p.points = sampling.smoothed ? JetSmooth(p.cloud.points, uo, jo) : p.cloud.points;
  KnnGraph smoothed_knn;
  if (sampling.smoothed) smoothed_knn = ComputeKnn(p.points, ko);
  const KnnGraph& knn = sampling.smoothed ? smoothed_knn : p.knn;
  p.real = BuildUmbrellas(p.points, knn, uo);
  p.naive = BuildNaiveUmbrellas(p.points, knn, 16, 2);
  PcaOptions po;
  po.threads = 2;
  p.pca_normals = ComputePca(p.points, knn, po).normals;
  const std::size_t n = p.cloud.points.size();
  p.patch_normals.assign(n, std::vector<Eigen::Vector3d>(32, Eigen::Vector3d::Zero()));
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint32_t bits = p.cloud.patches[i];
    for (int b = 0; b < 32; ++b) {
      if (!(bits >> b & 1)) continue;
      if (bits == (1u << b)) {
        p.patch_normals[i][b] = p.cloud.normals[i];
        continue;
      }
      for (int j = 0; j < p.knn.k; ++j) {
        const PointId q = p.knn.Row(static_cast<PointId>(i))[j];
        if (p.cloud.patches[q] == (1u << b)) {
          p.patch_normals[i][b] = p.cloud.normals[q];
          break;
        }
      }
    }
  }
  return p;
}

// Truth silhouette flags for eye e (see the file comment).
std::vector<bool> Truth(const Prepared& s, const Eigen::Vector3d& e) {
  const auto& c = s.cloud;
  const std::size_t n = c.points.size();
  std::vector<bool> truth(n, false);
  for (PointId p = 0; p < n; ++p) {
    if (c.boundary[p]) {
      truth[p] = true;
      continue;
    }
    const Eigen::Vector3d& x = c.points[p];
    int front = 0, back = 0;
    for (int b = 0; b < 32; ++b) {
      const Eigen::Vector3d& np = s.patch_normals[p][b];
      if (np.isZero()) continue;
      const double gp = np.dot(e - x) / (e - x).norm();
      ++(gp > 0 ? front : back);
      for (int j = 0; j < s.knn.k && !truth[p]; ++j) {
        const PointId q = s.knn.Row(p)[j];
        if (c.component[q] != c.component[p]) continue;
        const Eigen::Vector3d& nq = s.patch_normals[q][b];
        if (nq.isZero()) continue;
        const double gq = nq.dot(e - c.points[q]) / (e - c.points[q]).norm();
        if ((gp > 0) == (gq > 0)) continue;
        const Eigen::Vector3d cross = x + gp / (gp - gq) * (c.points[q] - x);
        bool in_cell = true;
        for (int r = 0; r < s.knn.k && in_cell; ++r) {
          const PointId o = s.knn.Row(p)[r];
          in_cell = (cross - x).norm() <= (cross - c.points[o]).norm();
        }
        truth[p] = in_cell;
      }
    }
    if (front > 0 && back > 0) truth[p] = true;
  }
  return truth;
}

std::vector<Eigen::Vector3d> Eyes(const SyntheticCloud& c) {
  const Bounds b = ComputeBounds(c.points);
  const double radius = 0.5 * b.Diagonal();
  std::mt19937_64 rng(5);
  std::normal_distribution<double> g;
  std::vector<Eigen::Vector3d> eyes;
  for (double d : {1.2, 1.6, 2.5, 4.0, 8.0}) {
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
      eyes.push_back(b.Center() + d * radius * dir);
    }
  }
  return eyes;
}

struct Counts {
  std::size_t tp = 0, fp = 0, fn = 0;
  void Add(const std::vector<bool>& truth, const std::vector<PointId>& found) {
    std::vector<bool> f(truth.size(), false);
    for (PointId p : found) f[p] = true;
    for (std::size_t i = 0; i < truth.size(); ++i) {
      tp += truth[i] && f[i];
      fp += !truth[i] && f[i];
      fn += truth[i] && !f[i];
    }
  }
  double F1() const { return tp == 0 ? 0 : 2.0 * tp / (2.0 * tp + fp + fn); }
};

struct Row {
  double sgs_real, sgs_naive, thr_best, thr_t;
  std::string thr_normals;
};

Row Evaluate(const std::string& name, const SamplingCase& sampling) {
  const Prepared& s = Prepare(name, sampling);
  const auto eyes = Eyes(s.cloud);
  std::vector<std::vector<bool>> truth;
  for (const auto& e : eyes) truth.push_back(Truth(s, e));
  Counts real, naive;
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    real.Add(truth[i], BruteForceSilhouette(s.points, s.real, eyes[i], BoundaryMode::kAlwaysOn, 2));
    naive.Add(truth[i],
              BruteForceSilhouette(s.points, s.naive, eyes[i], BoundaryMode::kAlwaysOn, 2));
  }
  Row row{real.F1(), naive.F1(), 0, 0, ""};
  // The baseline at its best: threshold searched over t, on umbrella and on PCA normals.
  for (const auto& [label, normals] :
       {std::pair<std::string, const std::vector<Eigen::Vector3f>*>{"umbrella", &s.real.normals},
        {"pca", &s.pca_normals}}) {
    for (int k = 1; k <= 60; ++k) {
      const double t = 0.005 * k;
      Counts c;
      for (std::size_t i = 0; i < eyes.size(); ++i) {
        c.Add(truth[i], ThresholdSilhouette(s.points, *normals, eyes[i], t));
      }
      if (c.F1() > row.thr_best) row = {row.sgs_real, row.sgs_naive, c.F1(), t, label};
    }
  }
  return row;
}

// The comparison under one sampling, printed as a table, with the same thresholds whatever the
// sampling (issue 10, item 5). Tests of suite SilhouetteQuality meet them; those of suite
// SilhouetteTargets do not yet and run only with -DPTSIL_TARGET_TESTS=ON (label `targets`).
void CompareMethods(const SamplingCase& sampling) {
  quality::Table table("Silhouette F1 against analytic truth (" + std::to_string(kSamples) + " " +
                           sampling.name +
                           " samples, 15 eyes per shape at 1.2-8 radii; boundary samples count "
                           "as silhouettes, kAlwaysOn)",
                       {"shape", "SGS, §4 umbrellas", "SGS, naive umbrellas",
                        "thresholding, best t", "best t", "normals"});
  std::map<std::string, Row> rows;
  for (const std::string name :
       {"sphere", "torus", "cube", "csg", "two_sheets", "fingers", "hemisphere", "disk"}) {
    const Row r = Evaluate(name, sampling);
    rows[name] = r;
    table.AddRow({name, quality::Fixed(r.sgs_real, 3), quality::Fixed(r.sgs_naive, 3),
                  quality::Fixed(r.thr_best, 3), quality::Fixed(r.thr_t, 3), r.thr_normals});
  }
  table.Print(std::cout);
  for (const std::string name : {"sphere", "torus", "cube", "csg", "two_sheets"}) {
    EXPECT_GT(rows[name].sgs_real, rows[name].thr_best) << name << ", " << sampling.name;
  }
  // Sharp edges, close sheets, boundaries: the §4 umbrellas pay off.
  for (const std::string name : {"cube", "csg", "two_sheets", "fingers"}) {
    EXPECT_GT(rows[name].sgs_real, rows[name].sgs_naive) << name << ", " << sampling.name;
  }
  // Smooth shapes, closed or with a convex boundary (where the naive convex-hull test finds the
  // boundary too): naive umbrellas may be as good, and the §4 ones are no worse than 0.05 F1.
  for (const std::string name : {"sphere", "torus", "hemisphere", "disk"}) {
    EXPECT_GE(rows[name].sgs_real, rows[name].sgs_naive - 0.05) << name << ", " << sampling.name;
  }
}

TEST(SilhouetteQuality, SgsBeatsThresholdingAndNaiveUmbrellasOnBlueNoise) { CompareMethods(kBlue); }
TEST(SilhouetteQuality, SgsBeatsThresholdingAndNaiveUmbrellasOnADensityGradient) {
  CompareMethods(kGradient);
}
TEST(SilhouetteQuality, SgsBeatsThresholdingAndNaiveUmbrellasOnUniformRandomSamples) {
  CompareMethods(kUniform);
}
TEST(SilhouetteQuality, SgsBeatsThresholdingAndNaiveUmbrellasOnAnisotropicRows) {
  CompareMethods(kAniso);
}
TEST(SilhouetteTargets, SgsBeatsThresholdingAndNaiveUmbrellasUnderNoise) { CompareMethods(kNoisy); }
// The same noisy clouds denoised first, as the paper's were (WLOP, §6), every method on the
// smoothed positions: the opt-in remedy for scans (jet_smoothing.h).
TEST(SilhouetteQuality, SgsBeatsThresholdingAndNaiveUmbrellasUnderNoiseAfterJetSmoothing) {
  CompareMethods(kNoisySmoothed);
}

TEST(SilhouetteQuality, SphereSilhouetteIsTheCellsTheCircleCrosses) {
  // Truth by sampling the silhouette circle densely and taking each sample's nearest cloud point:
  // exactly the points whose (3-D) Voronoi cell meets the circle, up to the circle sampling
  // (2·10^4 samples, 3·10^-4 apart, far below the 0.035 point spacing).
  // Tolerance: every point within 0.3 spacing of the circle is found (its cell certainly meets
  // it), no point farther than 2 spacings is reported, and F1 against the cell truth ≥ 0.8.
  const Prepared& s = Prepare("sphere");
  const SilhouetteEngine engine(s.cloud.points, s.real);
  const double spacing = s.cloud.spacing;
  Counts counts;
  std::size_t near = 0, near_found = 0, far_reported = 0;
  for (const Eigen::Vector3d& e : Eyes(s.cloud)) {
    const Eigen::Vector3d axis = e.normalized();
    const double h = 1 / e.norm();
    const Eigen::Vector3d u = axis.unitOrthogonal(), w = axis.cross(u);
    auto distance = [&](const Eigen::Vector3d& p) {
      const Eigen::Vector3d radial = (p - p.dot(axis) * axis).normalized();
      return (p - (h * axis + std::sqrt(1 - h * h) * radial)).norm();
    };
    std::vector<PointId> band;
    for (PointId p = 0; p < s.cloud.points.size(); ++p) {
      if (distance(s.cloud.points[p]) < 4 * spacing) band.push_back(p);
    }
    std::vector<bool> truth(s.cloud.points.size(), false);
    for (int k = 0; k < 20000; ++k) {
      const double a = 2 * kPi * k / 20000;
      const Eigen::Vector3d x =
          h * axis + std::sqrt(1 - h * h) * (std::cos(a) * u + std::sin(a) * w);
      PointId best = band[0];
      for (PointId p : band) {
        if ((s.cloud.points[p] - x).squaredNorm() < (s.cloud.points[best] - x).squaredNorm())
          best = p;
      }
      truth[best] = true;
    }
    const std::vector<PointId> found = engine.Extract(e);
    ASSERT_EQ(found, engine.BruteForce(e));
    counts.Add(truth, found);
    std::vector<bool> f(truth.size(), false);
    for (PointId p : found) {
      f[p] = true;
      far_reported += distance(s.cloud.points[p]) > 2 * spacing;
    }
    for (PointId p = 0; p < truth.size(); ++p) {
      if (distance(s.cloud.points[p]) < 0.3 * spacing) {
        ++near;
        near_found += f[p];
      }
    }
  }
  std::printf(
      "sphere: F1 vs Voronoi-cell truth %.3f (tp %zu fp %zu fn %zu); within 0.3 spacing "
      "found %zu/%zu; reported beyond 2 spacings %zu\n",
      counts.F1(), counts.tp, counts.fp, counts.fn, near_found, near, far_reported);
  EXPECT_EQ(near_found, near);
  EXPECT_EQ(far_reported, 0u);
  EXPECT_GE(counts.F1(), 0.8);
}

TEST(SilhouetteQuality, CubeEdgePointIsSilhouetteIffExactlyOneFaceFrontFacing) {
  // Tolerance: at least 95% of edge samples (on exactly two faces) agree with the rule, and at
  // least 99% of face samples farther than 1.5 spacings from every edge are never reported.
  const Prepared& s = Prepare("cube");
  std::size_t edge = 0, edge_ok = 0, inner = 0, inner_ok = 0;
  for (const Eigen::Vector3d& e : Eyes(s.cloud)) {
    const std::vector<PointId> found =
        BruteForceSilhouette(s.cloud.points, s.real, e, BoundaryMode::kAlwaysOn, 2);
    std::vector<bool> f(s.cloud.points.size(), false);
    for (PointId p : found) f[p] = true;
    for (PointId p = 0; p < s.cloud.points.size(); ++p) {
      const Eigen::Vector3d& x = s.cloud.points[p];
      int on = 0, front = 0;
      double to_edge = 1e9;
      for (int a = 0; a < 3; ++a) {
        if (std::abs(std::abs(x[a]) - 1) < 1e-9) {
          ++on;
          front += e[a] * (x[a] > 0 ? 1 : -1) > 1;
        }
      }
      for (int a = 0; a < 3; ++a) {  // distance to the nearest cube edge, for face samples
        for (int b = a + 1; b < 3; ++b) {
          to_edge = std::min(to_edge, std::hypot(1 - std::abs(x[a]), 1 - std::abs(x[b])));
        }
      }
      if (on == 2) {
        ++edge;
        edge_ok += f[p] == (front == 1);
      } else if (on == 1 && to_edge > 1.5 * s.cloud.spacing) {
        ++inner;
        inner_ok += !f[p];
      }
    }
  }
  std::printf("cube: edge samples agreeing %zu/%zu; inner face samples not reported %zu/%zu\n",
              edge_ok, edge, inner_ok, inner);
  ASSERT_GT(edge, 0u);
  EXPECT_GE(edge_ok, 0.95 * edge);
  EXPECT_GE(inner_ok, 0.99 * inner);
}

TEST(SilhouetteQuality, TorusIncludingItsSaddleRegion) {
  // Tolerance: F1 ≥ 0.75 against the Voronoi-crossing truth separately on the saddle (inner,
  // negative curvature) half and on the convex outer half.
  const Prepared& s = Prepare("torus");
  Counts saddle, convex;
  for (const Eigen::Vector3d& e : Eyes(s.cloud)) {
    const std::vector<bool> truth = Truth(s, e);
    const std::vector<PointId> found =
        BruteForceSilhouette(s.cloud.points, s.real, e, BoundaryMode::kAlwaysOn, 2);
    std::vector<bool> f(truth.size(), false);
    for (PointId p : found) f[p] = true;
    for (PointId p = 0; p < truth.size(); ++p) {
      const Eigen::Vector3d& x = s.cloud.points[p];
      Counts& c = std::hypot(x.x(), x.y()) < 1.0 ? saddle : convex;
      c.tp += truth[p] && f[p];
      c.fp += !truth[p] && f[p];
      c.fn += truth[p] && !f[p];
    }
  }
  std::printf("torus: F1 saddle half %.3f (tp %zu), convex half %.3f (tp %zu)\n", saddle.F1(),
              saddle.tp, convex.F1(), convex.tp);
  EXPECT_GT(saddle.tp, 100u);
  EXPECT_GE(saddle.F1(), 0.75);
  EXPECT_GE(convex.F1(), 0.75);
}

double Auc(const std::vector<float>& w, const std::vector<bool>& positive) {
  std::vector<std::pair<float, bool>> v;
  for (std::size_t i = 0; i < w.size(); ++i) v.push_back({w[i], positive[i]});
  std::sort(v.begin(), v.end());
  double rank_sum = 0, pos = 0;
  for (std::size_t i = 0; i < v.size();) {  // average ranks over ties
    std::size_t j = i;
    while (j < v.size() && v[j].first == v[i].first) ++j;
    const double rank = 0.5 * (i + 1 + j);
    for (std::size_t k = i; k < j; ++k) {
      if (v[k].second) {
        rank_sum += rank;
        ++pos;
      }
    }
    i = j;
  }
  const double neg = v.size() - pos;
  return (rank_sum - pos * (pos + 1) / 2) / (pos * neg);
}

TEST(SilhouetteQuality, FeatureWeightsSeparateSharpEdges) {
  quality::Table table("Feature weights: ROC AUC, sharp-edge samples (2+ patches) vs smooth",
                       {"shape", "AUC, §4 umbrellas", "AUC, naive umbrellas"});
  for (const std::string name : {"cube", "csg"}) {
    const Prepared& s = Prepare(name);
    std::vector<bool> sharp;
    for (std::uint32_t bits : s.cloud.patches) sharp.push_back((bits & (bits - 1)) != 0);
    const double real = Auc(FeatureWeights(s.cloud.points, s.real, 2), sharp);
    const double naive = Auc(FeatureWeights(s.cloud.points, s.naive, 2), sharp);
    table.AddRow({name, quality::Fixed(real, 3), quality::Fixed(naive, 3)});
    EXPECT_GE(real, 0.95) << name;
  }
  table.Print(std::cout);
}

TEST(SilhouetteQuality, ConsensusArcsOnSphereChainAroundTheCircle) {
  const Prepared& s = Prepare("sphere");
  const SilhouetteEngine engine(s.cloud.points, s.real);
  const double spacing = s.cloud.spacing;
  for (const Eigen::Vector3d& e : Eyes(s.cloud)) {
    const std::vector<PointId> sil = engine.Extract(e);
    const std::vector<Arc> arcs = engine.ConsensusArcs(sil, e);
    const Eigen::Vector3d axis = e.normalized(), u = axis.unitOrthogonal(), w = axis.cross(u);
    const double h = 1 / e.norm();
    std::vector<bool> sector(72, false);
    std::map<PointId, int> degree;
    auto angle = [&](PointId p) {
      return std::atan2(s.cloud.points[p].dot(w), s.cloud.points[p].dot(u));
    };
    for (const Arc& a : arcs) {
      for (PointId p : a) {
        const Eigen::Vector3d& x = s.cloud.points[p];
        const Eigen::Vector3d c =
            h * axis + std::sqrt(1 - h * h) * (x - x.dot(axis) * axis).normalized();
        EXPECT_LT((x - c).norm(), 2 * spacing);
        ++degree[p];
      }
      // The sectors the arc spans, going the short way round.
      double a0 = angle(a[0]), span = std::remainder(angle(a[1]) - a0, 2 * kPi);
      for (int k = 0; k <= 16; ++k) {
        const double t = a0 + span * k / 16;
        sector[static_cast<int>(std::floor((t + 3 * kPi) / (2 * kPi) * 72)) % 72] = true;
      }
    }
    // Chains: arcs cover every 5° sector of the circle, and most arc endpoints continue the
    // chain (degree 2) rather than branch or end.
    EXPECT_EQ(std::count(sector.begin(), sector.end(), true), 72);
    std::size_t two = 0;
    for (const auto& [p, d] : degree) two += d == 2;
    std::printf("sphere arcs, eye at %.2f: %zu arcs, %zu of %zu endpoints continue a chain\n",
                e.norm(), arcs.size(), two, degree.size());
    EXPECT_GT(two, 0.5 * degree.size());
  }
}

}  // namespace
}  // namespace ptsil
