#include "ptsil/silhouette.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <random>
#include <thread>

#include <gtest/gtest.h>

#include "ptsil/arcs.h"
#include "ptsil/error.h"
#include "ptsil/hough_octree.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/sgs.h"
#include "ptsil/threshold.h"

namespace ptsil {
namespace {

// A bumpy closed surface (a sphere with radial ripples): silhouettes with several loops.
Points Bumpy(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  Points points;
  while (points.size() < n) {
    const Eigen::Vector3d d = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const double r = 1 + 0.15 * std::sin(4 * d.x()) * std::cos(3 * d.y());
    points.push_back(r * d);
  }
  return points;
}

std::shared_ptr<const SilhouetteEngine> MakeEngine(const Points& points, BoundaryMode mode) {
  KnnOptions k;
  k.threads = 2;
  Umbrellas u = BuildNaiveUmbrellas(points, ComputeKnn(points, k), 16, 2);
  SilhouetteOptions o;
  o.boundary_mode = mode;
  o.threads = 2;
  return std::make_shared<SilhouetteEngine>(points, std::move(u), o);
}

std::vector<Eigen::Vector3d> Path(std::uint64_t seed, int count) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1, 1);
  std::vector<Eigen::Vector3d> eyes;
  Eigen::Vector3d axis = Eigen::Vector3d(0.2, 1, 0.3).normalized();
  for (int i = 0; i < count; ++i) {
    if (i % 25 == 24) {
      eyes.push_back(4 * Eigen::Vector3d(unit(rng), unit(rng), unit(rng)));  // a jump
    } else {
      eyes.push_back(Eigen::AngleAxisd(i * kPi / 180, axis) * Eigen::Vector3d(3, 0.5, 0));
    }
  }
  return eyes;
}

TEST(SilhouetteEngine, ExtractEqualsBruteForceAndIsSilhouette) {
  const auto engine = MakeEngine(Bumpy(4000, 1), BoundaryMode::kAlwaysOn);
  EXPECT_EQ(engine->boundary_mode(), BoundaryMode::kAlwaysOn);
  EXPECT_EQ(engine->feature_weights().size(), 4000u);
  EXPECT_GT(engine->IndexBytes(), 0u);
  for (const Eigen::Vector3d& e : Path(2, 60)) {
    const std::vector<PointId> s = engine->BruteForce(e);
    EXPECT_EQ(engine->Extract(e), s);
    for (PointId p = 0; p < 4000; p += 37) {
      EXPECT_EQ(engine->IsSilhouette(p, e), std::binary_search(s.begin(), s.end(), p));
    }
  }
}

TEST(SilhouetteTracker, DeltasReproduceTheSilhouetteAndArcs) {
  const auto engine = MakeEngine(Bumpy(4000, 3), BoundaryMode::kAlwaysOn);
  SilhouetteTracker tracker(engine, SilhouetteMethod::kSgs, 0, /*track_arcs=*/true);
  std::vector<PointId> client;  // what a client holds by applying the deltas
  std::vector<Arc> client_arcs;
  bool first = true;
  for (const Eigen::Vector3d& e : Path(4, 200)) {
    const SilhouetteDelta d = tracker.Update(e);
    if (first) {
      EXPECT_TRUE(d.removed.empty());
    }
    first = false;
    ASSERT_TRUE(std::is_sorted(d.added.begin(), d.added.end()));
    ASSERT_TRUE(std::is_sorted(d.removed.begin(), d.removed.end()));
    std::vector<PointId> next;
    std::set_difference(client.begin(), client.end(), d.removed.begin(), d.removed.end(),
                        std::back_inserter(next));
    ASSERT_EQ(next.size() + d.removed.size(), client.size());  // removed ⊆ held
    next.insert(next.end(), d.added.begin(), d.added.end());
    std::sort(next.begin(), next.end());
    client = next;
    std::vector<Arc> next_arcs;
    std::set_difference(client_arcs.begin(), client_arcs.end(), d.arcs_removed.begin(),
                        d.arcs_removed.end(), std::back_inserter(next_arcs));
    next_arcs.insert(next_arcs.end(), d.arcs_added.begin(), d.arcs_added.end());
    std::sort(next_arcs.begin(), next_arcs.end());
    client_arcs = next_arcs;

    const std::vector<PointId> truth = engine->BruteForce(e);
    ASSERT_EQ(client, truth);
    ASSERT_EQ(tracker.silhouette(), truth);
    const std::vector<Arc> arcs = engine->ConsensusArcs(truth, e);
    ASSERT_EQ(client_arcs, arcs);
    ASSERT_EQ(tracker.arcs(), arcs);
    EXPECT_LE(tracker.MemoryBytes(), 64 * 1024 + (truth.size() + arcs.size() * 2) * 4 * 2);
  }
  // A reset makes the next update a full resync.
  tracker.Reset();
  const Eigen::Vector3d e(0, 3, 1);
  const SilhouetteDelta d = tracker.Update(e);
  EXPECT_EQ(d.added, engine->BruteForce(e));
  EXPECT_TRUE(d.removed.empty());
}

