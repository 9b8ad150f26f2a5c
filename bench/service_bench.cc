// Service benchmark (a program, not a test): an in-process ptsil server on 127.0.0.1 and the C++
// client over real loopback gRPC.
//   1. Ingest throughput of N points (default 10^6): client Ingest until the server acknowledges
//      (points received, validated and fsync'd), against the same bytes written locally as a
//      snapshot (the disk's share) in the same run.
//   2. One stream's per-view round trip on the demo and on the N-point cloud: client-measured
//      latency p50/p99 and server compute time, against a unary GetSilhouette of the full set at
//      the same views (what a stream saves by sending deltas).
// Usage: ptsil-bench-service [--points N] [--views V] [--threads T]

#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <spdlog/spdlog.h>

#include "ptsil/client.h"
#include "ptsil/snapshot.h"
#include "ptsil/synthetic.h"
#include "server.h"

namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

double Percentile(std::vector<double> v, double f) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i =
      std::min(v.size() - 1, static_cast<std::size_t>(std::ceil(f * v.size())) - 1);
  return v[i];
}

struct StreamFigures {
  double mean_size = 0;
  std::vector<double> latency, server, unary;
};

StreamFigures MeasureStream(ptsil::Client& client, const std::string& dataset,
                            const Eigen::Vector3d& center, double radius, int views) {
  StreamFigures f;
  auto stream = client.OpenViewStream(dataset);
  std::vector<Eigen::Vector3d> eyes;
  for (int i = 0; i < views; ++i) {
    const double a = 2 * ptsil::kPi * i / views;  // 1.8° steps for 200 views: a smooth orbit
    const double el = 0.5 + 0.35 * std::sin(2 * a);
    eyes.push_back(center + radius * Eigen::Vector3d(std::cos(el) * std::cos(a),
                                                     std::cos(el) * std::sin(a), std::sin(el)));
  }
  double size_sum = 0;
  for (int i = 0; i < views; ++i) {
    const auto t0 = Clock::now();
    const auto delta = stream->Update(eyes[i], i);
    const double ms = Ms(Clock::now() - t0);
    if (i > 0) {  // the first view sends the whole set; steady state is what matters
      f.latency.push_back(ms);
      f.server.push_back(delta.server_ms());
    }
    size_sum += delta.size();
  }
  stream->Close();
  f.mean_size = size_sum / views;
  for (int i = 1; i < views; i += 4) {
    const auto t0 = Clock::now();
    client.GetSilhouette(dataset, eyes[i]);
    f.unary.push_back(Ms(Clock::now() - t0));
  }
  return f;
}

