// Errors that tell the truth and files handled safely, through the real ptsil-server binary: a
// delete that cannot remove its file fails and keeps the dataset, a full disk is
// RESOURCE_EXHAUSTED naming the file, a vanished data directory UNAVAILABLE, shutdown during
// preprocessing UNAVAILABLE (not FAILED) and the dataset READY after the restart, the proto's
// φ range is the one enforced, the data directory's foreign or special files are left alone, and
// deletes waiting for a slow snapshot write do not hold up other calls.

#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <memory>
#include <optional>
#include <thread>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

namespace fs = std::filesystem;

// A tmpfs of `size` mounted at `path` for the test (needs root, as CI runs), unmounted after.
class Tmpfs {
 public:
  Tmpfs(const std::string& path, const std::string& size) : path_(path) {
    fs::create_directories(path);
    mounted_ =
        std::system(("mount -t tmpfs -o size=" + size + ",mode=0700 tmpfs " + path).c_str()) == 0;
  }
  ~Tmpfs() {
    if (mounted_) std::system(("umount -l " + path_).c_str());
  }
  bool mounted() const { return mounted_; }
  bool Remount(const char* mode) {
    return std::system(("mount -o remount," + std::string(mode) + " " + path_).c_str()) == 0;
  }

 private:
  std::string path_;
  bool mounted_ = false;
};

// Sets an environment variable (inherited by the servers spawned meanwhile) and puts back what
// was there before when it goes out of scope.
class ScopedEnv {
 public:
  ScopedEnv(const char* name, const std::string& value) : name_(name) {
    if (const char* old = std::getenv(name)) before_ = old;
    ::setenv(name, value.c_str(), 1);
  }
  ~ScopedEnv() {
    if (before_) {
      ::setenv(name_, before_->c_str(), 1);
    } else {
      ::unsetenv(name_);
    }
  }
  ScopedEnv(const ScopedEnv&) = delete;
  ScopedEnv& operator=(const ScopedEnv&) = delete;

 private:
  const char* name_;
  std::optional<std::string> before_;
};

#define REQUIRE_ROOT() \
  if (::geteuid() != 0) GTEST_SKIP() << "mounting a tmpfs needs root (CI runs as root)"