// An orbit whose step cycles through sizes small and large relative to the point spacing (none
// a long jump), so that the tracker's cost model picks each path many times.
std::vector<Eigen::Vector3d> MixedStepOrbit(int count) {
  const Eigen::Vector3d axis = Eigen::Vector3d(0.3, 1, -0.2).normalized();
  const double steps_deg[] = {0.05, 0.1, 0.25, 3.5, 3.5, 3.5, 3.5, 1, 0.5, 3.5, 3.5, 0.1};
  std::vector<Eigen::Vector3d> eyes;
  double angle = 0;
  for (int i = 0; i < count; ++i) {
    angle += steps_deg[(i / 6) % 12] * kPi / 180;
    const double dist = 3 + std::sin(0.05 * i);  // 2 to 4 radii, slowly
    eyes.push_back(Eigen::AngleAxisd(angle, axis) * Eigen::Vector3d(dist, 0.4, 0));
  }
  return eyes;
}

TEST(SilhouetteTracker, ChoiceOfPathOnMixedStepsEqualsBruteForce) {
  const auto engine = MakeEngine(Bumpy(20000, 13), BoundaryMode::kAlwaysOn);
  for (bool arcs : {false, true}) {
    SilhouetteTracker tracker(engine, SilhouetteMethod::kSgs, 0, arcs);
    std::vector<PointId> client;
    const std::vector<Eigen::Vector3d> eyes = MixedStepOrbit(arcs ? 150 : 300);
    std::size_t long_jumps = 0;
    for (std::size_t i = 0; i < eyes.size(); ++i) {
      if (i > 0) long_jumps += engine->IsLongJump(eyes[i - 1], eyes[i]);
      const SilhouetteDelta d = tracker.Update(eyes[i]);
      std::vector<PointId> next;
      std::set_difference(client.begin(), client.end(), d.removed.begin(), d.removed.end(),
                          std::back_inserter(next));
      ASSERT_EQ(next.size() + d.removed.size(), client.size());
      next.insert(next.end(), d.added.begin(), d.added.end());
      std::sort(next.begin(), next.end());
      client = next;
      const std::vector<PointId> truth = engine->BruteForce(eyes[i]);
      ASSERT_EQ(client, truth) << "view " << i;
      ASSERT_EQ(tracker.silhouette(), truth) << "view " << i;
      if (arcs) {
        ASSERT_EQ(tracker.arcs(), engine->ConsensusArcs(truth, eyes[i])) << "view " << i;
      }
    }
    EXPECT_EQ(long_jumps, 0u);
    EXPECT_EQ(tracker.incremental_updates() + tracker.extractions(), eyes.size());
    // Both paths taken, and extraction also chosen by the cost model (not just the first view).
    EXPECT_GT(tracker.incremental_updates(), eyes.size() / 10) << "arcs " << arcs;
    EXPECT_GT(tracker.extractions(), eyes.size() / 10) << "arcs " << arcs;
  }
}

