// End to end through a real gRPC server on 127.0.0.1: ingest → READY → streams, checked against
// the core engine built locally (brute force), plus every error path of the API.

#include <algorithm>
#include <atomic>
#include <future>
#include <limits>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "ptsil/v1/ptsil.grpc.pb.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

class ApiTest : public ServerWithTruthTest<ApiTest> {
 public:
  static Points MakePoints() { return SmallTorus(); }
  static const char* DirName() { return "api"; }
};

TEST_F(ApiTest, IngestReachesReadyWithStatistics) {
  const v1::Dataset d = IngestReady(client(), "torus", *points_);
  const UmbrellaStats s = ComputeStats(truth().umbrellas());
  EXPECT_EQ(d.stats().points(), points_->size());
  EXPECT_EQ(d.stats().umbrellas(), s.umbrellas);
  EXPECT_EQ(d.stats().faces(), s.faces);
  EXPECT_EQ(d.stats().boundary_points(), s.boundary);
  EXPECT_EQ(d.stats().multi_umbrella_points(), s.multi_umbrella);
  EXPECT_GT(d.stats().resident_bytes(), points_->size() * 24);
  EXPECT_GT(d.stats().preprocessing_seconds(), 0);
  EXPECT_EQ(d.progress(), 1.0);
  EXPECT_EQ(d.parameters().k(), 16u);
  EXPECT_DOUBLE_EQ(d.parameters().omega_deg(), 30.0);
  EXPECT_EQ(d.parameters().jet_smoothing(), 0u);
  const auto list = client().ListDatasets();
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0].name(), "torus");
}

TEST_F(ApiTest, StreamDeltasReproduceGetSilhouetteAndBruteForceAtEveryView) {
  IngestReady(client(), "torus", *points_);
  ViewOptions options;
  options.arcs = true;
  auto stream = client().OpenViewStream("torus", options);
  const auto eyes = OrbitEyes(16);
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    const bool resync = i == 7;  // a resync mid-stream must give the same set
    const v1::SilhouetteDelta delta = stream->Update(eyes[i], 100 + i, resync);
    EXPECT_EQ(delta.seq(), 100 + i);
    EXPECT_EQ(delta.resync(), i == 0 || resync);
    EXPECT_GE(delta.server_ms(), 0);
    const std::vector<PointId> brute = truth().BruteForce(eyes[i]);
    ASSERT_FALSE(brute.empty()) << "view " << i;
    EXPECT_EQ(stream->silhouette(), brute) << "view " << i;
    std::vector<Arc> arcs;
    EXPECT_EQ(client().GetSilhouette("torus", eyes[i], {}, &arcs), brute) << "view " << i;
    EXPECT_EQ(arcs, truth().ConsensusArcs(brute, eyes[i])) << "view " << i;
    EXPECT_EQ(stream->arcs(), arcs) << "view " << i;
  }
  stream->Close();
}

TEST_F(ApiTest, ThresholdMethodMatchesTheCoreBaseline) {
  IngestReady(client(), "torus", *points_);
  ViewOptions options;
  options.method = SilhouetteMethod::kThreshold;
  options.threshold = 0.15;
  auto stream = client().OpenViewStream("torus", options);
  const auto eyes = OrbitEyes(6);
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    stream->Update(eyes[i], i);
    const auto expected = truth().Threshold(eyes[i], 0.15);
    EXPECT_EQ(stream->silhouette(), expected) << "view " << i;
    EXPECT_EQ(client().GetSilhouette("torus", eyes[i], options), expected);
  }
  stream->Close();
}

TEST_F(ApiTest, ManyConcurrentStreamsGiveTheSameAnswersAsOne) {
  IngestReady(client(), "torus", *points_);
  const auto eyes = OrbitEyes(10);
  std::vector<std::vector<PointId>> expected;
  for (const auto& e : eyes) expected.push_back(truth().BruteForce(e));
  constexpr int kStreams = 12;
  std::atomic<int> mismatches{0}, failures{0};
  std::vector<std::thread> threads;
  for (int t = 0; t < kStreams; ++t) {
    threads.emplace_back([&, t] {
      try {
        Client c(server_->target);
        auto stream = c.OpenViewStream("torus");
        for (std::size_t k = 0; k < eyes.size(); ++k) {
          const std::size_t i = (k + t) % eyes.size();  // each stream its own order
          stream->Update(eyes[i], k);
          if (stream->silhouette() != expected[i]) ++mismatches;
        }
        stream->Close();
      } catch (const std::exception& e) {
        ++failures;
        ADD_FAILURE() << "stream " << t << ": " << e.what();
      }
    });
  }
  for (auto& th : threads) th.join();
  EXPECT_EQ(mismatches.load(), 0);
  EXPECT_EQ(failures.load(), 0);
}

