// Limits under abuse, through the real ptsil-server binary on 127.0.0.1: each case runs the abuse
// and asserts that a second, well-behaved client (its own token) is still served within a stated
// time while it runs, and that the abuse is refused with RESOURCE_EXHAUSTED naming the limit's
// flag or cancelled.

#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <fstream>
#include <mutex>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

constexpr char kAbuser[] = "abuser-token-0123456789abcdef";
constexpr char kGood[] = "good-token-0123456789abcdef";

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// A server whose clients are told apart by their tokens (both admin), with `limits` flags.
struct AbuseServer {
  explicit AbuseServer(const std::string& leaf, std::vector<std::string> limits) : dir(leaf) {
    const std::string tokens = dir.path() + "/tokens";
    std::ofstream(tokens) << "admin " << kAbuser << "\nadmin " << kGood << "\n";
    ::chmod(tokens.c_str(), 0600);
    limits.insert(limits.begin(), {"--auth-tokens", tokens});
    process =
        std::make_unique<ServerProcess>(dir.path() + "/data", dir.path() + "/server.log", limits);
  }
  std::string target() const { return process->target(); }
  std::string log() const { return Slurp(process->log); }
  std::unique_ptr<v1::Silhouettes::Stub> Stub(int channel = 0) const {
    grpc::ChannelArguments args;
    args.SetInt("ptsil.test_channel", channel);  // distinct arguments: a connection of its own
    return v1::Silhouettes::NewStub(
        grpc::CreateCustomChannel(target(), grpc::InsecureChannelCredentials(), args));
  }
  TempDir dir;
  std::unique_ptr<ServerProcess> process;
};

Connection Token(const char* token) {
  Connection c;
  c.token = token;
  return c;
}

// An abuser's Ingest stream that sends a header (and whatever else the test writes) and then
// waits; Finish() runs on its own thread so the test can look at the status once it arrives.
struct HeldUpload {
  HeldUpload(v1::Silhouettes::Stub* stub, const std::string& name, std::uint64_t expected) {
    context.AddMetadata("authorization", std::string("Bearer ") + kAbuser);
    writer = stub->Ingest(&context, &response);
    v1::IngestRequest header;
    header.mutable_header()->set_name(name);
    header.mutable_header()->set_expected_points(expected);
    writer->Write(header);
    finisher = std::thread([this] {
      const grpc::Status s = writer->Finish();
      message = s.error_message();
      code = s.error_code();
      done = true;
    });
  }
  ~HeldUpload() {
    context.TryCancel();
    finisher.join();
  }
  grpc::ClientContext context;
  v1::IngestResponse response;
  std::unique_ptr<grpc::ClientWriter<v1::IngestRequest>> writer;
  std::thread finisher;
  std::atomic<bool> done{false};
  std::atomic<int> code{-1};
  std::string message;
};

bool WaitFor(const std::function<bool()>& condition, double seconds) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!condition()) {
    if (SecondsSince(t0) > seconds) return false;
    ::usleep(10000);
  }
  return true;
}

