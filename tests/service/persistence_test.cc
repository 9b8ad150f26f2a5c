// Restarts on the same data directory: READY datasets come back without re-upload and without
// recomputing umbrellas; a corrupted snapshot is detected and never served; a snapshot stored
// before preprocessing ended is preprocessed again from its stored points.

#include <atomic>
#include <fstream>

#include "ptsil/snapshot.h"
#include "ptsil/synthetic.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

// A server whose preprocessing calls are counted.
server::ServerOptions CountingOptions(const std::string& dir, std::atomic<int>* preprocessed) {
  auto o = TestOptions(dir);
  o.before_preprocess = [preprocessed](const std::string&) { ++*preprocessed; };
  return o;
}

TEST(PersistenceTest, RestartServesTheSameDatasetsWithoutRecomputing) {
  TempDir dir("restart");
  const Points points = SmallTorus(2000, 5);
  v1::UmbrellaParameters p;
  p.set_k(12);
  p.set_omega_deg(25);
  const auto eyes = OrbitEyes(8);
  std::vector<std::vector<PointId>> before;
  v1::Dataset first;
  {
    std::atomic<int> preprocessed{0};
    TestServer s(CountingOptions(dir.path(), &preprocessed));
    first = IngestReady(*s.client, "torus", points, p);
    IngestReady(*s.client, "other", SmallTorus(600, 9));
    for (const auto& e : eyes) before.push_back(s.client->GetSilhouette("torus", e));
    EXPECT_EQ(preprocessed.load(), 2);
  }
  std::atomic<int> preprocessed{0};
  TestServer s(CountingOptions(dir.path(), &preprocessed));
  const v1::Dataset back = s.client->Watch("torus");
  ASSERT_EQ(back.state(), v1::DATASET_STATE_READY) << back.failure_reason();
  EXPECT_EQ(s.client->Watch("other").state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(preprocessed.load(), 0) << "umbrellas must be loaded, not recomputed";
  EXPECT_EQ(back.parameters().k(), 12u);
  EXPECT_DOUBLE_EQ(back.parameters().omega_deg(), 25.0);
  EXPECT_EQ(back.stats().points(), first.stats().points());
  EXPECT_EQ(back.stats().umbrellas(), first.stats().umbrellas());
  EXPECT_EQ(back.stats().boundary_points(), first.stats().boundary_points());
  EXPECT_EQ(s.client->ListDatasets().size(), 2u);

  UmbrellaOptions o;
  o.k = 12;
  o.omega = 25 * kPi / 180;
  const auto truth = LocalEngine(points, o);
  auto stream = s.client->OpenViewStream("torus");
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    EXPECT_EQ(s.client->GetSilhouette("torus", eyes[i]), before[i]) << "view " << i;
    stream->Update(eyes[i], i);
    EXPECT_EQ(stream->silhouette(), truth->BruteForce(eyes[i])) << "view " << i;
  }
  stream->Close();
  EXPECT_EQ(s.client->Export("torus", false).points, points) << "same ids, same coordinates";
}

// parameters.jet_smoothing: the server serves the silhouettes, normals and positions of the
// denoised cloud (JetSmooth in core, the truth built here), stores both clouds, and after a
// restart serves the same without smoothing or preprocessing again.
TEST(PersistenceTest, JetSmoothedDatasetServesTheSmoothedCloudAcrossARestart) {
  TempDir dir("jet");
  SyntheticOptions so;
  so.n = 2000;
  so.seed = 5;
  so.noise = 0.1;
  const Points points = MakeTorus(so).points;
  v1::UmbrellaParameters p;
  p.set_jet_smoothing(2);
  const Points smoothed = LocalSmoothed(points, 2);
  const auto truth = LocalEngine(smoothed);
  const auto raw = LocalEngine(points);
  const auto eyes = OrbitEyes(8);
  auto expect_smoothed = [&](Client& client, const char* when) {
    std::size_t differ = 0;
    for (std::size_t i = 0; i < eyes.size(); ++i) {
      const std::vector<PointId> got = client.GetSilhouette("noisy", eyes[i]);
      EXPECT_EQ(got, truth->BruteForce(eyes[i])) << when << ", view " << i;
      differ += got != raw->BruteForce(eyes[i]);
    }
    EXPECT_GT(differ, 0u) << when << ": the raw cloud's silhouettes, not the smoothed one's";
    const ExportedDataset e = client.Export("noisy", false);
    ASSERT_EQ(e.points.size(), points.size()) << when;
    double off = 0;
    for (std::size_t i = 0; i < points.size(); ++i)
      off = std::max(off, (e.points[i] - smoothed[i]).norm());
    EXPECT_LT(off, 1e-6) << when << ": exported positions are the smoothed ones";
  };
  {
    std::atomic<int> preprocessed{0};
    TestServer s(CountingOptions(dir.path(), &preprocessed));
    const v1::Dataset d = IngestReady(*s.client, "noisy", points, p);
    EXPECT_EQ(d.parameters().jet_smoothing(), 2u);
    expect_smoothed(*s.client, "after ingest");
  }
  std::atomic<int> preprocessed{0};
  TestServer s(CountingOptions(dir.path(), &preprocessed));
  const v1::Dataset back = s.client->Watch("noisy");
  ASSERT_EQ(back.state(), v1::DATASET_STATE_READY) << back.failure_reason();
  EXPECT_EQ(preprocessed.load(), 0) << "umbrellas must be loaded, not recomputed";
  EXPECT_EQ(back.parameters().jet_smoothing(), 2u);
  expect_smoothed(*s.client, "after the restart");
  // The stored snapshot keeps the input too.
  const Snapshot stored = ReadSnapshot(dir.path() + "/noisy.snap");
  EXPECT_EQ(stored.points, points);
  EXPECT_EQ(stored.smoothed, smoothed);
}

