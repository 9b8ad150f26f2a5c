// A viewer that reads far slower than it sends, against the real ptsil-server binary: the server
// must skip superseded views (counted in `coalesced`) instead of queueing a delta per view, so its
// memory stays flat, and the deltas that do arrive still reproduce the silhouette exactly.

#include <signal.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <iostream>
#include <sstream>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "ptsil/v1/ptsil.grpc.pb.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kSendHz = 60;
constexpr int kSendSeconds = 16;
constexpr int kViews = kSendHz * kSendSeconds;  // 1° per view: 2.7 turns
constexpr int kSlowReads = kSendSeconds - 1;    // one at t = 1 s, 2 s, ... while sending
constexpr int kWarmUpSeconds = 3;
constexpr int kClientWindowBytes = 16 * 1024;

Eigen::Vector3d FromProto(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }

// Kills the server if the test ends before it has been stopped and reaped.
struct ServerProcess {
  pid_t pid = -1;
  ~ServerProcess() {
    if (pid > 0) {
      ::kill(pid, SIGKILL);
      WaitExit(pid);
    }
  }
};

// Applies `d` to the sorted set `held` with the client library's checks; false (with a test
// failure) if it does not apply.
bool Apply(const v1::SilhouetteDelta& d, std::vector<PointId>* held) {
  std::vector<Arc> arcs;
  try {
    ApplyDelta(d, held, &arcs);
  } catch (const ClientError& e) {
    ADD_FAILURE() << "seq " << d.seq() << ": " << e.what();
    return false;
  }
  return true;
}

