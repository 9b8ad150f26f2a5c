#pragma once

// Shared by the service tests: an in-process ptsil server on 127.0.0.1 with a free port and its
// own data directory, and the independent truth (the core engine built locally from the same
// points, answering by brute force).

#include <unistd.h>

#include <chrono>
#include <cmath>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "ptsil/client.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/knn.h"
#include "ptsil/silhouette.h"
#include "ptsil/synthetic.h"
#include "ptsil/umbrella.h"
#include "ptsil/v1/ptsil.grpc.pb.h"
#include "server.h"

namespace ptsil::testing {

/// A fresh directory under the test temp dir, removed by the destructor.
class TempDir {
 public:
  explicit TempDir(const std::string& leaf) {
    static int counter = 0;
    path_ = ::testing::TempDir() + "/ptsil_service_" + std::to_string(::getpid()) + "_" +
            std::to_string(counter++) + "_" + leaf;
    std::filesystem::remove_all(path_);
    std::filesystem::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

/// The gRPC status code that `f` throws as a ClientError, or 0 (OK) if it returns.
inline int CodeOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ClientError& e) {
    return e.code();
  }
  return 0;
}

/// The message of the ClientError that `f` throws, or "" if it returns.
inline std::string MessageOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ClientError& e) {
    return e.what();
  }
  return "";
}

/// Options for a small, quick test server: no demo, 2 threads, the given data directory.
inline server::ServerOptions TestOptions(const std::string& data_dir) {
  server::ServerOptions o;
  o.listen = "127.0.0.1:0";
  o.data_dir = data_dir;
  o.demo = false;
  o.threads = 2;
  return o;
}

/// A started in-process server and a client connected to it.
struct TestServer {
  explicit TestServer(server::ServerOptions options)
      : server(std::make_unique<server::Server>(std::move(options))) {
    server->Start();
    target = "127.0.0.1:" + std::to_string(server->port());
    client = std::make_unique<Client>(target);
  }
  std::unique_ptr<server::Server> server;
  std::string target;
  std::unique_ptr<Client> client;
};

/// A small closed surface with curved parts (a torus), deterministic.
inline Points SmallTorus(std::size_t n = 2500, std::uint64_t seed = 3) {
  SyntheticOptions o;
  o.n = n;
  o.seed = seed;
  return MakeTorus(o).points;
}

/// n points on a Fibonacci sphere of radius 1: a big cloud made fast.
inline Points FibonacciSphere(std::size_t n) {
  Points points(n);
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, r = std::sqrt(1 - z * z);
    points[i] = Eigen::Vector3d(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  return points;
}

/// The truth: the core engine built here, from the same points and options.
inline std::shared_ptr<const SilhouetteEngine> LocalEngine(const Points& points,
                                                           UmbrellaOptions options = {}) {
  KnnOptions k;
  k.k = options.k;
  const KnnGraph knn = ComputeKnn(points, k);
  Umbrellas u = BuildUmbrellas(points, knn, options);
  return std::make_shared<const SilhouetteEngine>(points, std::move(u));
}

/// What a server makes of `points` ingested with parameters.jet_smoothing = rounds (default
/// parameters otherwise): core's JetSmooth of them, on which the umbrellas are built.
inline Points LocalSmoothed(const Points& points, int rounds) {
  UmbrellaOptions o;
  o.jet_smoothing = rounds;
  JetSmoothingOptions jo;
  jo.iterations = rounds;
  return JetSmooth(points, o, jo);
}

/// Eyes on a tilted orbit of radius `r` around the origin, plus a close one and a far one.
inline std::vector<Eigen::Vector3d> OrbitEyes(int count, double r = 3.0) {
  std::vector<Eigen::Vector3d> eyes;
  for (int i = 0; i < count; ++i) {
    const double a = 2 * kPi * i / count;
    eyes.emplace_back(r * std::cos(a), r * std::sin(a), 0.8 * r * std::sin(3 * a));
  }
  eyes.emplace_back(0.3, 0.2, 1.5);
  eyes.emplace_back(40, -25, 10);
  return eyes;
}

/// Uploads and waits until READY (fails the test otherwise).
inline v1::Dataset IngestReady(Client& client, const std::string& name, const Points& points,
                               const v1::UmbrellaParameters& parameters = {}) {
  client.Ingest(name, points, parameters);
  const v1::Dataset d = client.Watch(name);
  EXPECT_EQ(d.state(), v1::DATASET_STATE_READY) << d.failure_reason();
  return d;
}

// A real server on 127.0.0.1 for each test and, for the whole suite, a cloud with its engine built
// locally (the truth). `Suite` supplies `static Points MakePoints()` and `static const char*
// DirName()` (the temporary data directory's prefix).
template <typename Suite>
class ServerWithTruthTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    points_ = std::make_unique<Points>(Suite::MakePoints());
    truth_ = LocalEngine(*points_);
  }
  static void TearDownTestSuite() {
    truth_.reset();
    points_.reset();
  }
  void SetUp() override {
    dir_ = std::make_unique<TempDir>(Suite::DirName());
    server_ = std::make_unique<TestServer>(Options(dir_->path()));
  }
  /// The options SetUp starts the server with.
  virtual server::ServerOptions Options(const std::string& data_dir) {
    return TestOptions(data_dir);
  }
  std::unique_ptr<v1::Silhouettes::Stub> Stub() {
    return v1::Silhouettes::NewStub(
        grpc::CreateChannel(server_->target, grpc::InsecureChannelCredentials()));
  }
  Client& client() { return *server_->client; }
  const SilhouetteEngine& truth() { return *truth_; }

  inline static std::unique_ptr<Points> points_;
  inline static std::shared_ptr<const SilhouetteEngine> truth_;
  std::unique_ptr<TempDir> dir_;
  std::unique_ptr<TestServer> server_;
};

}  // namespace ptsil::testing