TEST(AbuseTest, HeaderOnlyUploadsCannotLockOthersOutAndAreCancelledWhenIdle) {
  AbuseServer server("headers", {"--max-uploads", "4", "--max-uploads-per-client", "2",
                                 "--upload-idle-timeout", "2", "--upload-min-rate", "0"});
  ASSERT_GT(server.process->port, 0) << server.log();
  const long rss_before = ResidentKiB(server.process->pid);
  auto stub = server.Stub();
  std::vector<std::unique_ptr<HeldUpload>> held;
  for (int i = 0; i < 6; ++i) {
    // Each header claims the per-dataset maximum: nothing may be allocated for the claim.
    held.push_back(
        std::make_unique<HeldUpload>(stub.get(), "hold" + std::to_string(i), 10'000'000));
  }
  // Two are held, the other four refused at once, naming the per-client limit.
  ASSERT_TRUE(WaitFor(
      [&] {
        return std::count_if(held.begin(), held.end(),
                             [](const auto& h) { return h->done.load(); }) == 4;
      },
      10));
  for (const auto& h : held) {
    if (!h->done) continue;
    EXPECT_EQ(h->code, grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_NE(h->message.find("--max-uploads-per-client"), std::string::npos) << h->message;
  }
  Client good(server.target(), Token(kGood));
  ASSERT_EQ(good.ListDatasets().size(), 2u) << "the two held uploads are INGESTING";
  const long rss_held = ResidentKiB(server.process->pid);
  EXPECT_LT(rss_held - rss_before, 64 * 1024) << "KiB for two 10^7-point claims";

  // The well-behaved client uploads meanwhile, within 5 s.
  const auto t0 = std::chrono::steady_clock::now();
  IngestReady(good, "good", SmallTorus(500, 1));
  EXPECT_LT(SecondsSince(t0), 5.0);

  // Idle for 2 s: cancelled, their names freed.
  ASSERT_TRUE(WaitFor(
      [&] {
        return std::all_of(held.begin(), held.end(), [](const auto& h) { return h->done.load(); });
      },
      10));
  EXPECT_NE(server.log().find("upload cancelled: idle for"), std::string::npos) << server.log();
  const auto list = good.ListDatasets();
  ASSERT_EQ(list.size(), 1u);
  EXPECT_EQ(list[0].name(), "good");
  IngestReady(good, "hold0", SmallTorus(300, 2));
}

TEST(AbuseTest, TrickleUploadIsCancelledAndItsNameFreed) {
  AbuseServer server("trickle", {"--upload-idle-timeout", "1", "--upload-min-rate", "100000"});
  ASSERT_GT(server.process->port, 0) << server.log();
  auto stub = server.Stub();
  const auto t0 = std::chrono::steady_clock::now();
  HeldUpload trickle(stub.get(), "trickle", 0);
  v1::IngestRequest point;
  for (int a = 0; a < 3; ++a) point.mutable_chunk()->add_xyz(a);
  Client good(server.target(), Token(kGood));
  while (!trickle.done && SecondsSince(t0) < 10) {
    trickle.writer->Write(point);  // 24 bytes every 0.2 s
    // The good client is answered while the trickle runs.
    const auto t1 = std::chrono::steady_clock::now();
    good.ListDatasets();
    EXPECT_LT(SecondsSince(t1), 0.5);
    ::usleep(200000);
  }
  ASSERT_TRUE(trickle.done);
  EXPECT_LT(SecondsSince(t0), 5.0);
  EXPECT_NE(server.log().find("below --upload-min-rate"), std::string::npos) << server.log();
  IngestReady(good, "trickle", SmallTorus(300, 3));
}

TEST(AbuseTest, ViewStreamsPerClientAreCappedAndNeverReadStreamsStaySmall) {
  AbuseServer server("streams", {"--max-streams-per-client", "200", "--max-streams", "1000"});
  ASSERT_GT(server.process->port, 0) << server.log();
  Client good(server.target(), Token(kGood));
  const Points points = SmallTorus(20000, 5);
  IngestReady(good, "torus", points);
  const Eigen::Vector3d eye(3, 0, 1);
  const std::size_t set_bytes = good.GetSilhouette("torus", eye).size() * sizeof(PointId);

  // 200 streams over 3 connections (100 streams each at most), one view each, never read.
  std::vector<std::unique_ptr<v1::Silhouettes::Stub>> stubs;
  for (int c = 0; c < 3; ++c) stubs.push_back(server.Stub(c));
  struct Stream {
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReaderWriter<v1::ViewRequest, v1::SilhouetteDelta>> rw;
  };
  auto open = [&](std::size_t i) {
    auto s = std::make_unique<Stream>();
    s->context.AddMetadata("authorization", std::string("Bearer ") + kAbuser);
    s->rw = stubs[i % 3]->StreamSilhouettes(&s->context);
    v1::ViewRequest view;
    view.set_dataset("torus");
    view.set_seq(i);
    view.mutable_eye()->set_x(3);
    view.mutable_eye()->set_z(1);
    s->rw->Write(view);
    return s;
  };
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const long rss_before = ResidentKiB(server.process->pid);
  std::vector<std::unique_ptr<Stream>> streams;
  for (std::size_t i = 0; i < 200; ++i) streams.push_back(open(i));
  std::this_thread::sleep_for(std::chrono::seconds(2));  // every first delta computed and sent
  const long rss_after = ResidentKiB(server.process->pid);
  const double per_stream_kib = static_cast<double>(rss_after - rss_before) / streams.size();
  std::printf("never-read streams: %.1f KiB each (the set: %.1f KiB)\n", per_stream_kib,
              set_bytes / 1024.0);
  EXPECT_LE(per_stream_kib, 64 + set_bytes / 1024.0);

  // The 201st stream of the same client is refused, naming the limit.
  auto extra = open(200);
  v1::SilhouetteDelta delta;
  EXPECT_FALSE(extra->rw->Read(&delta));
  const grpc::Status refused = extra->rw->Finish();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(refused.error_message().find("--max-streams-per-client"), std::string::npos)
      << refused.error_message();

  // The good client streams meanwhile: every view answered within 250 ms, exactly.
  const auto truth = LocalEngine(points);
  auto mine = good.OpenViewStream("torus");
  const auto eyes = OrbitEyes(20);
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    const auto t0 = std::chrono::steady_clock::now();
    mine->Update(eyes[i], i);
    EXPECT_LT(SecondsSince(t0), 0.25) << "view " << i;
    EXPECT_EQ(mine->silhouette(), truth->BruteForce(eyes[i])) << "view " << i;
  }
  mine->Close();
  for (auto& s : streams) s->context.TryCancel();
}

