// The umbrella quality suite (issue 2, item 6; issue 10, item 5): the umbrellas of §4 on
// synthetic clouds whose truth is analytic, each shape at two densities under five samplings
// (blue noise, a 4x density gradient, uniform random, mesh-vertex-like anisotropic rows, blue noise
// with Gaussian noise of 0.1 x spacing). Each test prints its table, so the output is a quality
// report, and asserts the same thresholds whatever the sampling.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "ptsil/baselines.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/knn.h"
#include "ptsil/synthetic.h"
#include "ptsil/umbrella.h"
#include "support.h"

namespace ptsil {
namespace {

using quality::Fixed;

constexpr int kThreads = 2;
const std::size_t kDensities[] = {4000, 16000};
constexpr std::uint64_t kSeed = 2;

int PopCount(std::uint32_t m) {
  int c = 0;
  for (; m; m &= m - 1) ++c;
  return c;
}

double Percent(std::size_t part, std::size_t whole) {
  return whole == 0 ? 100.0 : 100.0 * static_cast<double>(part) / static_cast<double>(whole);
}

// Everything the suite measures on one cloud.
struct Figures {
  std::size_t points = 0;
  std::size_t histogram[4] = {0, 0, 0, 0};  // points with 0, 1, 2, 3+ umbrellas
  double one_complete = 0;  // % of points with exactly one complete umbrella and no boundary flag
  quality::BoundaryScore boundary;
  std::size_t edges = 0, corners = 0, smooth = 0;  // truth: 2 patches, 3 patches, far from both
  double edge_ok = 0;                              // % of edge samples with exactly two umbrellas
  double corner_ok = 0;  // % of corner samples with exactly three umbrellas
  double smooth_ok = 0;  // % of smooth samples with one complete umbrella and no boundary flag
  std::size_t faces = 0;
  std::size_t spanning = 0;  // faces whose vertices share no patch: they span a sharp edge
  std::size_t mixing = 0;    // faces whose vertices lie on different components
  double ours_median = 0, ours_p90 = 0, pca_median = 0, pca_p90 = 0;  // normal error, degrees
  double spanning_percent() const { return Percent(spanning, faces); }
};

// Smooth samples for the feature figures: single-patch samples with no feature (edge or corner)
// sample within 2 x spacing. Curves are sampled at about the spacing, so this is within about
// 2 x spacing of a feature curve.
std::vector<std::uint8_t> AwayFromFeatures(const SyntheticCloud& c) {
  std::vector<Eigen::Vector3d> features;
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    if (PopCount(c.patches[i]) >= 2) features.push_back(c.points[i]);
  }
  const double r2 = 4 * c.spacing * c.spacing;
  std::vector<std::uint8_t> away(c.points.size(), 0);
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    if (PopCount(c.patches[i]) != 1) continue;
    away[i] = std::none_of(features.begin(), features.end(), [&](const Eigen::Vector3d& f) {
      return (f - c.points[i]).squaredNorm() <= r2;
    });
  }
  return away;
}

Figures Measure(const SyntheticCloud& c, const Umbrellas& u, const PcaResult& pca) {
  Figures f;
  const std::size_t n = c.points.size();
  f.points = n;
  std::size_t one_complete = 0, edge_ok = 0, corner_ok = 0, smooth_ok = 0;
  std::vector<std::uint8_t> detected(n);
  const std::vector<std::uint8_t> away = AwayFromFeatures(c);
  std::vector<double> ours, theirs;
  for (std::size_t i = 0; i < n; ++i) {
    const int count = u.umbrella_count[i];
    ++f.histogram[std::min(count, 3)];
    const bool boundary = u.flags[i] & kBoundary;
    detected[i] = boundary;
    const bool single = count == 1 && u.IsComplete(u.first_umbrella[i]) && !boundary;
    one_complete += single;
    const int patches = PopCount(c.patches[i]);
    if (patches == 2) {
      ++f.edges;
      edge_ok += count == 2;
    } else if (patches == 3) {
      ++f.corners;
      corner_ok += count == 3;
    } else if (away[i]) {
      ++f.smooth;
      smooth_ok += single;
    }
    // Normal error on single-patch samples only: on an edge the true normal is not one vector.
    if (patches == 1) {
      ours.push_back(quality::NormalAngleDeg(u.normals[i].cast<double>(), c.normals[i]));
      theirs.push_back(quality::NormalAngleDeg(pca.normals[i].cast<double>(), c.normals[i]));
    }
  }
  for (std::size_t k = 0; k < u.num_umbrellas(); ++k) {
    ForEachFace(u, k, [&](PointId p, PointId a, PointId b) {
      ++f.faces;
      f.spanning += (c.patches[p] & c.patches[a] & c.patches[b]) == 0;
      f.mixing += c.component[p] != c.component[a] || c.component[p] != c.component[b];
    });
  }
  f.one_complete = Percent(one_complete, n);
  f.boundary = quality::ScoreBoundary(c.boundary, detected);
  f.edge_ok = Percent(edge_ok, f.edges);
  f.corner_ok = Percent(corner_ok, f.corners);
  f.smooth_ok = Percent(smooth_ok, f.smooth);
  f.ours_median = quality::Median(ours);
  f.ours_p90 = quality::Quantile(ours, 0.9);
  f.pca_median = quality::Median(theirs);
  f.pca_p90 = quality::Quantile(theirs, 0.9);
  return f;
}

