#include "ptsil/knn.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "ptsil/error.h"

namespace ptsil {
namespace {

Points RandomCube(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Points points(n);
  for (auto& p : points) p = {u(rng), u(rng), u(rng)};
  return points;
}

// The truth: all other points sorted by (squared distance, id), the first k kept. Squared
// distances are summed axis by axis like the tree's metric, so ties are exact on both sides.
KnnGraph BruteForce(const Points& points, int k) {
  const std::size_t n = points.size();
  KnnGraph g;
  g.k = k;
  g.neighbors.resize(n * k);
  g.distances.resize(n * k);
  std::vector<std::pair<double, PointId>> all;
  for (std::size_t i = 0; i < n; ++i) {
    all.clear();
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      double d2 = 0;
      for (int a = 0; a < 3; ++a) {
        const double d = points[i][a] - points[j][a];
        d2 += d * d;
      }
      all.emplace_back(d2, static_cast<PointId>(j));
    }
    std::partial_sort(all.begin(), all.begin() + k, all.end());
    for (int t = 0; t < k; ++t) {
      g.neighbors[i * k + t] = all[t].second;
      g.distances[i * k + t] = static_cast<float>(std::sqrt(all[t].first));
    }
  }
  return g;
}

void ExpectSameGraph(const KnnGraph& expected, const KnnGraph& actual) {
  ASSERT_EQ(expected.k, actual.k);
  ASSERT_EQ(expected.neighbors.size(), actual.neighbors.size());
  ASSERT_EQ(expected.distances.size(), actual.distances.size());
  for (std::size_t i = 0; i < expected.neighbors.size(); ++i) {
    ASSERT_EQ(expected.neighbors[i], actual.neighbors[i])
        << "entry " << i << " (row " << i / expected.k << ")";
    ASSERT_EQ(expected.distances[i], actual.distances[i]) << "entry " << i;
  }
}

// Invariants every graph must keep, duplicates or not.
void ExpectWellFormed(const Points& points, const KnnGraph& g) {
  const std::size_t n = points.size();
  ASSERT_EQ(g.size(), n);
  ASSERT_EQ(g.neighbors.size(), n * g.k);
  ASSERT_EQ(g.distances.size(), n * g.k);
  std::vector<PointId> sorted_order = g.spatial_order;
  std::sort(sorted_order.begin(), sorted_order.end());
  for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(sorted_order[i], i);
  for (std::size_t i = 0; i < n; ++i) {
    const PointId* row = g.Row(static_cast<PointId>(i));
    const float* d = g.RowDistances(static_cast<PointId>(i));
    std::set<PointId> seen;
    for (int t = 0; t < g.k; ++t) {
      ASSERT_LT(row[t], n);
      ASSERT_NE(row[t], i) << "point " << i << " is its own neighbour";
      ASSERT_TRUE(seen.insert(row[t]).second) << "point " << i << " lists " << row[t] << " twice";
      ASSERT_TRUE(std::isfinite(d[t]));
      ASSERT_FLOAT_EQ(d[t], static_cast<float>((points[i] - points[row[t]]).norm()));
      if (t > 0) {
        ASSERT_TRUE(d[t - 1] < d[t] || (d[t - 1] == d[t] && row[t - 1] < row[t]))
            << "row " << i << " not sorted at " << t;
      }
    }
  }
}

TEST(KnnTest, MatchesBruteForceOnRandomClouds) {
  for (std::size_t n : {2u, 3u, 17u, 100u, 1000u, 4000u}) {
    for (int k : {1, 4, 16, 30}) {
      if (static_cast<std::size_t>(k) >= n) continue;
      SCOPED_TRACE("n=" + std::to_string(n) + " k=" + std::to_string(k));
      const Points points = RandomCube(n, 1000 * n + k);
      KnnOptions options;
      options.k = k;
      const KnnGraph g = ComputeKnn(points, options);
      ExpectWellFormed(points, g);
      ExpectSameGraph(BruteForce(points, k), g);
    }
  }
}

TEST(KnnTest, MatchesBruteForceOnFlatAndClusteredClouds) {
  // A thin slab and tight clusters far apart: unbalanced trees and empty space.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> g(0.0, 1e-3);
  Points slab(3000), clusters(3000);
  for (auto& p : slab) p = {100 * u(rng), 50 * u(rng), 1e-6 * u(rng)};
  for (std::size_t i = 0; i < clusters.size(); ++i) {
    const double c = double(i % 5) * 1000.0;
    clusters[i] = {c + g(rng), -c + g(rng), g(rng)};
  }
  for (const Points* points : {&slab, &clusters}) {
    const KnnGraph graph = ComputeKnn(*points);
    ExpectWellFormed(*points, graph);
    ExpectSameGraph(BruteForce(*points, 16), graph);
  }
}

TEST(KnnTest, TiesOnAGridGoToTheSmallerId) {
  // Integer coordinates make every distance exact, so many neighbours tie; the graph must pick
  // the smaller ids among tied candidates whatever the tree does. Ids are shuffled so that id
  // order is unrelated to position.
  Points points;
  for (int x = 0; x < 12; ++x)
    for (int y = 0; y < 12; ++y)
      for (int z = 0; z < 12; ++z) points.push_back({double(x), double(y), double(z)});
  std::shuffle(points.begin(), points.end(), std::mt19937_64(3));
  for (int k : {6, 16, 26}) {
    for (int leaf : {1, 16, 64}) {
      KnnOptions options;
      options.k = k;
      options.leaf_size = leaf;
      const KnnGraph g = ComputeKnn(points, options);
      ExpectWellFormed(points, g);
      ExpectSameGraph(BruteForce(points, k), g);
    }
  }
}

TEST(KnnTest, AllPointsIdentical) {
  const Points points(50, Eigen::Vector3d(0.25, -3.0, 7.0));
  const KnnGraph g = ComputeKnn(points);
  ASSERT_EQ(g.k, 16);
  ExpectWellFormed(points, g);
  // Everything is at distance 0, so each row is the 16 smallest other ids.
  for (PointId i = 0; i < points.size(); ++i) {
    PointId expected = 0;
    for (int t = 0; t < g.k; ++t, ++expected) {
      if (expected == i) ++expected;
      ASSERT_EQ(g.Row(i)[t], expected) << "row " << i;
      ASSERT_EQ(g.RowDistances(i)[t], 0.0f);
    }
  }
}

TEST(KnnTest, HalfTheCloudDuplicated) {
  Points points = RandomCube(600, 11);
  for (std::size_t i = 0; i < 300; ++i) points.push_back(points[i * 2]);
  const KnnGraph g = ComputeKnn(points);
  ExpectWellFormed(points, g);
  ExpectSameGraph(BruteForce(points, 16), g);
  // A duplicated point's twin is its nearest neighbour, at distance 0.
  for (std::size_t i = 0; i < 300; ++i) {
    const PointId twin = static_cast<PointId>(600 + i);
    EXPECT_EQ(g.Row(static_cast<PointId>(2 * i))[0], twin);
    EXPECT_EQ(g.Row(twin)[0], 2 * i);
    EXPECT_EQ(g.RowDistances(twin)[0], 0.0f);
  }
}

TEST(KnnTest, MoreDuplicatesThanK) {
  // 40 copies of each of 20 locations: a row is all duplicates, and the point's own id is often
  // beyond the first k+1 candidates.
  const Points base = RandomCube(20, 5);
  Points points;
  for (int copy = 0; copy < 40; ++copy)
    for (const auto& p : base) points.push_back(p);
  for (int threads : {1, 2}) {
    KnnOptions options;
    options.threads = threads;
    const KnnGraph g = ComputeKnn(points, options);
    ExpectWellFormed(points, g);
    ExpectSameGraph(BruteForce(points, 16), g);
  }
}

TEST(KnnTest, IdenticalForAnyThreadCountAndLeafSize) {
  Points points = RandomCube(20000, 21);
  for (std::size_t i = 0; i < 2000; ++i) points[10000 + i] = points[i];  // some duplicates
  KnnOptions options;
  options.threads = 1;
  const KnnGraph reference = ComputeKnn(points, options);
  for (int threads : {2, 3, 8}) {
    for (int leaf : {4, 16, 50}) {
      options.threads = threads;
      options.leaf_size = leaf;
      const KnnGraph g = ComputeKnn(points, options);
      ExpectSameGraph(reference, g);
      EXPECT_EQ(reference.spatial_order, g.spatial_order);
    }
  }
}

TEST(KnnTest, SmallClouds) {
  const KnnGraph empty = ComputeKnn({});
  EXPECT_EQ(empty.k, 0);
  EXPECT_EQ(empty.size(), 0u);
  EXPECT_TRUE(empty.neighbors.empty());

  const KnnGraph one = ComputeKnn({Eigen::Vector3d(1, 2, 3)});
  EXPECT_EQ(one.k, 0);
  EXPECT_EQ(one.size(), 1u);
  EXPECT_TRUE(one.neighbors.empty());
  EXPECT_EQ(one.spatial_order, std::vector<PointId>{0});

  // n <= k: k becomes n-1 and every row holds all the other points.
  const Points five = RandomCube(5, 2);
  const KnnGraph g = ComputeKnn(five);
  ASSERT_EQ(g.k, 4);
  ExpectWellFormed(five, g);
  ExpectSameGraph(BruteForce(five, 4), g);

  KnnOptions options;
  options.k = 4;
  const KnnGraph exact = ComputeKnn(five, options);
  EXPECT_EQ(exact.k, 4);
  ExpectSameGraph(g, exact);
}

TEST(KnnTest, NeighboursOfAFewPointsMatchBruteForce) {
  // Some duplicates, so that ties and the query's own twin are exercised.
  Points points = RandomCube(3000, 31);
  for (std::size_t i = 0; i < 100; ++i) points[2000 + i] = points[i];
  const KnnGraph all = BruteForce(points, 64);
  const KnnGraph graph = ComputeKnn(points);
  std::vector<PointId> queries = {0, 5, 99, 2000, 2050, 2999, 5};
  for (PointId q = 1; q < 3000; q += 37) queries.push_back(q);
  for (int threads : {1, 2}) {
    const KnnGraph g = ComputeKnnOf(points, graph, queries, 64, threads);
    ASSERT_EQ(g.k, 64);
    ASSERT_EQ(g.neighbors.size(), queries.size() * 64);
    for (std::size_t i = 0; i < queries.size(); ++i) {
      for (int c = 0; c < 64; ++c) {
        EXPECT_EQ(g.Row(static_cast<PointId>(i))[c], all.Row(queries[i])[c]) << i << " " << c;
        EXPECT_EQ(g.RowDistances(static_cast<PointId>(i))[c], all.RowDistances(queries[i])[c]);
      }
    }
  }
  // A graph without its distances, as the umbrella passes keep it, gives the same rows.
  KnnGraph bare = graph;
  bare.distances.clear();
  const KnnGraph from_bare = ComputeKnnOf(points, bare, queries, 64);
  EXPECT_EQ(from_bare.neighbors, ComputeKnnOf(points, graph, queries, 64).neighbors);
  // Small clouds: k becomes n − 1; no queries, no rows.
  const Points five = RandomCube(5, 2);
  const KnnGraph small = ComputeKnnOf(five, ComputeKnn(five), {3}, 16);
  EXPECT_EQ(small.k, 4);
  for (int c = 0; c < 4; ++c) EXPECT_EQ(small.Row(0)[c], BruteForce(five, 4).Row(3)[c]);
  EXPECT_TRUE(ComputeKnnOf(points, graph, {}, 16).neighbors.empty());
  // A flat cloud (one axis constant) and one with every point identical.
  Points flat = RandomCube(500, 7);
  for (auto& q : flat) q.z() = 0.25;
  const KnnGraph flat_all = BruteForce(flat, 40);
  const KnnGraph flat_wide = ComputeKnnOf(flat, ComputeKnn(flat), {0, 17, 499}, 40);
  for (int i = 0; i < 3; ++i)
    for (int c = 0; c < 40; ++c)
      EXPECT_EQ(flat_wide.Row(i)[c], flat_all.Row(std::vector<PointId>{0, 17, 499}[i])[c]);
  const Points same(50, Eigen::Vector3d(1, 2, 3));
  const KnnGraph same_wide = ComputeKnnOf(same, ComputeKnn(same), {10}, 20);
  for (int c = 0; c < 20; ++c) EXPECT_EQ(same_wide.Row(0)[c], BruteForce(same, 20).Row(10)[c]);
}

TEST(KnnTest, NeighboursOfAFewPointsRejectBadArguments) {
  const Points points = RandomCube(10, 1);
  const KnnGraph graph = ComputeKnn(points);
  auto expect_invalid = [&](const KnnGraph& g, const std::vector<PointId>& q, int k,
                            const std::string& what) {
    try {
      ComputeKnnOf(points, g, q, k);
      FAIL() << what << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  };
  expect_invalid(graph, {1}, 0, "k must be at least 1");
  expect_invalid(graph, {10}, 4, "query point 10 out of range");
  expect_invalid(ComputeKnn(RandomCube(12, 1)), {1}, 4, "the graph has 12 points, the cloud 10");
}

TEST(KnnTest, RejectsInvalidOptions) {
  const Points points = RandomCube(10, 1);
  for (int k : {0, -1, -100}) {
    KnnOptions options;
    options.k = k;
    try {
      ComputeKnn(points, options);
      FAIL() << "k=" << k << " accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("k must be at least 1"), std::string::npos) << e.what();
    }
  }
  KnnOptions options;
  options.leaf_size = 0;
  try {
    ComputeKnn(points, options);
    FAIL() << "leaf_size=0 accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("leaf_size"), std::string::npos) << e.what();
  }
}

TEST(KnnTest, RejectsNonFinitePointsNamingThem) {
  for (double bad :
       {std::numeric_limits<double>::quiet_NaN(), std::numeric_limits<double>::infinity(),
        -std::numeric_limits<double>::infinity()}) {
    Points points = RandomCube(100, 3);
    points[37][1] = bad;
    try {
      ComputeKnn(points);
      FAIL() << "non-finite point accepted";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("point 37"), std::string::npos) << e.what();
    }
    EXPECT_THROW(MortonOrder(points), Error);
  }
}

TEST(KnnTest, RejectsCloudsWhoseDistancesOverflow) {
  Points points = RandomCube(100, 3);
  points[0] = {1e300, 0, 0};
  points[1] = {-1e300, 0, 0};
  try {
    ComputeKnn(points);
    FAIL() << "overflowing cloud accepted";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("too large"), std::string::npos) << e.what();
  }
  // The order itself is still defined for such a cloud.
  EXPECT_EQ(MortonOrder(points).size(), points.size());
}

