// Silhouette benchmark (issue 3, item 7): Hough index build time and size, full extraction,
// incremental updates for orbit steps and random jumps, against brute force and normal
// thresholding measured in the same run. A program that prints a table, not a test.
//
//   ptsil-bench-silhouette [--n 1000000] [--shape sphere] [--uniform] [--naive] [--threads 0]
//                          [--leaf 8] [--cache FILE] [--boundary none|front|always]
//
// The index rows are the contour generator (BoundaryMode::kNone, what the index answers); the
// tracker rows use --boundary (default none), which the engine adds over the boundary points.
//
// --cache keeps the sampled cloud and its umbrellas in a snapshot file (written when missing), so
// repeated runs skip the sampling, which dominates the set-up at 10^6 points.
//
// Brute force is timed twice: in input order and in spatial (Morton) order, which is kinder to
// the caches; ratios are against the faster of the two.

#include <Eigen/Geometry>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <string>
#include <vector>

#include "ptsil/error.h"
#include "ptsil/hough_octree.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/parallel.h"
#include "ptsil/sgs.h"
#include "ptsil/silhouette.h"
#include "ptsil/snapshot.h"
#include "ptsil/synthetic.h"
#include "ptsil/threshold.h"
#include "ptsil/umbrella.h"

namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

double Quantile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  if (v.empty()) return 0;
  const double pos = q * (v.size() - 1);
  const std::size_t i = static_cast<std::size_t>(pos);
  return i + 1 < v.size() ? v[i] + (pos - i) * (v[i + 1] - v[i]) : v[i];
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t n = 1000000;
  std::string shape = "sphere", cache;
  bool naive = false, uniform = false;
  int threads = 0, leaf = 8;
  ptsil::BoundaryMode tracker_mode = ptsil::BoundaryMode::kNone;
  const char* tracker_mode_name = "none";
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--n") && i + 1 < argc) {
      n = std::strtoull(argv[++i], nullptr, 10);
    } else if (!std::strcmp(argv[i], "--shape") && i + 1 < argc) {
      shape = argv[++i];
    } else if (!std::strcmp(argv[i], "--uniform")) {
      uniform = true;
    } else if (!std::strcmp(argv[i], "--naive")) {
      naive = true;
    } else if (!std::strcmp(argv[i], "--leaf") && i + 1 < argc) {
      leaf = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--cache") && i + 1 < argc) {
      cache = argv[++i];
    } else if (!std::strcmp(argv[i], "--threads") && i + 1 < argc) {
      threads = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--boundary") && i + 1 < argc &&
               (!std::strcmp(argv[i + 1], "none") || !std::strcmp(argv[i + 1], "front") ||
                !std::strcmp(argv[i + 1], "always"))) {
      tracker_mode_name = argv[++i];
      tracker_mode = !std::strcmp(argv[i], "none")    ? ptsil::BoundaryMode::kNone
                     : !std::strcmp(argv[i], "front") ? ptsil::BoundaryMode::kFrontFacing
                                                      : ptsil::BoundaryMode::kAlwaysOn;
    } else {
      std::fprintf(
          stderr,
          "usage: %s [--n N] [--shape NAME] [--uniform] [--naive] [--threads T] [--leaf L] "
          "[--cache FILE] [--boundary none|front|always]\n",
          argv[0]);
      return 2;
    }
  }
  using namespace ptsil;
  SyntheticOptions so;
  so.n = n;
  so.sampling = uniform ? Sampling::kUniform : Sampling::kBlueNoise;
  auto t0 = Clock::now();
  Snapshot snap;
  bool cached = false;
  if (!cache.empty()) {
    try {
      snap = ReadSnapshot(cache);
      cached = snap.has_umbrellas;
    } catch (const Error&) {
    }
  }
  if (!cached) snap.points = MakeShape(shape, so).points;
  auto t1 = Clock::now();
  KnnOptions ko;
  ko.threads = threads;
  const KnnGraph knn = ComputeKnn(snap.points, ko);
  auto t2 = Clock::now();
  UmbrellaOptions uo;
  uo.threads = threads;
  if (!cached) {
    snap.umbrellas = naive ? BuildNaiveUmbrellas(snap.points, knn, 16, threads)
                           : BuildUmbrellas(snap.points, knn, uo);
    snap.has_umbrellas = true;
    if (!cache.empty()) WriteSnapshot(cache, snap);
  }
  const Umbrellas& umbrellas = snap.umbrellas;
  auto t3 = Clock::now();
  std::printf(
      "%s, %zu points (%s samples), %s umbrellas%s; sampling %.0f ms, kNN %.0f ms, "
      "umbrellas %.0f ms\n",
      shape.c_str(), snap.points.size(), uniform ? "uniform" : "blue-noise", naive ? "naive" : "§4",
      cached ? " (cached)" : "", Ms(t0, t1), Ms(t1, t2), Ms(t2, t3));

  const Points& points = snap.points;
  HoughOctreeOptions ho;
  ho.threads = threads;
  ho.leaf_size = leaf;
  auto b0 = Clock::now();
  const HoughOctree index(points, umbrellas, ho);
  auto b1 = Clock::now();
  const double build_ms = Ms(b0, b1);
  const double bytes_per_point = static_cast<double>(index.MemoryBytes()) / points.size();
  const HoughOctreeStats& st = index.stats();

  const Bounds bounds = ComputeBounds(points);
  const Eigen::Vector3d centre = bounds.Center();
  const double radius = 0.5 * bounds.Diagonal();
  std::mt19937_64 rng(1);
  std::normal_distribution<double> g;
  auto random_dir = [&] { return Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized(); };
  const BoundaryMode mode = BoundaryMode::kNone;  // the index's

  // Full extraction, brute force and thresholding (single thread each, as a viewer gets).
  std::vector<double> extract_ms, brute_input_ms, brute_ms, thr_ms;
  std::size_t silhouette_size = 0;
  for (int k = 0; k < 7; ++k) {
    const Eigen::Vector3d e = centre + 3 * radius * random_dir();
    auto a = Clock::now();
    const std::vector<PointId> s = index.Extract(e);
    auto b = Clock::now();
    const std::vector<PointId> r = BruteForceSilhouette(points, umbrellas, e, mode, 1);
    auto c0 = Clock::now();
    std::vector<PointId> spatial;
    for (PointId p : knn.spatial_order) {
      if (IsSgsSilhouette(points, umbrellas, p, e, mode)) spatial.push_back(p);
    }
    std::sort(spatial.begin(), spatial.end());
    auto c = Clock::now();
    const std::vector<PointId> t = ThresholdSilhouette(points, umbrellas.normals, e, 0.05, 1);
    auto d = Clock::now();
    if (s != r || spatial != r) {
      std::fprintf(stderr, "extraction differs from brute force\n");
      return 1;
    }
    silhouette_size += s.size();
    extract_ms.push_back(Ms(a, b));
    brute_input_ms.push_back(Ms(b, c0));
    brute_ms.push_back(Ms(c0, c));
    thr_ms.push_back(Ms(c, d));
  }
  if (Quantile(brute_input_ms, 0.5) < Quantile(brute_ms, 0.5)) std::swap(brute_input_ms, brute_ms);
  const double brute = Quantile(brute_ms, 0.5);

  struct Line {
    std::string what;
    double median, p99;
    double changed;
  };
  std::vector<Line> lines;
  for (double step : {0.25, 1.0, 5.0}) {
    const Eigen::Vector3d axis = random_dir();
    const Eigen::Vector3d start = axis.cross(random_dir()).normalized() * 3 * radius;
    std::vector<double> ms;
    double changed = 0;
    Eigen::Vector3d prev = centre + start;
    std::vector<PointId> held = index.Extract(prev);
    for (int k = 1; k <= 400; ++k) {
      const Eigen::Vector3d e = centre + Eigen::AngleAxisd(k * step * kPi / 180, axis) * start;
      auto a = Clock::now();
      const HoughChange change = index.Update(prev, e);
      auto b = Clock::now();
      ms.push_back(Ms(a, b));
      changed += change.entered.size() + change.left.size();
      if (k % 100 == 0) {  // spot check against brute force
        std::vector<PointId> next;
        std::set_difference(held.begin(), held.end(), change.left.begin(), change.left.end(),
                            std::back_inserter(next));
        next.insert(next.end(), change.entered.begin(), change.entered.end());
        std::sort(next.begin(), next.end());
        if (next != BruteForceSilhouette(points, umbrellas, e, mode, 0)) {
          std::fprintf(stderr, "incremental update differs from brute force\n");
          return 1;
        }
      }
      held = index.Extract(e);  // untimed: keeps the spot check independent of earlier steps
      prev = e;
    }
    char what[64];
    std::snprintf(what, sizeof what, "update, orbit step %.2f deg", step);
    lines.push_back({what, Quantile(ms, 0.5), Quantile(ms, 0.99), changed / 400});
  }
  {
    std::vector<double> ms;
    double changed = 0;
    Eigen::Vector3d prev = centre + 3 * radius * random_dir();
    for (int k = 0; k < 100; ++k) {
      const Eigen::Vector3d e = centre + (1.5 + 6 * std::abs(g(rng))) * radius * random_dir();
      auto a = Clock::now();
      const HoughChange change = index.Update(prev, e);
      auto b = Clock::now();
      ms.push_back(Ms(a, b));
      changed += change.entered.size() + change.left.size();
      prev = e;
    }
    lines.push_back({"update, random jump", Quantile(ms, 0.5), Quantile(ms, 0.99), changed / 100});
  }
  // The tracker on top (what a stream pays: index update or re-extraction for long jumps, plus
  // merging its sorted set).
  {
    SilhouetteOptions eo;
    eo.threads = threads;
    auto e0 = Clock::now();
    auto engine = std::make_shared<SilhouetteEngine>(points, umbrellas, eo);
    std::printf(
        "engine: build %.0f ms, index and boundary faces %.1f bytes/point, %zu boundary points; "
        "tracker rows with --boundary %s\n",
        Ms(e0, Clock::now()), static_cast<double>(engine->IndexBytes()) / points.size(),
        engine->boundary_points().size(), tracker_mode_name);
    struct Orbit {
      double step, dist;  // step in degrees (-1: random jumps), eye distance in radii
    };
    for (const Orbit o : {Orbit{0.1, 3}, Orbit{0.25, 3}, Orbit{1, 3}, Orbit{5, 3}, Orbit{0.25, 2},
                          Orbit{1, 2}, Orbit{0.25, 4}, Orbit{1, 4}, Orbit{-1, 0}}) {
      SilhouetteTracker tracker(engine, SilhouetteMethod::kSgs, 0, false, tracker_mode);
      const Eigen::Vector3d axis = random_dir();
      const Eigen::Vector3d start = axis.cross(random_dir()).normalized() * o.dist * radius;
      tracker.Update(centre + start);
      std::vector<double> ms;
      Eigen::Vector3d e;
      for (int k = 1; k <= 200; ++k) {
        e = o.step > 0
                ? Eigen::Vector3d(centre + Eigen::AngleAxisd(k * o.step * kPi / 180, axis) * start)
                : Eigen::Vector3d(centre + (1.5 + 6 * std::abs(g(rng))) * radius * random_dir());
        auto a = Clock::now();
        tracker.Update(e);
        auto b = Clock::now();
        ms.push_back(Ms(a, b));
      }
      if (tracker.silhouette() != BruteForceSilhouette(points, umbrellas, e, tracker_mode, 0)) {
        std::fprintf(stderr, "tracker differs from brute force\n");
        return 1;
      }
      char what[64];
      if (o.step > 0) {
        std::snprintf(what, sizeof what, "tracker, orbit %.2f deg, %.0f r", o.step, o.dist);
      } else {
        std::snprintf(what, sizeof what, "tracker, random jump");
      }
      lines.push_back({what, Quantile(ms, 0.5), Quantile(ms, 0.99), 0});
      std::printf("%s: %zu incremental updates, %zu extractions\n", what,
                  tracker.incremental_updates(), tracker.extractions());
      if (o.step == 1.0 && o.dist == 3) {
        std::printf("tracker memory at 1 deg: %zu bytes (silhouette %zu ids)\n",
                    tracker.MemoryBytes(), tracker.silhouette().size());
      }
    }
  }

  std::printf(
      "\nHough index: build %.0f ms (%d threads), %.1f bytes/point (%zu groups, %zu face "
      "duals, %zu nodes; %zu always exact, %zu exact on visit)\n",
      build_ms, ResolveThreads(threads), bytes_per_point, st.groups, st.faces, st.nodes,
      st.always_exact, st.exact_on_visit);
  std::printf("mean silhouette size %.0f points\n\n", silhouette_size / 7.0);
  std::printf("%-30s %12s %12s %14s %16s\n", "operation (1 thread)", "median ms", "p99 ms",
              "changed ids", "x brute force");
  std::printf("%-30s %12.3f %12.3f %14s %16.1f\n", "brute force, slower order",
              Quantile(brute_input_ms, 0.5), Quantile(brute_input_ms, 0.99), "",
              brute / Quantile(brute_input_ms, 0.5));
  std::printf("%-30s %12.3f %12.3f %14s %16s\n", "brute force, faster order", brute,
              Quantile(brute_ms, 0.99), "", "1.0");
  std::printf("%-30s %12.3f %12.3f %14s %16.1f\n", "normal thresholding", Quantile(thr_ms, 0.5),
              Quantile(thr_ms, 0.99), "", brute / Quantile(thr_ms, 0.5));
  std::printf("%-30s %12.3f %12.3f %14s %16.1f\n", "full extraction (index)",
              Quantile(extract_ms, 0.5), Quantile(extract_ms, 0.99), "",
              brute / Quantile(extract_ms, 0.5));
  for (const Line& l : lines) {
    std::printf("%-30s %12.3f %12.3f %14.0f %16.1f\n", l.what.c_str(), l.median, l.p99, l.changed,
                brute / l.median);
  }
  const double one = lines[1].median;
  std::printf(
      "\ntargets: 1 deg step >= 50x brute force: %.1fx %s; <= 0.5 ms median: %.3f ms %s; "
      "index <= 150 B/point: %.1f %s\n",
      brute / one, brute / one >= 50 ? "MET" : "NOT MET", one, one <= 0.5 ? "MET" : "NOT MET",
      bytes_per_point, bytes_per_point <= 150 ? "MET" : "NOT MET");
  return 0;
}