// One way of sampling the shapes: a sampling and the noise added after it.
struct SamplingCase {
  const char* name;
  Sampling sampling;
  double noise;           // x spacing, along the normals
  bool smoothed = false;  // umbrellas built on JetSmooth's output (jet_smoothing.h), the truth
                          // staying the samples'
};

const SamplingCase kBlue{"blue", Sampling::kBlueNoise, 0};
const SamplingCase kGradient{"gradient", Sampling::kDensityGradient, 0};
const SamplingCase kUniform{"uniform", Sampling::kUniform, 0};
const SamplingCase kAniso{"aniso", Sampling::kAnisotropic, 0};
const SamplingCase kNoisy{"blue+noise0.1", Sampling::kBlueNoise, 0.1};
const SamplingCase kNoisySmoothed{"blue+noise0.1+jet", Sampling::kBlueNoise, 0.1, true};

struct Run {
  SamplingCase sampling;
  std::size_t n;
  Figures figures;
};

Figures Evaluate(const std::string& shape, const SamplingCase& sampling, std::size_t n) {
  SyntheticOptions o;
  o.n = n;
  o.sampling = sampling.sampling;
  o.noise = sampling.noise;
  o.seed = kSeed;
  const SyntheticCloud cloud = MakeShape(shape, o);
  KnnOptions ko;
  ko.k = 16;
  ko.threads = kThreads;
  UmbrellaOptions uo;
  uo.threads = kThreads;
  JetSmoothingOptions jo;
  jo.threads = kThreads;
  const Points points = sampling.smoothed ? JetSmooth(cloud.points, uo, jo) : cloud.points;
  const KnnGraph knn = ComputeKnn(points, ko);
  const Umbrellas umbrellas = BuildUmbrellas(points, knn, uo);
  PcaOptions po;
  po.threads = kThreads;
  const PcaResult pca = ComputePca(points, knn, po);
  return Measure(cloud, umbrellas, pca);
}

void PrintTable(const std::string& shape, const std::vector<Run>& runs) {
  quality::Table t(
      "umbrella quality: " + shape,
      {"sampling",     "n",        "points",   "u=0",      "u=1",      "u=2",      "u=3",
       "1 complete %", "bnd true", "missed %", "extra %",  "edge %",   "corner %", "smooth %",
       "faces",        "spanning", "mixing",   "ours med", "ours p90", "pca med",  "pca p90"});
  for (const Run& r : runs) {
    const Figures& f = r.figures;
    auto or_dash = [](std::size_t count, double value) {
      return count == 0 ? std::string("-") : Fixed(value, 2);
    };
    t.AddRow({r.sampling.name,
              std::to_string(r.n),
              std::to_string(f.points),
              std::to_string(f.histogram[0]),
              std::to_string(f.histogram[1]),
              std::to_string(f.histogram[2]),
              std::to_string(f.histogram[3]),
              Fixed(f.one_complete, 2),
              std::to_string(f.boundary.truth),
              or_dash(f.boundary.truth, f.boundary.MissedPercent()),
              or_dash(f.boundary.truth, f.boundary.ExtraPercent()),
              or_dash(f.edges, f.edge_ok),
              or_dash(f.corners, f.corner_ok),
              or_dash(f.edges, f.smooth_ok),
              std::to_string(f.faces),
              std::to_string(f.spanning) + " (" + Fixed(f.spanning_percent(), 2) + "%)",
              std::to_string(f.mixing),
              Fixed(f.ours_median, 2),
              Fixed(f.ours_p90, 2),
              Fixed(f.pca_median, 2),
              Fixed(f.pca_p90, 2)});
  }
  t.Print(std::cout);
}