TEST_F(ApiTest, NewestViewWinsWhenViewsArriveFasterThanAnswered) {
  IngestReady(client(), "torus", *points_);
  auto stub = Stub();
  grpc::ClientContext context;
  auto stream = stub->StreamSilhouettes(&context);
  const auto eyes = OrbitEyes(40);
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    v1::ViewRequest r;
    if (i == 0) r.set_dataset("torus");
    r.set_seq(i);
    r.mutable_eye()->set_x(eyes[i].x());
    r.mutable_eye()->set_y(eyes[i].y());
    r.mutable_eye()->set_z(eyes[i].z());
    ASSERT_TRUE(stream->Write(r));
  }
  stream->WritesDone();
  std::vector<PointId> held;
  v1::SilhouetteDelta d;
  std::uint64_t answered = 0, skipped = 0, last_seq = 0;
  while (stream->Read(&d)) {
    if (answered > 0) {
      EXPECT_GT(d.seq(), last_seq) << "deltas answer views in order";
    }
    last_seq = d.seq();
    ++answered;
    skipped += d.coalesced();
    std::vector<PointId> next;
    std::set_difference(held.begin(), held.end(), d.removed().begin(), d.removed().end(),
                        std::back_inserter(next));
    next.insert(next.end(), d.added().begin(), d.added().end());
    std::sort(next.begin(), next.end());
    held = next;
    EXPECT_EQ(held, truth().BruteForce(eyes[d.seq()])) << "after seq " << d.seq();
  }
  ASSERT_TRUE(stream->Finish().ok());
  EXPECT_EQ(last_seq, eyes.size() - 1) << "the newest view is always answered";
  EXPECT_EQ(answered + skipped, eyes.size()) << "every view is answered or counted as skipped";
}

