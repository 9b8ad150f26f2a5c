#include "ptsil/silhouette.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <iterator>
#include <random>
#include <set>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "mesh_test_util.h"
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

using testing::CylinderMesh;
using testing::Includes;
using testing::MeshSilhouette;
using testing::Minus;
using testing::TorusMesh;
using testing::Tri;

constexpr BoundaryMode kModes[] = {BoundaryMode::kNone, BoundaryMode::kFrontFacing,
                                   BoundaryMode::kAlwaysOn};

Umbrellas Naive(const Points& points) {
  KnnOptions k;
  k.threads = 2;
  return BuildNaiveUmbrellas(points, ComputeKnn(points, k), 16, 2);
}

std::shared_ptr<const SilhouetteEngine> MakeEngine(const Points& points) {
  Umbrellas u = Naive(points);
  SilhouetteOptions o;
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
  const auto engine = MakeEngine(Bumpy(4000, 1));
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
  const auto engine = MakeEngine(Bumpy(4000, 3));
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
  const auto engine = MakeEngine(Bumpy(20000, 13));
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
  const auto engine = MakeEngine(points);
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
  const auto engine = MakeEngine(Bumpy(3000, 7));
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
  const auto engine = MakeEngine(points);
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

// ---------------------------------------------------------------------------------------------
// Boundary modes: one index, the boundary points added per view.

bool Has(const std::vector<PointId>& sorted, PointId p) {
  return std::binary_search(sorted.begin(), sorted.end(), p);
}

// held := (held \ removed) ∪ added, checking that the delta applies exactly.
template <typename T>
void ApplyDelta(std::vector<T>* held, const std::vector<T>& added, const std::vector<T>& removed) {
  std::vector<T> next;
  std::set_difference(held->begin(), held->end(), removed.begin(), removed.end(),
                      std::back_inserter(next));
  EXPECT_EQ(next.size() + removed.size(), held->size()) << "removes what is not held";
  const std::size_t kept = next.size();
  next.insert(next.end(), added.begin(), added.end());
  std::inplace_merge(next.begin(), next.begin() + kept, next.end());
  EXPECT_EQ(std::adjacent_find(next.begin(), next.end()), next.end()) << "adds what is held";
  *held = std::move(next);
}

// Eyes around a cloud: orbits of small and large steps at several distances (inside the bounding
// box too), random jumps, eyes on points and on the planes of faces. With `integer`, rounded to
// integers (for the exact mesh truth); plane eyes are then integer combinations.
std::vector<Eigen::Vector3d> BoundaryEyes(const Points& points, const Umbrellas& u,
                                          std::uint64_t seed, bool integer) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> unit(-1, 1);
  const Bounds b = ComputeBounds(points);
  const Eigen::Vector3d c = b.Center();
  const double s = b.Diagonal();
  auto dir = [&] { return Eigen::Vector3d(unit(rng), unit(rng), unit(rng) + 1e-3).normalized(); };
  std::uniform_int_distribution<std::size_t> pick(0, points.size() - 1);
  std::vector<Eigen::Vector3d> eyes;
  for (int segment = 0; segment < 12; ++segment) {
    const double step = (segment % 4 == 0 ? 5.0 : segment % 2 ? 0.3 : 1.5) * kPi / 180;
    const double radius = (segment % 3 == 0 ? 0.3 : segment % 3 == 1 ? 1.2 : 3) * s;
    const Eigen::Vector3d axis = dir(), start = axis.cross(dir()).normalized() * radius;
    for (int k = 0; k < 25; ++k) eyes.push_back(c + Eigen::AngleAxisd(k * step, axis) * start);
    eyes.push_back(c + (1 + 4 * std::abs(unit(rng))) * s * dir());  // a jump
    const PointId p = static_cast<PointId>(pick(rng));
    eyes.push_back(points[p]);      // on all of p's planes
    if (u.umbrella_count[p] > 0) {  // on one face plane of p
      const std::size_t w = u.first_umbrella[p];
      const Eigen::Vector3d& qa = points[u.ring[u.ring_begin[w]]];
      const Eigen::Vector3d& qb = points[u.ring[u.ring_begin[w] + 1]];
      eyes.push_back(points[p] + 2 * (qa - points[p]) + (qb - points[p]));
    }
  }
  if (integer) {
    for (Eigen::Vector3d& e : eyes) e = e.array().round().matrix();
  }
  return eyes;
}