std::string Label(const std::string& shape, const Run& r) {
  return shape + " " + r.sampling.name + " n=" + std::to_string(r.n);
}

// ---- The thresholds.

void ExpectClosedSmooth(const std::string& shape, const Run& r) {
  const Figures& f = r.figures;
  EXPECT_GE(f.one_complete, 99.5) << Label(shape, r);
  EXPECT_LE(f.ours_median, 1.5 * f.pca_median) << Label(shape, r);
}

void ExpectBoundary(const std::string& shape, const Run& r) {
  const Figures& f = r.figures;
  ASSERT_GT(f.boundary.truth, 0u) << Label(shape, r);
  EXPECT_LE(f.boundary.MissedPercent(), 3.0) << Label(shape, r);
  EXPECT_LE(f.boundary.ExtraPercent(), 7.0) << Label(shape, r);
}

void ExpectFeatures(const std::string& shape, const Run& r) {
  const Figures& f = r.figures;
  ASSERT_GT(f.edges, 0u) << Label(shape, r);
  ASSERT_GT(f.corners, 0u) << Label(shape, r);
  ASSERT_GT(f.smooth, 0u) << Label(shape, r);
  EXPECT_GE(f.edge_ok, 90.0) << Label(shape, r);
  EXPECT_GE(f.corner_ok, 75.0) << Label(shape, r);
  EXPECT_GE(f.smooth_ok, 99.0) << Label(shape, r);
  EXPECT_LE(f.spanning_percent(), 0.5) << Label(shape, r);
}

void ExpectSeparated(const std::string& shape, const Run& r) {
  const Figures& f = r.figures;
  EXPECT_EQ(f.mixing, 0u) << Label(shape, r);
  EXPECT_LT(f.ours_median, f.pca_median) << Label(shape, r);
  EXPECT_LT(f.ours_p90, f.pca_p90) << Label(shape, r);
}

using Check = void (*)(const std::string&, const Run&);

// The shape's runs at both densities for one sampling, printed as a table and held to `check`.
void RunAndCheck(const std::string& shape, const SamplingCase& sampling, Check check) {
  std::vector<Run> runs;
  for (std::size_t n : kDensities) runs.push_back({sampling, n, Evaluate(shape, sampling, n)});
  PrintTable(shape, runs);
  for (const Run& r : runs) check(shape, r);
}

// Every shape under every sampling is held to the same thresholds (issue 10, item 5). Tests of
// suite UmbrellaQuality meet them and run with the `quality` label; those of suite
// UmbrellaTargets do not yet and run only with -DPTSIL_TARGET_TESTS=ON (label `targets`), so a
// shortfall shows as a failing test, never as a lowered bar. A target that is met moves to
// UmbrellaQuality.
#define PTSIL_SHAPE_TEST(suite, name, shape, sampling, check) \
  TEST(suite, name) { RunAndCheck(shape, sampling, check); }