TEST(HonestErrorsTest, DeleteThatCannotRemoveItsFileFailsAndKeepsTheDataset) {
  REQUIRE_ROOT();
  TempDir dir("readonly");
  const std::string data = dir.path() + "/data";
  Tmpfs fs(data, "16m");
  ASSERT_TRUE(fs.mounted());
  const Points points = SmallTorus(800, 1);
  const Eigen::Vector3d eye(3, 0, 1);
  {
    ServerProcess server(data, dir.path() + "/server.log");
    ASSERT_GT(server.port, 0) << Slurp(server.log);
    Client client(server.target());
    IngestReady(client, "torus", points);
    ASSERT_TRUE(fs.Remount("ro"));
    const std::string message = MessageOf([&] { client.DeleteDataset("torus"); });
    EXPECT_EQ(CodeOf([&] { client.DeleteDataset("torus"); }),
              grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(message.find(data + "/torus.snap"), std::string::npos) << message;
    EXPECT_NE(message.find("Read-only file system"), std::string::npos) << message;
    // An upload cannot be stored either: FAILED_PRECONDITION naming its temporary file (the
    // code comes from the write's errno), and nothing of it is left.
    const std::string refused = MessageOf([&] { client.Ingest("more", points); });
    EXPECT_EQ(CodeOf([&] { client.Ingest("more", points); }),
              grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(refused.find("cannot create " + data + "/more.snap."), std::string::npos) << refused;
    EXPECT_NE(refused.find("Read-only file system"), std::string::npos) << refused;
    EXPECT_EQ(client.ListDatasets().size(), 1u);
    // Nothing changed: still listed, READY and served.
    EXPECT_EQ(client.GetDataset("torus").state(), v1::DATASET_STATE_READY);
    EXPECT_EQ(client.GetSilhouette("torus", eye), LocalEngine(points)->BruteForce(eye));
    ASSERT_TRUE(fs.Remount("rw"));
  }
  ServerProcess again(data, dir.path() + "/again.log");
  ASSERT_GT(again.port, 0) << Slurp(again.log);
  Client client(again.target());
  EXPECT_EQ(client.Watch("torus").state(), v1::DATASET_STATE_READY)
      << "the dataset is still stored";
  client.DeleteDataset("torus");
  EXPECT_FALSE(fs::exists(data + "/torus.snap"));
}

TEST(HonestErrorsTest, FullDiskIsResourceExhaustedNamingTheFileAndKeepsNothing) {
  REQUIRE_ROOT();
  TempDir dir("full");
  const std::string data = dir.path() + "/data";
  Tmpfs fs(data, "1m");
  ASSERT_TRUE(fs.mounted());
  ServerProcess server(data, dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target());
  const Points big = FibonacciSphere(100000);  // 2.4 MB of coordinates
  const std::string message = MessageOf([&] { client.Ingest("big", big); });
  EXPECT_NE(message.find("No space left on device"), std::string::npos) << message;
  EXPECT_NE(message.find(data + "/big.snap"), std::string::npos) << message;
  EXPECT_EQ(CodeOf([&] { client.Ingest("big", big); }), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(client.ListDatasets().empty());
  for (const auto& e : fs::directory_iterator(data)) {
    EXPECT_EQ(e.path().filename(), server::kLockFileName) << "left behind: " << e.path();
  }
  // What fits is still taken.
  IngestReady(client, "small", SmallTorus(500, 2));
}

TEST(HonestErrorsTest, VanishedDataDirectoryIsUnavailableNotNotFound) {
  TempDir dir("vanished");
  const std::string data = dir.path() + "/data";
  ServerProcess server(data, dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target());
  fs::remove_all(data);
  const std::string message = MessageOf([&] { client.Ingest("torus", SmallTorus(500, 3)); });
  EXPECT_EQ(CodeOf([&] { client.Ingest("torus", SmallTorus(500, 3)); }),
            grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(message.find("the data directory " + data + " is gone"), std::string::npos) << message;
  EXPECT_TRUE(client.ListDatasets().empty());
}

TEST(HonestErrorsTest, ShutdownDuringPreprocessingIsUnavailableAndTheDatasetResumes) {
  TempDir dir("shutdown");
  const std::string data = dir.path() + "/data";
  const Points points = FibonacciSphere(600000);  // several seconds of preprocessing
  {
    ServerProcess server(data, dir.path() + "/server.log");
    ASSERT_GT(server.port, 0) << Slurp(server.log);
    Client client(server.target());
    client.Ingest("sphere", points);  // acknowledged: the points are on disk
    std::atomic<bool> preprocessing{false}, failed{false};
    int code = -1;
    std::thread watcher([&] {
      Client own(server.target());
      code = CodeOf([&] {
        own.Watch("sphere", [&](const v1::Dataset& d) {
          if (d.state() == v1::DATASET_STATE_PREPROCESSING) preprocessing = true;
          if (d.state() == v1::DATASET_STATE_FAILED) failed = true;
        });
      });
    });
    for (int i = 0; i < 1000 && !preprocessing; ++i) ::usleep(10000);
    ASSERT_TRUE(preprocessing);
    ASSERT_EQ(::kill(server.pid, SIGTERM), 0);
    watcher.join();
    EXPECT_EQ(code, grpc::StatusCode::UNAVAILABLE);
    EXPECT_FALSE(failed) << "FAILED means it will never be READY";
    EXPECT_EQ(server.ExitStatus(30), 0);
    EXPECT_NE(Slurp(server.log).find("preprocessing stopped by shutdown"), std::string::npos)
        << Slurp(server.log);
  }
  ServerProcess again(data, dir.path() + "/again.log");
  ASSERT_GT(again.port, 0) << Slurp(again.log);
  Client client(again.target());
  const v1::Dataset d = client.Watch("sphere");
  EXPECT_EQ(d.state(), v1::DATASET_STATE_READY) << d.failure_reason();
  EXPECT_EQ(d.stats().points(), points.size());
}

TEST(HonestErrorsTest, PhiRangeIsTheProtosOne) {
  TempDir dir("phi");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target());
  for (const double phi : {45.0, 90.0, 180.5}) {
    v1::UmbrellaParameters p;
    p.set_phi_deg(phi);
    const std::string message = MessageOf([&] { client.Ingest("x", SmallTorus(300, 1), p); });
    EXPECT_NE(message.find("field 'parameters.phi_deg'"), std::string::npos) << phi << message;
    EXPECT_NE(message.find("must be in (90, 180]"), std::string::npos) << phi << message;
  }
  v1::UmbrellaParameters p;
  p.set_phi_deg(100);
  EXPECT_DOUBLE_EQ(IngestReady(client, "ok", SmallTorus(300, 1), p).parameters().phi_deg(), 100);
}

TEST(HonestErrorsTest, ForeignAndSpecialFilesInTheDataDirectoryAreLeftAlone) {
  TempDir dir("files");
  const std::string data = dir.path() + "/data";
  fs::create_directories(data);
  ASSERT_EQ(::mkfifo((data + "/fifo.snap").c_str(), 0600), 0);
  fs::create_directories(data + "/folder.snap");
  const std::string outside = dir.path() + "/outside.txt";
  std::ofstream(outside) << "precious\n";
  fs::create_symlink(outside, data + "/link.snap");
  fs::create_symlink(outside, data + "/torus.snap.tmp");  // our old temporary name: a link
  std::ofstream(data + "/notes.tmp") << "someone else's\n";
  std::ofstream(data + "/other.snap.backup.tmp") << "not one of our names\n";
  std::ofstream(data + "/old.snap.tmp") << "an unfinished write of an earlier version\n";
  std::ofstream(data + "/cut.snap.0123456789abcdef.tmp") << "an unfinished write of ours\n";

  ServerProcess server(data, dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);  // the FIFO did not hang the start
  Client client(server.target());
  EXPECT_TRUE(client.ListDatasets().empty());
  const std::string log = Slurp(server.log);
  for (const char* skipped : {"fifo.snap", "folder.snap", "link.snap"}) {
    EXPECT_NE(log.find("skipping " + data + "/" + skipped + ": not a regular file"),
              std::string::npos)
        << log;
  }
  EXPECT_TRUE(fs::exists(data + "/notes.tmp")) << "not ours: kept";
  EXPECT_TRUE(fs::exists(data + "/other.snap.backup.tmp")) << "not ours: kept";
  EXPECT_FALSE(fs::exists(data + "/old.snap.tmp")) << "ours: removed";
  EXPECT_FALSE(fs::exists(data + "/cut.snap.0123456789abcdef.tmp")) << "ours: removed";
  EXPECT_TRUE(fs::is_symlink(fs::symlink_status(data + "/torus.snap.tmp"))) << "skipped, kept";

  IngestReady(client, "torus", SmallTorus(500, 4));
  EXPECT_EQ(Slurp(outside), "precious\n") << "the write must not follow the symlink";
  EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(data + "/torus.snap")));
  EXPECT_EQ(::kill(server.pid, SIGTERM), 0);
  EXPECT_EQ(server.ExitStatus(30), 0) << "the FIFO did not hang the shutdown";
}

// A snapshot write stalled on a slow disk (fsync delayed by support/slow_fsync.cc) holds the
// persist lock; deletes queue behind it. They must wait on their own thread, not on the compute
// workers (two here, as the deletes): another dataset's GetSilhouette is answered meanwhile.
TEST(HonestErrorsTest, DeletesWaitingForASlowSnapshotWriteDoNotHoldUpOtherCalls) {
  TempDir dir("slowdisk");
  const std::string data = dir.path() + "/data";
  const std::string control = dir.path() + "/fsync-delay-ms";
  std::ofstream(control) << "0\n";
  const std::unique_ptr<ServerProcess> started = [&] {
    ScopedEnv preload("LD_PRELOAD", PTSIL_SLOW_FSYNC_LIBRARY);
    ScopedEnv delay_file("PTSIL_SLOW_FSYNC_FILE", control);
    // Under ASan the preloaded library comes before ASan's runtime, which ASan checks by default.
    const char* asan = std::getenv("ASAN_OPTIONS");
    ScopedEnv asan_options("ASAN_OPTIONS",
                           std::string(asan ? asan : "") + ":verify_asan_link_order=0");
    return std::make_unique<ServerProcess>(data, dir.path() + "/server.log");
  }();
  ServerProcess& server = *started;
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target());
  const Points points = SmallTorus(2000, 5);
  IngestReady(client, "view", points);
  IngestReady(client, "gone1", SmallTorus(300, 6));
  IngestReady(client, "gone2", SmallTorus(300, 7));
  const auto truth = LocalEngine(points);
  const Eigen::Vector3d eye(3, 1, 1);
  const std::vector<PointId> expected = truth->BruteForce(eye);

  constexpr int kDelayMs = 3000;
  std::ofstream(control) << kDelayMs << "\n";
  std::thread writer([&] {
    Client c(server.target());
    c.Ingest("slow", SmallTorus(1000, 8));  // acknowledged once its points are stored
  });
  // The upload's snapshot write is under way once its temporary file exists.
  auto writing = [&] {
    for (const auto& e : fs::directory_iterator(data)) {
      const std::string name = e.path().filename().string();
      if (name.rfind("slow.snap.", 0) == 0 && name.size() > 4 &&
          name.compare(name.size() - 4, 4, ".tmp") == 0) {
        return true;
      }
    }
    return false;
  };
  const auto t0 = std::chrono::steady_clock::now();
  while (!writing() && std::chrono::steady_clock::now() - t0 < std::chrono::seconds(10)) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE(writing()) << Slurp(server.log);
  const auto deletes_start = std::chrono::steady_clock::now();
  std::vector<double> delete_seconds(2);
  std::vector<std::thread> deletes;
  for (int i = 0; i < 2; ++i) {
    deletes.emplace_back([&, i] {
      Client c(server.target());
      c.DeleteDataset("gone" + std::to_string(i + 1));
      delete_seconds[i] =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - deletes_start).count();
    });
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the deletes are waiting
  double slowest = 0;
  for (int i = 0; i < 5; ++i) {
    const auto a = std::chrono::steady_clock::now();
    EXPECT_EQ(client.GetSilhouette("view", eye), expected);
    slowest = std::max(slowest,
                       std::chrono::duration<double>(std::chrono::steady_clock::now() - a).count());
  }
  EXPECT_LT(slowest, 0.5) << "a GetSilhouette waited behind the deletes";
  for (auto& t : deletes) t.join();
  std::ofstream(control) << "0\n";
  writer.join();
  // The deletes did wait for the write (else this test shows nothing), and then went through.
  for (const double s : delete_seconds) EXPECT_GT(s, 1.0) << "the delete did not wait";
  EXPECT_EQ(CodeOf([&] { client.GetDataset("gone1"); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { client.GetDataset("gone2"); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_FALSE(fs::exists(data + "/gone1.snap"));
  EXPECT_EQ(client.Watch("slow").state(), v1::DATASET_STATE_READY);
}

}  // namespace
}  // namespace ptsil::testing
