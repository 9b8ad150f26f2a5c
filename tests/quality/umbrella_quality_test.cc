// The umbrella quality suite (issue 2, item 6): the umbrellas of §4 on synthetic clouds whose
// truth is analytic, each shape at two densities with uniform-random and blue-noise sampling.
// Prints one table per shape, so the output is a quality report; asserts the thresholds
// on the blue-noise clouds and, on the uniform-random ones, that no figure gets worse than the
// one recorded below.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iostream>
#include <limits>
#include <map>
#include <string>
#include <tuple>
#include <vector>

#include <gtest/gtest.h>

#include "ptsil/baselines.h"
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

struct Run {
  Sampling sampling;
  std::size_t n;
  Figures figures;
};

const char* SamplingName(Sampling s) { return SamplingShortName(s); }

Figures Evaluate(const std::string& shape, Sampling sampling, std::size_t n) {
  SyntheticOptions o;
  o.n = n;
  o.sampling = sampling;
  o.seed = kSeed;
  const SyntheticCloud cloud = MakeShape(shape, o);
  KnnOptions ko;
  ko.k = 16;
  ko.threads = kThreads;
  const KnnGraph knn = ComputeKnn(cloud.points, ko);
  UmbrellaOptions uo;
  uo.threads = kThreads;
  const Umbrellas umbrellas = BuildUmbrellas(cloud.points, knn, uo);
  PcaOptions po;
  po.threads = kThreads;
  const PcaResult pca = ComputePca(cloud.points, knn, po);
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
    t.AddRow({SamplingName(r.sampling),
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

std::vector<Run> RunShape(const std::string& shape) {
  std::vector<Run> runs;
  for (Sampling s : {Sampling::kBlueNoise, Sampling::kDensityGradient, Sampling::kUniform}) {
    for (std::size_t n : kDensities) runs.push_back({s, n, Evaluate(shape, s, n)});
  }
  PrintTable(shape, runs);
  return runs;
}

std::string Label(const std::string& shape, const Run& r) {
  return shape + " " + SamplingName(r.sampling) + " n=" + std::to_string(r.n);
}

// ---- The thresholds, for the blue-noise and density-gradient clouds.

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

// ---- Uniform-random clouds: the same thresholds, or no worse than recorded where not met yet.

// A figure compared with its recorded value.
struct Metric {
  const char* name;
  bool higher_is_better;
  double (*get)(const Figures&);
};

const std::vector<Metric> kClosedSmoothMetrics = {
    {"one_complete_pct", true, [](const Figures& f) { return f.one_complete; }},
    {"median_ratio_vs_pca", false, [](const Figures& f) { return f.ours_median / f.pca_median; }},
};
const std::vector<Metric> kBoundaryMetrics = {
    {"missed_pct", false, [](const Figures& f) { return f.boundary.MissedPercent(); }},
    {"extra_pct", false, [](const Figures& f) { return f.boundary.ExtraPercent(); }},
};
const std::vector<Metric> kFeatureMetrics = {
    {"edge_pct", true, [](const Figures& f) { return f.edge_ok; }},
    {"corner_pct", true, [](const Figures& f) { return f.corner_ok; }},
    {"smooth_pct", true, [](const Figures& f) { return f.smooth_ok; }},
    {"spanning_pct", false, [](const Figures& f) { return f.spanning_percent(); }},
};
const std::vector<Metric> kSeparationMetrics = {
    {"mixing_faces", false, [](const Figures& f) { return double(f.mixing); }},
    {"ours_median_deg", false, [](const Figures& f) { return f.ours_median; }},
    {"ours_p90_deg", false, [](const Figures& f) { return f.ours_p90; }},
};

using Key = std::pair<std::string, std::size_t>;  // shape, n
using Record = std::map<std::string, double>;     // metric name -> recorded value

// Uniform-random runs are held to the thresholds above, like blue noise, except the shapes and
// sizes listed here, which do not meet them yet (issue 10, item 5, stays open for them): for
// those, the figures as the suite printed them, rounded to 2 decimals towards the lenient side
// (at-least figures down, at-most figures up), guard against regressions only. A run may be
// better, never worse; remove an entry once its run meets the thresholds. Measured on 2026-12-17
// after boundary points were also found by their Voronoi cells meeting a boundary arc (not only
// through an obtuse face behind it); do not raise. One exception, measured on 2026-12-18: pass 4
// bridging open ends with the faces the neighbours hold (umbrella.cc, BridgeFromFaces) closes
// holes beside the creases of the uniform-random cube and CSG solid, and of the faces it adds
// there some cross the crease between two samples off it (cube, n = 4000: 81 faces added, 32
// crossing), so their spanning figures rose by 0.06 to 0.12 points while their smooth figures
// improved; on the 23 meshes the same change took the points flagged on closed meshes from 4.9 to
// 4.2 % (cloud A) and the extra boundary points from 117 to 93 % (A) and 20.4 to 16.5 % (B).
const std::map<Key, Record>& RecordedUniform() {
  static const std::map<Key, Record> table = {
      {{"disk", 4000}, {{"missed_pct", 1.58}, {"extra_pct", 2.52}}},
      {{"disk", 16000}, {{"missed_pct", 3.65}, {"extra_pct", 2.44}}},
      {{"saddle", 4000}, {{"missed_pct", 2.23}, {"extra_pct", 2.47}}},
      {{"saddle", 16000}, {{"missed_pct", 3.37}, {"extra_pct", 2.12}}},
      {{"hemisphere", 4000}, {{"missed_pct", 5.09}, {"extra_pct", 1.70}}},
      {{"hemisphere", 16000}, {{"missed_pct", 3.63}, {"extra_pct", 3.20}}},
      {{"cube", 4000},
       {{"edge_pct", 75.33}, {"corner_pct", 12.50}, {"smooth_pct", 98.97}, {"spanning_pct", 4.83}}},
      {{"cube", 16000},
       {{"edge_pct", 74.01}, {"corner_pct", 25.00}, {"smooth_pct", 99.42}, {"spanning_pct", 2.51}}},
      {{"csg", 4000},
       {{"edge_pct", 68.14}, {"corner_pct", 8.33}, {"smooth_pct", 98.35}, {"spanning_pct", 6.94}}},
      {{"csg", 16000},
       {{"edge_pct", 73.58}, {"corner_pct", 8.33}, {"smooth_pct", 99.31}, {"spanning_pct", 3.46}}},
      {{"two_sheets", 4000},
       {{"mixing_faces", 5.00}, {"ours_median_deg", 0.00}, {"ours_p90_deg", 0.00}}},
      {{"two_sheets", 16000},
       {{"mixing_faces", 43.00}, {"ours_median_deg", 0.00}, {"ours_p90_deg", 0.00}}},
  };
  return table;
}

constexpr double kFloatNoise = 1e-9;

// The recorded-table entry for a run, to paste into RecordedUniform.
std::string RecordEntry(const std::string& shape, const Run& r,
                        const std::vector<Metric>& metrics) {
  std::string entry = "{{\"" + shape + "\", " + std::to_string(r.n) + "}, {";
  for (const Metric& m : metrics) {
    const double v = m.get(r.figures);
    const double rounded =
        m.higher_is_better ? std::floor(v * 100) / 100 : std::ceil(v * 100) / 100;
    entry += std::string(&m == &metrics.front() ? "" : ", ") + "{\"" + m.name + "\", " +
             Fixed(rounded, 2) + "}";
  }
  return entry + "}},";
}

using Check = void (*)(const std::string&, const Run&);

// A uniform-random run: the thresholds (`check`), unless RecordedUniform lists it.
void ExpectThresholdsOrNoWorseThanRecorded(const std::string& shape, const Run& r, Check check,
                                           const std::vector<Metric>& metrics) {
  const auto it = RecordedUniform().find({shape, r.n});
  if (it == RecordedUniform().end()) {
    check(shape, r);
    if (::testing::Test::HasFailure()) {
      std::cout << "to record " << Label(shape, r) << " as not meeting the thresholds yet:\n  "
                << RecordEntry(shape, r, metrics) << "\n";
    }
    return;
  }
  for (const Metric& m : metrics) {
    const auto rec = it->second.find(m.name);
    if (rec == it->second.end()) {
      ADD_FAILURE() << Label(shape, r) << ": no recorded " << m.name;
      continue;
    }
    // kFloatNoise only absorbs the binary representation of the 2-decimal literals.
    const double v = m.get(r.figures);
    if (m.higher_is_better) {
      EXPECT_GE(v + kFloatNoise, rec->second) << Label(shape, r) << " " << m.name << " vs recorded";
    } else {
      EXPECT_LE(v - kFloatNoise, rec->second) << Label(shape, r) << " " << m.name << " vs recorded";
    }
  }
}

void RunAndCheck(const std::string& shape, Check check, const std::vector<Metric>& metrics) {
  for (const Run& r : RunShape(shape)) {
    // The 4x density gradient is held to the blue-noise thresholds (issue 10, item 5).
    if (r.sampling == Sampling::kBlueNoise || r.sampling == Sampling::kDensityGradient) {
      check(shape, r);
    } else {
      ExpectThresholdsOrNoWorseThanRecorded(shape, r, check, metrics);
    }
  }
}

TEST(UmbrellaQuality, Sphere) { RunAndCheck("sphere", ExpectClosedSmooth, kClosedSmoothMetrics); }
TEST(UmbrellaQuality, Torus) { RunAndCheck("torus", ExpectClosedSmooth, kClosedSmoothMetrics); }
TEST(UmbrellaQuality, Disk) { RunAndCheck("disk", ExpectBoundary, kBoundaryMetrics); }
TEST(UmbrellaQuality, Saddle) { RunAndCheck("saddle", ExpectBoundary, kBoundaryMetrics); }
TEST(UmbrellaQuality, Hemisphere) { RunAndCheck("hemisphere", ExpectBoundary, kBoundaryMetrics); }
TEST(UmbrellaQuality, Cube) { RunAndCheck("cube", ExpectFeatures, kFeatureMetrics); }
TEST(UmbrellaQuality, CsgSolid) { RunAndCheck("csg", ExpectFeatures, kFeatureMetrics); }
TEST(UmbrellaQuality, TwoSheets) { RunAndCheck("two_sheets", ExpectSeparated, kSeparationMetrics); }
TEST(UmbrellaQuality, Fingers) { RunAndCheck("fingers", ExpectSeparated, kSeparationMetrics); }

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
      const std::string label = shape + " " + SamplingName(s);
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