TEST(SlowConsumerTest, ServerSkipsViewsInsteadOfQueueingAndDeltasStayExact) {
  TempDir dir("slow");
  const std::string log = dir.path() + "/server.log";
  ServerProcess server;
  // Without transparent huge pages, so that the RSS below measures allocations only (Spawn).
  server.pid = Spawn({"--listen", "127.0.0.1:0", "--data-dir", dir.path() + "/data", "--threads",
                      "2", "--log-level", "info"},
                     log, /*huge_pages=*/false);
  const int port = LoggedPort(log);
  ASSERT_GT(port, 0) << Slurp(log);
  const std::string target = "127.0.0.1:" + std::to_string(port);
  Client client(target);

  SyntheticOptions o;  // what the server generates for `demo`
  o.n = 100000;
  o.seed = 1;
  const auto truth = LocalEngine(MakeDemoSolid(o).points);
  ASSERT_EQ(client.Watch("demo").state(), v1::DATASET_STATE_READY) << Slurp(log);

  const v1::DatasetStats stats = client.GetDataset("demo").stats();
  const Eigen::Vector3d lo = FromProto(stats.bounds_min()), hi = FromProto(stats.bounds_max());
  const Eigen::Vector3d centre = (lo + hi) / 2;
  const double radius = 2.5 * (hi - lo).norm() / 2;
  ASSERT_GT(radius, 0);
  std::vector<Eigen::Vector3d> eyes;
  for (int i = 0; i < kViews; ++i) {
    const double a = i * kPi / 180, elevation = 20 * kPi / 180;
    eyes.push_back(centre + radius * Eigen::Vector3d(std::cos(a) * std::cos(elevation),
                                                     std::sin(a) * std::cos(elevation),
                                                     std::sin(elevation)));
  }

  // What the client's own gRPC buffers is out of the server's hands: with the default channel
  // its HTTP/2 receive window grows by BDP probing until it holds all ~1.2 MB of deltas of this
  // run, so the server never has to skip one. A fixed 16 KiB window holds a few dozen deltas and
  // makes the server's side show within seconds.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, kClientWindowBytes);
  auto stub = v1::Silhouettes::NewStub(
      grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext context;
  // Bounds the test if the server stops answering; the stream needs about 17 s.
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
  auto stream = stub->StreamSilhouettes(&context);
  const Clock::time_point t0 = Clock::now();

  // gRPC allows one Write and one Read at a time on a stream, each from its own thread.
  std::atomic<int> sent{0};
  std::thread sender([&] {
    for (int i = 0; i < kViews; ++i) {
      std::this_thread::sleep_until(t0 + std::chrono::microseconds(1000000LL * i / kSendHz));
      v1::ViewRequest r;
      if (i == 0) r.set_dataset("demo");
      r.set_seq(i);
      r.mutable_eye()->set_x(eyes[i].x());
      r.mutable_eye()->set_y(eyes[i].y());
      r.mutable_eye()->set_z(eyes[i].z());
      if (!stream->Write(r)) return;
      sent = i + 1;
    }
  });

  std::vector<PointId> held;
  std::uint64_t answered = 0, coalesced = 0, last_seq = 0;
  bool applied = true;
  auto read_one = [&]() {
    v1::SilhouetteDelta d;
    if (!stream->Read(&d)) return false;
    EXPECT_TRUE(answered == 0 || d.seq() > last_seq) << "deltas answer views in order";
    EXPECT_LT(d.seq(), static_cast<std::uint64_t>(kViews));
    last_seq = d.seq();
    ++answered;
    coalesced += d.coalesced();
    applied = applied && Apply(d, &held);
    // Each delta, however many views it skipped, brings the set to that of the view it answers
    // (26 ms a check; past kViews / 4 deltas the test fails anyway).
    if (applied && d.seq() < eyes.size() && answered <= kViews / 4) {
      EXPECT_EQ(held, truth->BruteForce(eyes[d.seq()])) << "after seq " << d.seq();
    }
    return true;
  };

  // The slow consumer: one delta per second while the sender runs at 60 Hz.
  std::vector<long> rss_kib;  // the server's VmRSS at t = 1 s, 2 s, ...
  long warm_kib = -1;
  for (int k = 1; k <= kSlowReads; ++k) {
    std::this_thread::sleep_until(t0 + std::chrono::seconds(k));
    rss_kib.push_back(ResidentKiB(server.pid));
    if (k == kWarmUpSeconds) warm_kib = rss_kib.back();
    if (!read_one()) break;
  }
  const std::uint64_t answered_slowly = answered;
  sender.join();
  const long end_kib = ResidentKiB(server.pid);
  const double sending_s = std::chrono::duration<double>(Clock::now() - t0).count();

  stream->WritesDone();
  while (read_one()) {
  }
  const grpc::Status status = stream->Finish();
  ASSERT_TRUE(status.ok()) << status.error_code() << ": " << status.error_message();

  std::ostringstream trace;
  for (const long kib : rss_kib) trace << ' ' << kib;
  std::cout << "sent " << sent << " views in " << sending_s << " s; answered " << answered << " ("
            << answered_slowly << " slowly, " << answered - answered_slowly
            << " after the half-close), coalesced " << coalesced << "; server RSS KiB by second"
            << trace.str() << ", end " << end_kib << std::endl;

  ASSERT_EQ(sent, kViews);
  ASSERT_EQ(answered_slowly, static_cast<std::uint64_t>(kSlowReads));
  EXPECT_EQ(answered + coalesced, static_cast<std::uint64_t>(kViews))
      << "every view is answered or counted as skipped";
  // Queueing would answer every view; skipping leaves, besides the slow reads, only the deltas
  // that fit in the client's window and the last one (37-62 answered in all, as measured).
  EXPECT_LT(answered, static_cast<std::uint64_t>(kViews / 4));
  EXPECT_GT(coalesced, static_cast<std::uint64_t>(3 * kViews / 4));

  ASSERT_GT(warm_kib, 0);
  ASSERT_GT(end_kib, 0);
  // Measured: 16-40 KiB from t = 3 s to the end. A delta queued per view would keep the ~1.2 MB
  // that the default-window run delivers; part of it could hide in heap freed after the demo's
  // preprocessing, which is why the counts above are the sharper check.
  // Under AddressSanitizer freed memory sits in its quarantine (up to 256 MiB) by design, so RSS
  // says nothing there about queueing; the counts above still do.
#if !defined(__SANITIZE_ADDRESS__)
  EXPECT_LT(end_kib - warm_kib, 1024) << "server RSS KiB by second:" << trace.str();
#endif

  ASSERT_TRUE(applied);
  EXPECT_EQ(last_seq, static_cast<std::uint64_t>(kViews - 1)) << "the newest view is answered";
  const Eigen::Vector3d& last_eye = eyes[kViews - 1];
  EXPECT_EQ(held, client.GetSilhouette("demo", last_eye));
  EXPECT_EQ(held, truth->BruteForce(last_eye));

  ASSERT_EQ(::kill(server.pid, SIGTERM), 0);
  EXPECT_EQ(WaitExit(server.pid), 0) << Slurp(log);
  server.pid = -1;
}

}  // namespace
}  // namespace ptsil::testing