TEST(KnnTest, ReportsIncreasingProgressUpToOne) {
  const Points points = RandomCube(30000, 4);
  for (int threads : {1, 2}) {
    std::vector<double> calls;
    KnnOptions options;
    options.threads = threads;
    ComputeKnn(points, options, [&](double f) {
      calls.push_back(f);
      return true;
    });
    ASSERT_GE(calls.size(), 5u);
    EXPECT_LE(calls.size(), points.size() / 100) << "progress must not be called per point";
    for (std::size_t i = 1; i < calls.size(); ++i) EXPECT_GT(calls[i], calls[i - 1]);
    EXPECT_GT(calls.front(), 0.0);
    EXPECT_DOUBLE_EQ(calls.back(), 1.0);
  }
}

TEST(KnnTest, CancelsWhenProgressSaysSo) {
  const Points points = RandomCube(30000, 4);
  for (int threads : {1, 2}) {
    int calls = 0;
    KnnOptions options;
    options.threads = threads;
    try {
      ComputeKnn(points, options, [&](double) { return ++calls < 3; });
      FAIL() << "not cancelled";
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kCancelled);
    }
    EXPECT_EQ(calls, 3) << "progress called after cancelling";
  }
}

// 2-bit-per-axis Morton code by the definition: bit b of axis a goes to bit 3b + a.
unsigned SmallMorton(int x, int y, int z) {
  unsigned code = 0;
  const int c[3] = {x, y, z};
  for (int b = 0; b < 2; ++b)
    for (int a = 0; a < 3; ++a) code |= ((c[a] >> b) & 1u) << (3 * b + a);
  return code;
}