// A viewer at its limit of one stream that closes it and opens the next as soon as the first one
// has ended is served every time: the slot is free before the stream's status goes out.
TEST(AbuseTest, AViewerReconnectingAtOnceIsNotRefusedForItsClosedStream) {
  AbuseServer server("reconnect", {"--max-streams-per-client", "1"});
  ASSERT_GT(server.process->port, 0) << server.log();
  Client good(server.target(), Token(kGood));
  IngestReady(good, "torus", SmallTorus(2000, 5));
  auto stub = server.Stub();
  for (int i = 0; i < 50; ++i) {
    grpc::ClientContext context;
    context.AddMetadata("authorization", std::string("Bearer ") + kGood);
    auto rw = stub->StreamSilhouettes(&context);
    v1::ViewRequest view;
    view.set_dataset("torus");
    view.set_seq(1);
    view.mutable_eye()->set_x(3);
    rw->Write(view);
    rw->WritesDone();
    v1::SilhouetteDelta delta;
    int deltas = 0;
    while (rw->Read(&delta)) ++deltas;
    const grpc::Status status = rw->Finish();
    ASSERT_TRUE(status.ok()) << "stream " << i << ": " << status.error_message();
    ASSERT_EQ(deltas, 1) << "stream " << i;
  }
}

TEST(AbuseTest, UnaryFloodFailsFastAndOthersStayFast) {
  AbuseServer server("flood", {"--max-queued-calls", "64", "--max-queued-calls-per-client", "16"});
  ASSERT_GT(server.process->port, 0) << server.log();
  Client good(server.target(), Token(kGood));
  IngestReady(good, "big", FibonacciSphere(200000));
  IngestReady(good, "small", SmallTorus(2500, 7));

  // The abuser: 256 threads, each calling GetSilhouette on the big dataset back to back for 3 s,
  // all on one connection.
  auto stub = server.Stub();
  const auto end = std::chrono::steady_clock::now() + std::chrono::seconds(3);
  std::atomic<int> ok{0}, exhausted{0};
  std::mutex mu;
  std::string refusal;
  std::vector<std::thread> abusers;
  for (int t = 0; t < 256; ++t) {
    abusers.emplace_back([&] {
      v1::GetSilhouetteRequest request;
      request.set_dataset("big");
      request.mutable_eye()->set_x(3);
      request.mutable_eye()->set_z(1);
      while (std::chrono::steady_clock::now() < end) {
        grpc::ClientContext context;
        context.AddMetadata("authorization", std::string("Bearer ") + kAbuser);
        v1::GetSilhouetteResponse response;
        const grpc::Status s = stub->GetSilhouette(&context, request, &response);
        if (s.ok()) ++ok;
        if (s.error_code() == grpc::StatusCode::RESOURCE_EXHAUSTED) {
          ++exhausted;
          std::lock_guard<std::mutex> lock(mu);
          refusal = s.error_message();
        }
      }
    });
  }
  // Meanwhile the good client's calls on the small dataset.
  std::this_thread::sleep_for(std::chrono::milliseconds(300));  // the flood is under way
  std::vector<double> latencies;
  const Eigen::Vector3d eye(3, 0, 1);
  while (std::chrono::steady_clock::now() < end - std::chrono::milliseconds(200)) {
    const auto t0 = std::chrono::steady_clock::now();
    good.GetSilhouette("small", eye);
    latencies.push_back(SecondsSince(t0));
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  for (auto& t : abusers) t.join();
  std::sort(latencies.begin(), latencies.end());
  ASSERT_GE(latencies.size(), 20u);
  const double p90 = latencies[latencies.size() * 9 / 10];
  std::printf(
      "flood: %d answered, %d refused; good client p90 %.1f ms, max %.1f ms over %zu calls\n",
      ok.load(), exhausted.load(), p90 * 1000, latencies.back() * 1000, latencies.size());
  EXPECT_LT(p90, 0.3);
  EXPECT_GT(exhausted.load(), 0);
  EXPECT_NE(refusal.find("--max-queued-calls-per-client"), std::string::npos) << refusal;
}

TEST(AbuseTest, IdleConnectionsAreClosed) {
  AbuseServer server("idle", {"--idle-timeout", "1"});
  ASSERT_GT(server.process->port, 0) << server.log();
  auto channel = CreateChannel(server.target(), Token(kGood), grpc::ChannelArguments());
  auto stub = v1::Silhouettes::NewStub(channel);
  grpc::ClientContext context;
  v1::ListDatasetsResponse response;
  ASSERT_TRUE(stub->ListDatasets(&context, {}, &response).ok());
  EXPECT_EQ(channel->GetState(false), GRPC_CHANNEL_READY);
  // The server closes the connection once it has been idle for 1 s.
  EXPECT_TRUE(WaitFor([&] { return channel->GetState(false) != GRPC_CHANNEL_READY; }, 5));
  Client good(server.target(), Token(kGood));
  EXPECT_TRUE(good.ListDatasets().empty());
}

}  // namespace
}  // namespace ptsil::testing