TEST(PersistenceTest, CorruptedSnapshotIsFailedAndNeverServed) {
  TempDir dir("corrupt");
  const Points points = SmallTorus(1500, 7);
  {
    TestServer s(TestOptions(dir.path()));
    IngestReady(*s.client, "torus", points);
    IngestReady(*s.client, "intact", points);
  }
  const std::string file = dir.path() + "/torus.snap";
  {
    std::fstream f(file, std::ios::in | std::ios::out | std::ios::binary);
    f.seekg(1000);
    char c = 0;
    f.read(&c, 1);
    c = static_cast<char>(c ^ 0x10);
    f.seekp(1000);
    f.write(&c, 1);
  }
  TestServer s(TestOptions(dir.path()));
  const v1::Dataset d = s.client->Watch("torus");
  EXPECT_EQ(d.state(), v1::DATASET_STATE_FAILED);
  EXPECT_NE(d.failure_reason().find("checksum"), std::string::npos) << d.failure_reason();
  const Eigen::Vector3d eye(3, 0, 0);
  EXPECT_EQ(CodeOf([&] { s.client->GetSilhouette("torus", eye); }), grpc::StatusCode::DATA_LOSS);
  EXPECT_EQ(CodeOf([&] { s.client->OpenViewStream("torus")->Update(eye, 0); }),
            grpc::StatusCode::DATA_LOSS);
  EXPECT_EQ(CodeOf([&] { s.client->Export("torus", false); }), grpc::StatusCode::DATA_LOSS);
  // The other dataset is unaffected, and the broken one can be deleted and re-uploaded.
  EXPECT_EQ(s.client->Watch("intact").state(), v1::DATASET_STATE_READY);
  s.client->DeleteDataset("torus");
  EXPECT_FALSE(std::filesystem::exists(file));
  IngestReady(*s.client, "torus", points);
  EXPECT_EQ(s.client->GetSilhouette("torus", eye), LocalEngine(points)->BruteForce(eye));
}

TEST(PersistenceTest, TruncatedSnapshotIsFailed) {
  TempDir dir("truncated");
  {
    TestServer s(TestOptions(dir.path()));
    IngestReady(*s.client, "torus", SmallTorus(800, 2));
  }
  const std::string file = dir.path() + "/torus.snap";
  std::filesystem::resize_file(file, std::filesystem::file_size(file) / 2);
  TestServer s(TestOptions(dir.path()));
  const v1::Dataset d = s.client->Watch("torus");
  EXPECT_EQ(d.state(), v1::DATASET_STATE_FAILED);
  EXPECT_NE(d.failure_reason().find(file), std::string::npos) << d.failure_reason();
}

TEST(PersistenceTest, PointsStoredBeforePreprocessingEndedArePreprocessedAgain) {
  TempDir dir("resume");
  const Points points = SmallTorus(1200, 4);
  Snapshot stored;  // what an upload leaves on disk before its preprocessing ends
  stored.name = "resumed";
  stored.options.k = 10;
  stored.points = points;
  WriteSnapshot(dir.path() + "/resumed.snap", stored);
  std::atomic<int> preprocessed{0};
  TestServer s(CountingOptions(dir.path(), &preprocessed));
  const v1::Dataset d = s.client->Watch("resumed");
  ASSERT_EQ(d.state(), v1::DATASET_STATE_READY) << d.failure_reason();
  EXPECT_EQ(preprocessed.load(), 1);
  EXPECT_EQ(d.parameters().k(), 10u);
  UmbrellaOptions o;
  o.k = 10;
  const auto truth = LocalEngine(points, o);
  for (const auto& eye : OrbitEyes(4)) {
    EXPECT_EQ(s.client->GetSilhouette("resumed", eye), truth->BruteForce(eye));
  }
  // Now complete on disk: a second restart loads it without preprocessing.
  s.server->Shutdown();
  std::atomic<int> again{0};
  TestServer s2(CountingOptions(dir.path(), &again));
  EXPECT_EQ(s2.client->Watch("resumed").state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(again.load(), 0);
}

TEST(PersistenceTest, SnapshotNamedForAnotherDatasetIsRejected) {
  TempDir dir("renamed");
  Snapshot stored;
  stored.name = "original";
  stored.points = SmallTorus(300, 1);
  WriteSnapshot(dir.path() + "/copy.snap", stored);
  TestServer s(TestOptions(dir.path()));
  const v1::Dataset d = s.client->Watch("copy");
  EXPECT_EQ(d.state(), v1::DATASET_STATE_FAILED);
  EXPECT_NE(d.failure_reason().find("original"), std::string::npos) << d.failure_reason();
}

}  // namespace
}  // namespace ptsil::testing
