// The shared snapshot store (--store): two replicas in process on one store directory. The
// replica that receives an ingest preprocesses it; the other loads the snapshot on its first
// request without preprocessing (its preprocessing hook never runs) and answers exactly as brute
// force; deletes leave a tombstone the other replica honours; a new ingest of a deleted name
// replaces the other replica's copy; two replicas racing on one name never both win; a store
// and a --data-dir exclude each other.

#include <sys/stat.h>

#include <atomic>
#include <filesystem>
#include <thread>

#include "process_util.h"
#include "ptsil/error.h"
#include "service_test_util.h"
#include "upload_util.h"

namespace ptsil::testing {
namespace {

using namespace std::chrono_literals;

// A replica on `store`, counting the datasets it preprocesses.
struct Replica {
  explicit Replica(const std::string& store) {
    server::ServerOptions o = TestOptions("");
    o.store = store;
    o.before_preprocess = [this](const std::string&) { ++preprocessed; };
    server = std::make_unique<TestServer>(o);
  }
  Client& client() { return *server->client; }
  std::atomic<int> preprocessed{0};
  std::unique_ptr<TestServer> server;
};

// GetSilhouette, asked again while the dataset loads from the store (UNAVAILABLE).
std::vector<PointId> Silhouette(Client& client, const std::string& name,
                                const Eigen::Vector3d& eye) {
  for (int attempt = 0;; ++attempt) {
    try {
      return client.GetSilhouette(name, eye);
    } catch (const ClientError& e) {
      if (e.code() != grpc::StatusCode::UNAVAILABLE || attempt > 200) throw;
      std::this_thread::sleep_for(20ms);
    }
  }
}

class StoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::make_unique<TempDir>("store");
    store_ = dir_->path() + "/store";
    a_ = std::make_unique<Replica>(store_);
    b_ = std::make_unique<Replica>(store_);
  }
  std::unique_ptr<TempDir> dir_;
  std::string store_;
  std::unique_ptr<Replica> a_, b_;
};

TEST_F(StoreTest, TheOtherReplicaLoadsTheSnapshotWithoutPreprocessing) {
  const Points points = SmallTorus(2000, 5);
  const auto truth = LocalEngine(points);
  const v1::Dataset on_a = IngestReady(a_->client(), "torus", points);
  EXPECT_EQ(a_->preprocessed, 1);

  // B lists it from the store without holding it.
  const auto listed = b_->client().ListDatasets();
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0].state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(listed[0].stats().points(), on_a.stats().points());
  EXPECT_EQ(listed[0].stats().faces(), on_a.stats().faces());
  EXPECT_EQ(listed[0].stats().resident_bytes(), 0u);
  EXPECT_EQ(b_->server->server->registry().ResidentBytes(), 0u);

  for (const auto& eye : OrbitEyes(12)) {
    EXPECT_EQ(Silhouette(b_->client(), "torus", eye), truth->BruteForce(eye));
  }
  EXPECT_EQ(b_->preprocessed, 0) << "B preprocessed what the store holds";
  const v1::Dataset on_b = b_->client().GetDataset("torus");
  EXPECT_EQ(on_b.stats().umbrellas(), on_a.stats().umbrellas());
  // The umbrellas' share of A's preprocessing time, as the snapshot records it.
  EXPECT_GT(on_b.stats().preprocessing_seconds(), 0);
  EXPECT_LE(on_b.stats().preprocessing_seconds(), on_a.stats().preprocessing_seconds());
  EXPECT_GT(on_b.stats().resident_bytes(), 0u);

  // A view stream on B, with its own dataset metadata.
  auto stream = b_->client().OpenViewStream("torus");
  const Eigen::Vector3d eye(0.4, -2.5, 1.1);
  stream->Update(eye, 0);
  EXPECT_EQ(stream->silhouette(), truth->BruteForce(eye));
  stream->Close();
}

// A jet-smoothed dataset: B lists its parameter from the store's info file and serves the
// smoothed cloud's silhouettes from the snapshot, smoothing nothing itself.
TEST_F(StoreTest, TheOtherReplicaServesAJetSmoothedDatasetAsStored) {
  const Points points = SmallTorus(2000, 5);
  v1::UmbrellaParameters p;
  p.set_jet_smoothing(1);
  const auto truth = LocalEngine(LocalSmoothed(points, 1));
  IngestReady(a_->client(), "smooth", points, p);
  const auto listed = b_->client().ListDatasets();
  ASSERT_EQ(listed.size(), 1u);
  EXPECT_EQ(listed[0].parameters().jet_smoothing(), 1u);
  for (const auto& eye : OrbitEyes(6)) {
    EXPECT_EQ(Silhouette(b_->client(), "smooth", eye), truth->BruteForce(eye));
  }
  EXPECT_EQ(b_->preprocessed, 0);
}