TEST(MortonOrderTest, LatticeFollowsTheZCurve) {
  // A 4x4x4 lattice spanning the bounding cube: the top two bits of each quantised coordinate
  // are the lattice index, so the order is the 2-bit Morton order of the indices.
  Points points;
  std::vector<unsigned> codes;
  for (int z = 0; z < 4; ++z)
    for (int x = 0; x < 4; ++x)
      for (int y = 0; y < 4; ++y) {
        points.push_back(Eigen::Vector3d(x, y, z) * 0.5 + Eigen::Vector3d(-3, 2, 10));
        codes.push_back(SmallMorton(x, y, z));
      }
  const std::vector<PointId> order = MortonOrder(points);
  ASSERT_EQ(order.size(), points.size());
  for (std::size_t i = 0; i < order.size(); ++i) EXPECT_EQ(codes[order[i]], i) << "rank " << i;
}

TEST(MortonOrderTest, UsesOneScaleForAllAxes) {
  // A flat cloud: z spans 1e-3 of the x extent. With one scale for all axes z only touches the
  // lowest bits, so the order is the 2D order of (x, y); per-axis scaling would interleave the
  // z noise into the top bits.
  Points points;
  std::vector<unsigned> codes;
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(0.0, 1e-3);
  for (int x = 0; x < 4; ++x)
    for (int y = 0; y < 4; ++y) {
      points.push_back({x / 3.0, y / 3.0, u(rng)});
      codes.push_back(SmallMorton(x, y, 0));
    }
  std::vector<PointId> expected(points.size());
  for (std::size_t i = 0; i < expected.size(); ++i) expected[i] = static_cast<PointId>(i);
  std::sort(expected.begin(), expected.end(),
            [&](PointId a, PointId b) { return codes[a] < codes[b]; });
  EXPECT_EQ(MortonOrder(points), expected);
}

TEST(MortonOrderTest, DuplicatesAreOrderedById) {
  Points points(10, Eigen::Vector3d(1, 1, 1));
  points.push_back({0, 0, 0});
  const std::vector<PointId> order = MortonOrder(points);
  const std::vector<PointId> expected = {10, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9};
  EXPECT_EQ(order, expected);
  EXPECT_TRUE(MortonOrder({}).empty());
}

TEST(MortonOrderTest, IsAPermutationIndependentOfThreads) {
  const Points points = RandomCube(300000, 8);
  const std::vector<PointId> one = MortonOrder(points, 1);
  std::vector<PointId> sorted = one;
  std::sort(sorted.begin(), sorted.end());
  for (std::size_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);
  for (int threads : {2, 3, 5}) EXPECT_EQ(MortonOrder(points, threads), one);
  // Consecutive points in the order are close: much closer than in input order.
  double along = 0, input = 0;
  for (std::size_t i = 1; i < points.size(); ++i) {
    along += (points[one[i]] - points[one[i - 1]]).norm();
    input += (points[i] - points[i - 1]).norm();
  }
  EXPECT_LT(along, input / 20);
}

}  // namespace
}  // namespace ptsil