TEST_F(ApiTest, UnknownDatasetIsNotFoundEverywhere) {
  const Eigen::Vector3d eye(3, 0, 0);
  EXPECT_EQ(CodeOf([&] { client().GetDataset("nope"); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { client().DeleteDataset("nope"); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { client().Watch("nope"); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { client().Export("nope", false); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { client().GetSilhouette("nope", eye); }), grpc::StatusCode::NOT_FOUND);
  EXPECT_EQ(CodeOf([&] { client().OpenViewStream("nope")->Update(eye, 0); }),
            grpc::StatusCode::NOT_FOUND);
  EXPECT_NE(MessageOf([&] { client().GetDataset("nope"); }).find("'nope'"), std::string::npos);
}

TEST_F(ApiTest, BadUploadsAreRejectedAndLeaveNothingBehind) {
  Points nan_cloud = *points_;
  nan_cloud[17].y() = std::numeric_limits<double>::quiet_NaN();
  const std::string nan_message = MessageOf([&] { client().Ingest("bad", nan_cloud); });
  EXPECT_NE(nan_message.find("point 17"), std::string::npos) << nan_message;
  EXPECT_EQ(CodeOf([&] { client().Ingest("bad", nan_cloud); }), grpc::StatusCode::INVALID_ARGUMENT);

  v1::UmbrellaParameters k2;
  k2.set_k(2);
  EXPECT_NE(MessageOf([&] { client().Ingest("bad", *points_, k2); }).find("parameters.k"),
            std::string::npos);
  v1::UmbrellaParameters gamma;
  gamma.set_gamma(0.5);
  EXPECT_EQ(CodeOf([&] { client().Ingest("bad", *points_, gamma); }),
            grpc::StatusCode::INVALID_ARGUMENT);
  v1::UmbrellaParameters smoothing;
  smoothing.set_jet_smoothing(17);
  EXPECT_NE(MessageOf([&] {
              client().Ingest("bad", *points_, smoothing);
            }).find("parameters.jet_smoothing"),
            std::string::npos);
  EXPECT_EQ(CodeOf([&] { client().Ingest("bad", *points_, smoothing); }),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(CodeOf([&] { client().Ingest("../escape", *points_); }),
            grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(CodeOf([&] { client().Ingest("", *points_); }), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(
      CodeOf([&] { client().Ingest("tiny", Points(points_->begin(), points_->begin() + 3)); }),
      grpc::StatusCode::INVALID_ARGUMENT);

  // A chunk whose length is not a multiple of 3, through the raw API.
  {
    auto stub = Stub();
    grpc::ClientContext context;
    v1::IngestResponse response;
    auto writer = stub->Ingest(&context, &response);
    v1::IngestRequest header;
    header.mutable_header()->set_name("bad");
    writer->Write(header);
    v1::IngestRequest chunk;
    for (int i = 0; i < 7; ++i) chunk.mutable_chunk()->add_xyz(i);
    writer->Write(chunk);
    writer->WritesDone();
    const grpc::Status status = writer->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(status.error_message().find("message 1"), std::string::npos)
        << status.error_message();
  }
  // Chunks before the header.
  {
    auto stub = Stub();
    grpc::ClientContext context;
    v1::IngestResponse response;
    auto writer = stub->Ingest(&context, &response);
    v1::IngestRequest chunk;
    for (int i = 0; i < 6; ++i) chunk.mutable_chunk()->add_xyz(i);
    writer->Write(chunk);
    writer->WritesDone();
    EXPECT_EQ(writer->Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  }
  EXPECT_TRUE(client().ListDatasets().empty());
  std::vector<std::string> files;  // besides the server's lock
  for (const auto& e : std::filesystem::directory_iterator(dir_->path())) {
    if (e.path().filename() != server::kLockFileName) files.push_back(e.path().string());
  }
  EXPECT_TRUE(files.empty()) << "no file left by a rejected upload: " << files.front();

  IngestReady(client(), "good", *points_);
  EXPECT_EQ(CodeOf([&] { client().Ingest("good", *points_); }), grpc::StatusCode::ALREADY_EXISTS);
  EXPECT_EQ(client().GetDataset("good").state(), v1::DATASET_STATE_READY);
}

// A client that uploads again as soon as it has its answer is never refused for its own finished
// uploads (the server's slot used to be freed only after the call's last callback, which runs
// after the client has the status).
TEST_F(ApiTest, UploadsOneAfterAnotherAreNeverRefusedForTheLimit) {
  Points nan_cloud = *points_;  // refused at its end, after every chunk
  nan_cloud[17].y() = std::numeric_limits<double>::quiet_NaN();
  v1::UmbrellaParameters k2;  // refused at its header
  k2.set_k(2);
  for (int i = 0; i < 50; ++i) {
    ASSERT_EQ(CodeOf([&] { client().Ingest("bad", nan_cloud); }),
              grpc::StatusCode::INVALID_ARGUMENT)
        << "upload " << i;
    ASSERT_EQ(CodeOf([&] { client().Ingest("bad", *points_, k2); }),
              grpc::StatusCode::INVALID_ARGUMENT)
        << "upload " << i;
    ASSERT_EQ(CodeOf([&] { client().Ingest("", *points_); }), grpc::StatusCode::INVALID_ARGUMENT)
        << "upload " << i;
  }
}

TEST_F(ApiTest, LimitsAreResourceExhausted) {
  server_.reset();
  auto options = TestOptions(dir_->path());
  options.max_points = 1000;
  options.max_datasets = 1;
  server_ = std::make_unique<TestServer>(options);
  EXPECT_EQ(CodeOf([&] { client().Ingest("big", *points_); }),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
  const Points small(points_->begin(), points_->begin() + 500);
  IngestReady(client(), "one", small);
  EXPECT_EQ(CodeOf([&] { client().Ingest("two", small); }), grpc::StatusCode::RESOURCE_EXHAUSTED);
}

TEST_F(ApiTest, BadViewsAreInvalidArgumentNamingSeqAndField) {
  IngestReady(client(), "torus", *points_);
  auto send_one = [&](const v1::ViewRequest& r) {
    auto stub = Stub();
    grpc::ClientContext context;
    auto stream = stub->StreamSilhouettes(&context);
    stream->Write(r);
    stream->WritesDone();
    v1::SilhouetteDelta d;
    while (stream->Read(&d)) {
    }
    return stream->Finish();
  };
  v1::ViewRequest no_eye;
  no_eye.set_dataset("torus");
  no_eye.set_seq(5);
  grpc::Status s = send_one(no_eye);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("seq 5"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("eye"), std::string::npos) << s.error_message();

  v1::ViewRequest nan_eye = no_eye;
  nan_eye.mutable_eye()->set_x(std::numeric_limits<double>::infinity());
  s = send_one(nan_eye);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("eye.x"), std::string::npos) << s.error_message();

  v1::ViewRequest bad_threshold = no_eye;
  bad_threshold.mutable_eye()->set_x(3);
  bad_threshold.set_method(v1::METHOD_THRESHOLD);
  bad_threshold.set_threshold(1.5);
  s = send_one(bad_threshold);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("threshold"), std::string::npos) << s.error_message();

  v1::ViewRequest no_dataset = bad_threshold;
  no_dataset.clear_dataset();
  no_dataset.clear_threshold();
  s = send_one(no_dataset);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("dataset"), std::string::npos) << s.error_message();
}

TEST_F(ApiTest, DatasetStillPreprocessingIsFailedPrecondition) {
  server_.reset();
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> held{0};
  auto options = TestOptions(dir_->path());
  options.before_preprocess = [&](const std::string&) {
    ++held;
    released.wait();
  };
  server_ = std::make_unique<TestServer>(options);
  const v1::Dataset accepted = client().Ingest("slow", *points_);
  EXPECT_EQ(accepted.state(), v1::DATASET_STATE_PREPROCESSING);
  while (held.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const Eigen::Vector3d eye(3, 0, 0);
  EXPECT_EQ(client().GetDataset("slow").state(), v1::DATASET_STATE_PREPROCESSING);
  EXPECT_EQ(CodeOf([&] { client().OpenViewStream("slow")->Update(eye, 0); }),
            grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(CodeOf([&] { client().GetSilhouette("slow", eye); }),
            grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_EQ(CodeOf([&] { client().Export("slow", false); }), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(MessageOf([&] { client().GetSilhouette("slow", eye); }).find("PREPROCESSING"),
            std::string::npos);
  // Watching while it is held, then releasing: the watch ends with READY.
  auto watched = std::async(std::launch::async, [&] { return client().Watch("slow"); });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  release.set_value();
  EXPECT_EQ(watched.get().state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(client().GetSilhouette("slow", eye), truth().BruteForce(eye));
}

TEST_F(ApiTest, DeleteRemovesTheDatasetAndItsSnapshot) {
  IngestReady(client(), "torus", *points_);
  const std::string file = dir_->path() + "/torus.snap";
  EXPECT_TRUE(std::filesystem::exists(file));
  auto stream = client().OpenViewStream("torus");
  stream->Update(Eigen::Vector3d(3, 0, 0), 0);
  client().DeleteDataset("torus");
  EXPECT_FALSE(std::filesystem::exists(file));
  EXPECT_EQ(CodeOf([&] { client().GetDataset("torus"); }), grpc::StatusCode::NOT_FOUND);
  // A stream opened before the delete keeps its read-only handle and still answers.
  const Eigen::Vector3d eye(0, 3, 1);
  stream->Update(eye, 1);
  EXPECT_EQ(stream->silhouette(), truth().BruteForce(eye));
  stream->Close();
  IngestReady(client(), "torus", *points_);  // the name is free again
}

TEST_F(ApiTest, ExportReturnsEveryPointInInputOrderWithItsUmbrellas) {
  IngestReady(client(), "torus", *points_);
  const ExportedDataset e = client().Export("torus", true);
  const Umbrellas& want = truth().umbrellas();
  ASSERT_EQ(e.points, *points_);
  EXPECT_EQ(e.umbrellas.umbrella_count, want.umbrella_count);
  EXPECT_EQ(e.umbrellas.flags, want.flags);
  EXPECT_EQ(e.umbrellas.normals, want.normals);
  EXPECT_EQ(e.feature, truth().feature_weights());
  ASSERT_EQ(e.umbrellas.num_umbrellas(), want.num_umbrellas());
  // Same rings per point (the server stores umbrellas in its own order; compare by owner).
  for (PointId p = 0; p < e.points.size(); ++p) {
    for (std::uint32_t k = 0; k < want.umbrella_count[p]; ++k) {
      const std::size_t a = e.umbrellas.first_umbrella[p] + k, b = want.first_umbrella[p] + k;
      ASSERT_EQ(e.umbrellas.owner[a], p);
      const std::vector<PointId> ra(e.umbrellas.ring.begin() + e.umbrellas.ring_begin[a],
                                    e.umbrellas.ring.begin() + e.umbrellas.ring_begin[a + 1]);
      const std::vector<PointId> rb(want.ring.begin() + want.ring_begin[b],
                                    want.ring.begin() + want.ring_begin[b + 1]);
      ASSERT_EQ(ra, rb) << "point " << p << " umbrella " << k;
    }
  }
}

}  // namespace
}  // namespace ptsil::testing