// Every engine query under `mode` against BruteForceSilhouette(..., mode) (and the mesh truth
// when `mesh` is given) along `eyes`: Extract, Changes (exact entered/left; touched holds them and
// every point whose silhouette edges change), Candidates, and trackers with and without arcs over
// both their paths. Returns the boundary points whose status changed under kNone but not under
// `mode`, or under `mode` but not under kNone, summed over the steps.
std::size_t ExpectModeEqualsBruteForce(const std::shared_ptr<const SilhouetteEngine>& engine,
                                       const std::vector<Tri>* mesh,
                                       const std::vector<Eigen::Vector3d>& eyes,
                                       BoundaryMode mode) {
  const Points& points = engine->points();
  const Umbrellas& u = engine->umbrellas();
  const std::vector<PointId>& boundary = engine->boundary_points();
  SilhouetteTracker plain(engine, SilhouetteMethod::kSgs, 0, false, mode);
  SilhouetteTracker with_arcs(engine, SilhouetteMethod::kSgs, 0, true, mode);
  std::vector<PointId> held_plain, held, prev, prev_none;
  std::vector<Arc> held_arcs;
  std::size_t boundary_only = 0;
  std::vector<PointId> edges0, edges1;
  const bool failed_before = ::testing::Test::HasFailure();
  bool ever_nonempty = false;
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    const Eigen::Vector3d& e = eyes[i];
    const std::vector<PointId> now = engine->BruteForce(e, mode);
    const std::vector<PointId> now_none = engine->BruteForce(e, BoundaryMode::kNone);
    if (mesh != nullptr) {
      EXPECT_EQ(now, MeshSilhouette(points, *mesh, e, mode)) << "view " << i;
    }
    EXPECT_EQ(engine->Extract(e, mode), now) << "view " << i;
    for (PointId p = static_cast<PointId>(i % 29); p < points.size(); p += 29) {
      EXPECT_EQ(engine->IsSilhouette(p, e, mode), Has(now, p));
    }
    if (i > 0) {
      std::vector<PointId> entered, left, touched;
      std::size_t work = 0;
      engine->Changes(eyes[i - 1], e, mode, &entered, &left, &touched, &work);
      EXPECT_EQ(entered, Minus(now, prev)) << "view " << i;
      EXPECT_EQ(left, Minus(prev, now)) << "view " << i;
      EXPECT_GT(work, 0u);
      std::vector<PointId> none_entered, none_left;
      engine->Changes(eyes[i - 1], e, BoundaryMode::kNone, &none_entered, &none_left);
      EXPECT_EQ(none_entered, Minus(now_none, prev_none)) << "view " << i;
      EXPECT_TRUE(Includes(touched, entered) && Includes(touched, left)) << "view " << i;
      const std::vector<PointId> candidates = engine->Candidates(eyes[i - 1], e, mode);
      EXPECT_TRUE(Includes(candidates, entered) && Includes(candidates, left)) << "view " << i;
      if (i % 7 == 0) {  // untouched points keep their silhouette edges under the mode
        for (PointId p = 0; p < points.size(); ++p) {
          if (Has(touched, p)) continue;
          SilhouetteEdges(points, u, p, eyes[i - 1], mode, &edges0);
          SilhouetteEdges(points, u, p, e, mode, &edges1);
          EXPECT_EQ(edges0, edges1) << "point " << p << " view " << i;
        }
      }
      for (PointId b : boundary) {
        const bool none_changed = Has(prev_none, b) != Has(now_none, b);
        boundary_only += none_changed != (Has(prev, b) != Has(now, b));
      }
    }
    const SilhouetteDelta d0 = plain.Update(e);
    ApplyDelta(&held_plain, d0.added, d0.removed);
    EXPECT_EQ(held_plain, now) << "view " << i;
    EXPECT_EQ(plain.silhouette(), now) << "view " << i;
    const SilhouetteDelta d1 = with_arcs.Update(e);
    ApplyDelta(&held, d1.added, d1.removed);
    ApplyDelta(&held_arcs, d1.arcs_added, d1.arcs_removed);
    const std::vector<Arc> arcs = engine->ConsensusArcs(now, e, mode);
    EXPECT_EQ(held, now) << "view " << i;
    EXPECT_EQ(held_arcs, arcs) << "view " << i;
    EXPECT_EQ(with_arcs.arcs(), arcs) << "view " << i;
    if (::testing::Test::HasFailure() && !failed_before) return boundary_only;
    ever_nonempty |= !now.empty();
    prev = now;
    prev_none = now_none;
  }
  // Both paths, many times (an empty silhouette is always extracted: nothing to update).
  for (const SilhouetteTracker* t : {&plain, &with_arcs}) {
    if (!ever_nonempty) break;
    EXPECT_GE(t->incremental_updates(), 5u);
    EXPECT_GE(t->extractions(), 5u);
  }
  return boundary_only;
}