TEST_F(StoreTest, DeletesLeaveATombstoneTheOtherReplicaHonours) {
  const Points first = SmallTorus(1500, 7), second = SmallTorus(1800, 8);
  IngestReady(a_->client(), "shape", first);
  const Eigen::Vector3d eye(2.0, 1.0, -1.5);
  EXPECT_EQ(Silhouette(b_->client(), "shape", eye), LocalEngine(first)->BruteForce(eye));

  a_->client().DeleteDataset("shape");
  EXPECT_TRUE(std::filesystem::exists(store_ + "/shape.deleted"));
  EXPECT_FALSE(std::filesystem::exists(store_ + "/shape.snap"));
  // B held it: it drops it.
  EXPECT_EQ(CodeOf([&] { b_->client().GetDataset("shape"); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_TRUE(b_->client().ListDatasets().empty());
  EXPECT_EQ(CodeOf([&] { b_->client().GetSilhouette("shape", eye); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { b_->client().DeleteDataset("shape"); }), grpc::StatusCode::NOT_FOUND);

  // The name again, other points, through B: A serves the new cloud, not its old copy.
  IngestReady(b_->client(), "shape", second);
  EXPECT_FALSE(std::filesystem::exists(store_ + "/shape.deleted"));
  EXPECT_EQ(Silhouette(a_->client(), "shape", eye), LocalEngine(second)->BruteForce(eye));
  EXPECT_EQ(a_->client().GetDataset("shape").stats().points(), second.size());
}

TEST_F(StoreTest, TwoReplicasRacingOnOneNameNeverBothWin) {
  const Points points = SmallTorus(800, 9);
  for (int round = 0; round < 6; ++round) {
    SCOPED_TRACE("round " + std::to_string(round));
    std::atomic<int> go{0};
    int codes[2] = {-1, -1};
    std::string messages[2];
    std::thread racers[2];
    Replica* replicas[2] = {a_.get(), b_.get()};
    for (int r = 0; r < 2; ++r) {
      racers[r] = std::thread([&, r] {
        ++go;
        while (go < 2) std::this_thread::yield();
        try {
          replicas[r]->client().Ingest("race", points);
          codes[r] = 0;
        } catch (const ClientError& e) {
          codes[r] = e.code();
          messages[r] = e.what();
        }
      });
    }
    for (auto& t : racers) t.join();
    const int winners = (codes[0] == 0) + (codes[1] == 0);
    ASSERT_EQ(winners, 1) << messages[0] << " | " << messages[1];
    for (int c : codes) EXPECT_TRUE(c == 0 || c == grpc::StatusCode::ALREADY_EXISTS) << c;
    const int winner = codes[0] == 0 ? 0 : 1;
    EXPECT_EQ(replicas[winner]->client().Watch("race").state(), v1::DATASET_STATE_READY);
    EXPECT_EQ(a_->preprocessed + b_->preprocessed, round + 1);
    replicas[1 - winner]->client().DeleteDataset("race");  // either replica may delete
  }

  // While A holds an upload open, B cannot take the name, and says why.
  HeaderOnlyUpload held(a_->server->target, "held", 1000);
  ASSERT_TRUE(held.sent());
  std::this_thread::sleep_for(200ms);
  const std::string why = MessageOf([&] { b_->client().Ingest("held", points); });
  EXPECT_NE(why.find("being ingested or deleted by another replica"), std::string::npos) << why;
  held.Cancel();
}

TEST_F(StoreTest, AStoreAndADataDirExcludeEachOther) {
  // A single server's data directory is not a store, nor the reverse.
  server::ServerOptions single = TestOptions(store_);
  EXPECT_THROW({ server::Server s(single); }, Error);
  const std::string data = dir_->path() + "/data";
  TestServer alone(TestOptions(data));
  server::ServerOptions replica = TestOptions("");
  replica.store = data;
  try {
    server::Server s(replica);
    ADD_FAILURE() << "a replica took a single server's data directory as its store";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--data-dir"), std::string::npos) << e.what();
  }
  // The binary refuses both flags together, naming them.
  const std::string log = dir_->path() + "/both.log";
  const pid_t pid = Spawn({"--store", store_, "--data-dir", data}, log);
  EXPECT_EQ(WaitExitFor(pid, 30), 2);
  EXPECT_NE(Slurp(log).find("--store and --data-dir exclude each other"), std::string::npos)
      << Slurp(log);
}

}  // namespace
}  // namespace ptsil::testing
