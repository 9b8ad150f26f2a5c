#include "ptsil/layers.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/synthetic.h"
#include "ptsil/umbrella.h"

namespace ptsil {
namespace {

// A thin plate: two unit squares, z = 0 and z = t, n / 2 uniform-random samples each (sheet of
// sample i: i % 2), t a fraction of the sheets' own sample spacing h = 1 / sqrt(n / 2).
struct Plate {
  Points points;
  double h = 0, t = 0;
  int Sheet(PointId i) const { return static_cast<int>(i % 2); }
  // Farther than 3h from the squares' sides: the k nearest of its own sheet surround it.
  bool Interior(PointId i) const {
    const Eigen::Vector3d& x = points[i];
    return std::min({x.x(), 1 - x.x(), x.y(), 1 - x.y()}) > 3 * h;
  }
};

Plate MakePlate(std::size_t n, double thickness, std::uint64_t seed) {
  Plate plate;
  plate.h = 1 / std::sqrt(n / 2.0);
  plate.t = thickness * plate.h;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  plate.points.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double x = u(rng), y = u(rng);
    plate.points[i] = {x, y, i % 2 ? plate.t : 0};
  }
  return plate;
}

// The truth: the k nearest samples of p's own sheet, by (squared distance, id).
std::vector<PointId> NearestOnSheet(const Plate& plate, PointId p, int k) {
  std::vector<std::pair<double, PointId>> all;
  for (PointId q = 0; q < plate.points.size(); ++q) {
    if (q == p || plate.Sheet(q) != plate.Sheet(p)) continue;
    all.emplace_back((plate.points[q] - plate.points[p]).squaredNorm(), q);
  }
  std::partial_sort(all.begin(), all.begin() + k, all.end());
  std::vector<PointId> ids(k);
  for (int i = 0; i < k; ++i) ids[i] = all[i].second;
  return ids;
}

bool RowMixesSheets(const Plate& plate, const KnnGraph& g, PointId p) {
  const PointId* row = g.Row(p);
  for (int j = 0; j < g.k; ++j)
    if (plate.Sheet(row[j]) != plate.Sheet(p)) return true;
  return false;
}

KnnGraph Knn(const Points& points, int k = 16) {
  KnnOptions o;
  o.k = k;
  o.threads = 2;
  return ComputeKnn(points, o);
}

// Plates from 0.2 to 0.5 of the spacing thick: the other sheet lies well within ω of p's plane
// (atan(0.5) < 30°), so the ω filter keeps it, and the k nearest mix both sheets. A row that
// SeparateLayers replaces is exactly the k nearest of the point's own sheet, in distance order,
// with its distances; at the plate's rim (within 3h of a side) rows may stay mixed.
TEST(LayersTest, ThinPlateRowsThatChangeHoldTheirOwnSheetOnly) {
  for (const double thickness : {0.2, 0.35, 0.5}) {
    for (const std::uint64_t seed : {1, 2}) {
      const Plate plate = MakePlate(4000, thickness, seed);
      KnnGraph g = Knn(plate.points);
      const KnnGraph before = g;
      std::size_t interior = 0, mixed_before = 0;
      for (PointId p = 0; p < plate.points.size(); ++p) {
        if (!plate.Interior(p)) continue;
        ++interior;
        mixed_before += RowMixesSheets(plate, g, p);
      }
      ASSERT_GT(interior, 2000u);
      // The setup is what the rule is for: nearly every interior row mixes the sheets.
      EXPECT_GT(mixed_before, interior * 9 / 10) << "thickness " << thickness;
      const std::size_t replaced = SeparateLayers(plate.points, &g, kPi / 6, 2);
      std::size_t changed = 0, wrong = 0, separated = 0;
      for (PointId p = 0; p < plate.points.size(); ++p) {
        const bool same = std::equal(g.Row(p), g.Row(p) + g.k, before.Row(p));
        if (same) continue;
        ++changed;
        const std::vector<PointId> truth = NearestOnSheet(plate, p, g.k);
        wrong += !std::equal(truth.begin(), truth.end(), g.Row(p));
        separated += plate.Interior(p);
        for (int j = 0; j < g.k; ++j) {
          ASSERT_FLOAT_EQ(g.RowDistances(p)[j],
                          static_cast<float>((plate.points[g.Row(p)[j]] - plate.points[p]).norm()));
        }
      }
      EXPECT_EQ(changed, replaced);
      EXPECT_EQ(wrong, 0u) << "thickness " << thickness << ", seed " << seed << ": " << wrong
                           << " of " << changed << " new rows are not their sheet's 16 nearest";
      // Most interior rows are separated. About a fifth stay as they were: beside a void of the
      // uniform-random sampling a sample's 16 nearest on its own sheet leave over π/2 open,
      // which the rule reads as the rim of a blade (layers.h).
      EXPECT_GT(separated, interior / 2) << "thickness " << thickness << ", seed " << seed;
      std::printf("thickness %.2f seed %d: %zu of %zu interior rows separated\n", thickness,
                  static_cast<int>(seed), separated, interior);
    }
  }
}

// One sheet, curved or flat, sampled any way: no row changes (the offsets of a curved patch split
// into the samples near p and a ring farther out, which the "under" test tells apart).
TEST(LayersTest, SingleSheetsKeepTheirRows) {
  for (const char* shape : {"sphere", "torus", "saddle", "hemisphere", "disk"}) {
    for (const Sampling sampling :
         {Sampling::kUniform, Sampling::kBlueNoise, Sampling::kAnisotropic}) {
      SyntheticOptions so;
      so.n = 4000;
      so.sampling = sampling;
      const SyntheticCloud c = MakeShape(shape, so);
      KnnGraph g = Knn(c.points);
      const std::vector<PointId> before = g.neighbors;
      EXPECT_EQ(SeparateLayers(c.points, &g, kPi / 6, 2), 0u)
          << shape << ", " << SamplingShortName(sampling);
      EXPECT_TRUE(g.neighbors == before) << shape << ", " << SamplingShortName(sampling);
    }
  }
}

TEST(LayersTest, SameRowsWhateverTheThreads) {
  const Plate plate = MakePlate(3000, 0.35, 4);
  KnnGraph one = Knn(plate.points), two = one;
  EXPECT_EQ(SeparateLayers(plate.points, &one, kPi / 6, 1),
            SeparateLayers(plate.points, &two, kPi / 6, 2));
  EXPECT_TRUE(one.neighbors == two.neighbors);
}

void ExpectRejected(const Points& points, KnnGraph* g, const std::string& what) {
  try {
    SeparateLayers(points, g, kPi / 6, 1);
    FAIL() << "accepted: " << what;
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(LayersTest, RejectsAGraphOfAnotherCloud) {
  const Plate plate = MakePlate(200, 0.35, 6), other = MakePlate(300, 0.35, 6);
  KnnGraph g = Knn(other.points);
  ExpectRejected(plate.points, &g, "does not match");
}

TEST(LayersTest, RejectsRowsLongerThanARing) {
  const Plate plate = MakePlate(200, 0.35, 5);
  KnnGraph g = Knn(plate.points, 65);
  ExpectRejected(plate.points, &g, "k must be at most 64");
}

}  // namespace
}  // namespace ptsil