PTSIL_SHAPE_TEST(UmbrellaQuality, SphereBlue, "sphere", kBlue, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, SphereGradient, "sphere", kGradient, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, SphereUniform, "sphere", kUniform, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, TorusBlue, "torus", kBlue, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, TorusGradient, "torus", kGradient, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, TorusUniform, "torus", kUniform, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, DiskBlue, "disk", kBlue, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, DiskGradient, "disk", kGradient, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, SaddleBlue, "saddle", kBlue, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, SaddleGradient, "saddle", kGradient, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, HemisphereBlue, "hemisphere", kBlue, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, HemisphereGradient, "hemisphere", kGradient, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, DiskUniform, "disk", kUniform, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, SaddleUniform, "saddle", kUniform, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, HemisphereUniform, "hemisphere", kUniform, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, CubeBlue, "cube", kBlue, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, CubeGradient, "cube", kGradient, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, CsgSolidBlue, "csg", kBlue, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, CsgSolidGradient, "csg", kGradient, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, TwoSheetsBlue, "two_sheets", kBlue, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, TwoSheetsGradient, "two_sheets", kGradient, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, FingersBlue, "fingers", kBlue, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, FingersGradient, "fingers", kGradient, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, FingersUniform, "fingers", kUniform, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, SphereAniso, "sphere", kAniso, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, TorusAniso, "torus", kAniso, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, DiskAniso, "disk", kAniso, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, SaddleAniso, "saddle", kAniso, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, HemisphereAniso, "hemisphere", kAniso, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, FingersAniso, "fingers", kAniso, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, TwoSheetsAniso, "two_sheets", kAniso, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, CubeAniso, "cube", kAniso, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, CsgSolidAniso, "csg", kAniso, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, DiskNoisy, "disk", kNoisy, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, SaddleNoisy, "saddle", kNoisy, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, HemisphereNoisy, "hemisphere", kNoisy, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, CubeNoisy, "cube", kNoisy, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, CsgSolidNoisy, "csg", kNoisy, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, SphereNoisy, "sphere", kNoisy, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, TorusNoisy, "torus", kNoisy, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, FingersNoisy, "fingers", kNoisy, ExpectSeparated)

// The noisy clouds denoised first (jet_smoothing.h, opt-in): the same thresholds.
PTSIL_SHAPE_TEST(UmbrellaQuality, CubeNoisySmoothed, "cube", kNoisySmoothed, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, CsgSolidNoisySmoothed, "csg", kNoisySmoothed, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaQuality, TwoSheetsNoisySmoothed, "two_sheets", kNoisySmoothed,
                 ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, FingersNoisySmoothed, "fingers", kNoisySmoothed, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaQuality, SphereNoisySmoothed, "sphere", kNoisySmoothed, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, TorusNoisySmoothed, "torus", kNoisySmoothed, ExpectClosedSmooth)
PTSIL_SHAPE_TEST(UmbrellaQuality, DiskNoisySmoothed, "disk", kNoisySmoothed, ExpectBoundary)
PTSIL_SHAPE_TEST(UmbrellaQuality, HemisphereNoisySmoothed, "hemisphere", kNoisySmoothed,
                 ExpectBoundary)

PTSIL_SHAPE_TEST(UmbrellaTargets, CubeUniform, "cube", kUniform, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaTargets, CsgSolidUniform, "csg", kUniform, ExpectFeatures)
PTSIL_SHAPE_TEST(UmbrellaTargets, TwoSheetsUniform, "two_sheets", kUniform, ExpectSeparated)
PTSIL_SHAPE_TEST(UmbrellaTargets, TwoSheetsNoisy, "two_sheets", kNoisy, ExpectSeparated)

// Results are identical for any thread count (issue 2, item 4).
TEST(UmbrellaQuality, SameUmbrellasOnOneAndTwoThreads) {
  for (const std::string shape : {"csg", "torus", "two_sheets"}) {
    for (Sampling s : {Sampling::kBlueNoise, Sampling::kUniform}) {
      SyntheticOptions o;
      o.n = 4000;
      o.sampling = s;
      o.seed = kSeed;
      const SyntheticCloud c = MakeShape(shape, o);
      KnnOptions ko;
      ko.threads = 2;
      const KnnGraph knn = ComputeKnn(c.points, ko);
      UmbrellaOptions one, two;
      one.threads = 1;
      two.threads = 2;
      const Umbrellas a = BuildUmbrellas(c.points, knn, one);
      const Umbrellas b = BuildUmbrellas(c.points, knn, two);
      const std::string label = shape + " " + SamplingShortName(s);
      EXPECT_EQ(a.first_umbrella, b.first_umbrella) << label;
      EXPECT_EQ(a.umbrella_count, b.umbrella_count) << label;
      EXPECT_EQ(a.flags, b.flags) << label;
      EXPECT_EQ(a.normals, b.normals) << label;
      EXPECT_EQ(a.ring_begin, b.ring_begin) << label;
      EXPECT_EQ(a.owner, b.owner) << label;
      EXPECT_EQ(a.ring, b.ring) << label;
      EXPECT_EQ(a.open, b.open) << label;
      EXPECT_GT(a.num_umbrellas(), c.points.size() / 2) << label;
    }
  }
}

}  // namespace
}  // namespace ptsil