TEST(SilhouetteTracker, ThresholdMethodTracksThresholdSilhouette) {
  const Points points = Bumpy(3000, 5);
  const auto engine = MakeEngine(points, BoundaryMode::kAlwaysOn);
  SilhouetteTracker tracker(engine, SilhouetteMethod::kThreshold, 0.2, true);
  std::vector<PointId> client;
  for (const Eigen::Vector3d& e : Path(6, 60)) {
    const SilhouetteDelta d = tracker.Update(e);
    std::vector<PointId> next;
    std::set_difference(client.begin(), client.end(), d.removed.begin(), d.removed.end(),
                        std::back_inserter(next));
    next.insert(next.end(), d.added.begin(), d.added.end());
    std::sort(next.begin(), next.end());
    client = next;
    const std::vector<PointId> truth =
        ThresholdSilhouette(points, engine->umbrellas().normals, e, 0.2);
    ASSERT_EQ(client, truth);
    ASSERT_EQ(tracker.arcs(), MutualEdgeArcs(engine->umbrellas(), truth));
  }
}

TEST(SilhouetteTracker, ManyViewersShareOneEngineConcurrently) {
  const auto engine = MakeEngine(Bumpy(3000, 7), BoundaryMode::kAlwaysOn);
  std::vector<int> ok(2, 0);
  std::vector<std::thread> threads;
  for (int t = 0; t < 2; ++t) {
    threads.emplace_back([&, t] {
      SilhouetteTracker tracker(engine, SilhouetteMethod::kSgs, 0, t == 0);
      for (const Eigen::Vector3d& e : Path(10 + t, 80)) {
        tracker.Update(e);
        ok[t] += tracker.silhouette() == engine->BruteForce(e);
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(ok[0], 80);
  EXPECT_EQ(ok[1], 80);
}

TEST(SilhouetteEngine, RejectsBadInputWithoutChangingState) {
  const Points points = Bumpy(500, 9);
  const auto engine = MakeEngine(points, BoundaryMode::kAlwaysOn);
  EXPECT_THROW(engine->IsSilhouette(500, {1, 2, 3}), Error);
  EXPECT_THROW(engine->Extract({NAN, 0, 0}), Error);
  EXPECT_THROW(engine->Threshold({1, 2, 3}, 2.0), Error);
  EXPECT_THROW(SilhouetteTracker(nullptr, SilhouetteMethod::kSgs, 0, false), Error);
  EXPECT_THROW(SilhouetteTracker(engine, SilhouetteMethod::kThreshold, -0.1, false), Error);
  SilhouetteTracker tracker(engine, SilhouetteMethod::kSgs, 0, true);
  tracker.Update({3, 0, 0});
  const std::vector<PointId> held = tracker.silhouette();
  EXPECT_THROW(tracker.Update({INFINITY, 0, 0}), Error);
  EXPECT_EQ(tracker.silhouette(), held);
  const SilhouetteDelta d = tracker.Update({3, 0, 0});
  EXPECT_TRUE(d.added.empty() && d.removed.empty());
  // Umbrellas that do not match the cloud.
  KnnOptions k;
  Umbrellas u = BuildNaiveUmbrellas(points, ComputeKnn(points, k), 16, 1);
  Points fewer(points.begin(), points.end() - 1);
  try {
    SilhouetteEngine bad(fewer, u);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
  }
  Points with_nan = points;
  with_nan[7].x() = NAN;
  EXPECT_THROW(SilhouetteEngine(with_nan, u), Error);
}

TEST(SilhouetteEngine, CountsPointsWithoutUmbrellas) {
  Points points = Bumpy(800, 11);
  KnnOptions k;
  Umbrellas u = BuildNaiveUmbrellas(points, ComputeKnn(points, k), 16, 1);
  for (PointId p : {3u, 77u, 500u}) u.umbrella_count[p] = 0;
  const SilhouetteEngine engine(points, u);
  EXPECT_EQ(engine.points_without_umbrella(), 3u);
  for (const Eigen::Vector3d& e : Path(12, 50)) {
    const std::vector<PointId> s = engine.Extract(e);
    EXPECT_EQ(s, engine.BruteForce(e));
    for (PointId p : {3u, 77u, 500u}) EXPECT_FALSE(std::binary_search(s.begin(), s.end(), p));
  }
}

}  // namespace
}  // namespace ptsil