ptsil::v1::Dataset WaitReady(ptsil::Client& client, const std::string& name) {
  const auto d = client.Watch(name);
  if (d.state() != ptsil::v1::DATASET_STATE_READY) {
    std::fprintf(stderr, "dataset %s is not READY: %s\n", name.c_str(), d.failure_reason().c_str());
    std::exit(1);
  }
  return d;
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t n = 1000000;
  int views = 200, threads = 0;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i];
    if (a == "--points")
      n = std::strtoull(argv[i + 1], nullptr, 10);
    else if (a == "--views")
      views = std::atoi(argv[i + 1]);
    else if (a == "--threads")
      threads = std::atoi(argv[i + 1]);
    else {
      std::fprintf(stderr, "usage: %s [--points N] [--views V] [--threads T]\n", argv[0]);
      return 2;
    }
  }
  spdlog::set_level(spdlog::level::warn);
  const std::string dir = std::filesystem::temp_directory_path().string() +
                          "/ptsil-bench-service-" + std::to_string(::getpid());
  std::filesystem::remove_all(dir);

  ptsil::server::ServerOptions options;
  options.listen = "127.0.0.1:0";
  options.data_dir = dir;
  options.threads = threads;
  ptsil::server::Server server(options);
  server.Start();
  ptsil::Client client("127.0.0.1:" + std::to_string(server.port()));

  // The cloud: uniform samples of the unit sphere (cheap to make at any size).
  ptsil::SyntheticOptions so;
  so.n = n;
  so.sampling = ptsil::Sampling::kUniform;
  const ptsil::Points points = ptsil::MakeSphere(so).points;
  const double mb = points.size() * 24.0 / 1e6;

  // 1. Ingest: three uploads, best and median; baseline: the same bytes as a local snapshot.
  std::vector<double> ingest_s, upload_s;
  for (int r = 0; r < 3; ++r) {
    const std::string name = "sphere" + std::to_string(r);
    const auto t0 = Clock::now();
    Clock::time_point sent;
    client.Ingest(name, points, {}, [&](double f) {
      if (f >= 1) sent = Clock::now();  // the last chunk was accepted by the transport
    });
    ingest_s.push_back(Ms(Clock::now() - t0) / 1000);
    upload_s.push_back(Ms(sent - t0) / 1000);
    if (r < 2) client.DeleteDataset(name);  // cancels its preprocessing at once
  }
  ptsil::Snapshot local;
  local.name = "local";
  local.points = points;
  const auto w0 = Clock::now();
  ptsil::WriteSnapshot(dir + "/baseline.snap.bench", local);
  const double write_s = Ms(Clock::now() - w0) / 1000;
  std::filesystem::remove(dir + "/baseline.snap.bench");

  std::printf("\ningest of %zu points (%.1f MB of float64 xyz) over loopback, ack after fsync\n",
              points.size(), mb);
  std::printf("%-34s %10s %10s\n", "", "seconds", "MB/s");
  std::printf("%-34s %10.3f %10.1f\n", "Ingest (best of 3)",
              *std::min_element(ingest_s.begin(), ingest_s.end()),
              mb / *std::min_element(ingest_s.begin(), ingest_s.end()));
  std::printf("%-34s %10.3f %10.1f\n", "Ingest (median of 3)", Percentile(ingest_s, 0.5),
              mb / Percentile(ingest_s, 0.5));
  std::printf("%-34s %10.3f %10.1f\n", "  of which upload (best of 3)",
              *std::min_element(upload_s.begin(), upload_s.end()),
              mb / *std::min_element(upload_s.begin(), upload_s.end()));
  std::printf("%-34s %10.3f %10.1f\n", "baseline: local snapshot write", write_s, mb / write_s);
  std::printf("%-34s %10.2f\n", "ratio ingest / local write (best)",
              *std::min_element(ingest_s.begin(), ingest_s.end()) / write_s);

  const auto big = WaitReady(client, "sphere2");
  std::printf("\npreprocessing of %zu points on the server: %.1f s\n", points.size(),
              big.stats().preprocessing_seconds());

  // 2. Streams.
  const auto demo = WaitReady(client, "demo");
  const auto& lo = demo.stats().bounds_min();
  const auto& hi = demo.stats().bounds_max();
  const Eigen::Vector3d demo_center(0.5 * (lo.x() + hi.x()), 0.5 * (lo.y() + hi.y()),
                                    0.5 * (lo.z() + hi.z()));
  struct Row {
    std::string name;
    std::size_t points;
    StreamFigures f;
  };
  std::vector<Row> rows;
  rows.push_back(
      {"demo", demo.stats().points(), MeasureStream(client, "demo", demo_center, 3.5, views)});
  rows.push_back({"sphere " + std::to_string(points.size()), points.size(),
                  MeasureStream(client, "sphere2", Eigen::Vector3d::Zero(), 3.0, views)});
  std::printf("\none stream, %d views on an orbit (first view excluded), times in ms\n", views);
  std::printf("%-16s %9s %9s %9s %9s %9s %9s %11s\n", "dataset", "points", "mean |S|", "rtt p50",
              "rtt p99", "srv p50", "srv p99", "unary p50");
  for (const auto& r : rows) {
    std::printf("%-16s %9zu %9.0f %9.3f %9.3f %9.3f %9.3f %11.3f\n", r.name.c_str(), r.points,
                r.f.mean_size, Percentile(r.f.latency, 0.5), Percentile(r.f.latency, 0.99),
                Percentile(r.f.server, 0.5), Percentile(r.f.server, 0.99),
                Percentile(r.f.unary, 0.5));
  }
  std::printf(
      "(unary = GetSilhouette of the full set at the same views: the baseline a stream's "
      "deltas improve on)\n");
  server.Shutdown();
  std::filesystem::remove_all(dir);
  return 0;
}