// The boundary points of a mesh: ends of edges that have one face.
std::vector<PointId> MeshBoundary(const std::vector<Tri>& triangles) {
  std::set<std::pair<PointId, PointId>> directed;
  for (const Tri& t : triangles) {
    for (int c = 0; c < 3; ++c) directed.insert({t[c], t[(c + 1) % 3]});
  }
  std::vector<PointId> out;
  for (const auto& [a, b] : directed) {
    if (!directed.count({b, a})) out.insert(out.end(), {a, b});
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

TEST(SilhouetteEngine, OpenCylinderSeenAlongItsAxisAndFromTheSide) {
  constexpr int kRing = 48, kRows = 6;
  for (bool inward : {false, true}) {
    Points points;
    std::vector<Tri> triangles;
    CylinderMesh(kRing, kRows, inward, &points, &triangles);
    const auto engine =
        std::make_shared<SilhouetteEngine>(points, UmbrellasFromMesh(points, triangles));
    std::vector<PointId> rims;
    for (PointId i = 0; i < kRing; ++i) rims.push_back(i);
    for (PointId i = 0; i < kRing; ++i) rims.push_back(kRows * kRing + i);
    ASSERT_EQ(engine->boundary_points(), rims);
    // On the axis (far above, far below, inside): every face is seen from inside the prism, so
    // all are back-facing (outward faces) or all front-facing (inward): no contour generator;
    // always-on is the two rims, front-facing the rims exactly when the faces are inward.
    for (const Eigen::Vector3d& eye :
         {Eigen::Vector3d(0, 0, 1e7), Eigen::Vector3d(0, 0, -1e7), Eigen::Vector3d(0, 0, 9000)}) {
      for (BoundaryMode mode : kModes) {
        const std::vector<PointId> expected =
            mode == BoundaryMode::kAlwaysOn || (mode == BoundaryMode::kFrontFacing && inward)
                ? rims
                : std::vector<PointId>{};
        EXPECT_EQ(engine->Extract(eye, mode), expected) << static_cast<int>(mode);
        EXPECT_EQ(engine->BruteForce(eye, mode), expected) << static_cast<int>(mode);
      }
    }
    // Far along +y: the contour generator is the two vertical lines at x = ±r (vertices 0 and
    // 24 of every ring, where the face normals' y components change sign); front-facing adds the
    // rim vertices with a rim face whose normal points to +y (outward) or −y (inward).
    const Eigen::Vector3d side(0, 1e7, 12000);
    std::vector<PointId> contour, front;
    for (PointId k = 0; k <= kRows; ++k) contour.insert(contour.end(), {k * kRing, k * kRing + 24});
    std::sort(contour.begin(), contour.end());
    for (PointId p : rims) {
      const int i = static_cast<int>(p % kRing);
      const double a0 = (i - 0.5) * 2 * kPi / kRing, a1 = (i + 0.5) * 2 * kPi / kRing;
      const double sign = inward ? -1 : 1;
      if (sign * std::sin(a0) > 0 || sign * std::sin(a1) > 0) front.push_back(p);
    }
    std::vector<PointId> contour_and_front, contour_and_rims;
    std::set_union(contour.begin(), contour.end(), front.begin(), front.end(),
                   std::back_inserter(contour_and_front));
    std::set_union(contour.begin(), contour.end(), rims.begin(), rims.end(),
                   std::back_inserter(contour_and_rims));
    EXPECT_EQ(engine->Extract(side), contour);
    EXPECT_EQ(engine->Extract(side, BoundaryMode::kFrontFacing), contour_and_front);
    EXPECT_EQ(engine->Extract(side, BoundaryMode::kAlwaysOn), contour_and_rims);
    EXPECT_EQ(front.size(), 2u * 25);  // half of each rim and one more
  }
}

TEST(SilhouetteEngine, EveryBoundaryModeEqualsBruteForceOnMeshesWithBoundaries) {
  struct Case {
    const char* name;
    Points points;
    std::vector<Tri> triangles;
  };
  std::vector<Case> cases(3);
  cases[0].name = "half torus";
  TorusMesh(48, 24, true, &cases[0].points, &cases[0].triangles);
  cases[1].name = "cylinder";
  CylinderMesh(40, 8, false, &cases[1].points, &cases[1].triangles);
  cases[2].name = "inward cylinder";
  CylinderMesh(40, 8, true, &cases[2].points, &cases[2].triangles);
  std::uint64_t seed = 30;
  for (const Case& c : cases) {
    const auto engine =
        std::make_shared<SilhouetteEngine>(c.points, UmbrellasFromMesh(c.points, c.triangles));
    EXPECT_EQ(engine->boundary_points(), MeshBoundary(c.triangles)) << c.name;
    const std::vector<Eigen::Vector3d> eyes =
        BoundaryEyes(c.points, engine->umbrellas(), seed++, /*integer=*/true);
    for (BoundaryMode mode : kModes) {
      SCOPED_TRACE(std::string(c.name) + ", mode " + std::to_string(static_cast<int>(mode)));
      const std::size_t boundary_only =
          ExpectModeEqualsBruteForce(engine, &c.triangles, eyes, mode);
      // The steps where B's status under the mode and under kNone differ are exercised.
      if (mode == BoundaryMode::kNone) {
        EXPECT_EQ(boundary_only, 0u);
      } else {
        EXPECT_GT(boundary_only, 0u);
      }
    }
  }
}

TEST(SilhouetteEngine, EveryBoundaryModeEqualsBruteForceOnNaiveOpenClouds) {
  std::mt19937_64 rng(21);
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> unit(-1, 1);
  Points hemisphere, disk;
  while (hemisphere.size() < 3000) {
    const Eigen::Vector3d d = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    if (d.z() > 0) hemisphere.push_back(d);
  }
  while (disk.size() < 2000) {  // planar: the contour generator is empty, only B moves
    const double x = unit(rng), y = unit(rng);
    if (x * x + y * y <= 1) disk.emplace_back(x, y, 0.25);
  }
  std::uint64_t seed = 40;
  for (const Points* points : {&hemisphere, &disk}) {
    const auto engine = MakeEngine(*points);
    EXPECT_GT(engine->boundary_points().size(), 20u);
    const std::vector<Eigen::Vector3d> eyes =
        BoundaryEyes(*points, engine->umbrellas(), seed++, /*integer=*/false);
    for (BoundaryMode mode : kModes) {
      SCOPED_TRACE(std::string(points == &disk ? "disk" : "hemisphere") + ", mode " +
                   std::to_string(static_cast<int>(mode)));
      const std::size_t boundary_only = ExpectModeEqualsBruteForce(engine, nullptr, eyes, mode);
      if (mode == BoundaryMode::kFrontFacing) {
        EXPECT_GT(boundary_only, 0u);
      }
    }
    if (points == &disk) {
      for (const Eigen::Vector3d& e : eyes) EXPECT_TRUE(engine->Extract(e).empty());
    }
  }
}

}  // namespace
}  // namespace ptsil
