// --max-connections and --max-connections-per-client through the real ptsil-server binary on
// 127.0.0.1. Idle TCP connections come from other loopback addresses (127.0.0.2, ...), which the
// server sees as other clients than the well-behaved one on 127.0.0.1. Past a cap, a connection is
// closed as soon as it is accepted; closing held connections makes room again; a client whose
// connection fits is served within 2 s while the idle ones stay open. The web endpoint's
// connections count together with gRPC's; the metrics endpoint holds a fixed number of
// descriptors however many connect to it.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "scrape_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

// A TCP connection from `source` (a loopback address) to 127.0.0.1:port that sends nothing.
int ConnectFrom(const std::string& source, int port) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  EXPECT_GE(fd, 0);
  sockaddr_in from{};
  from.sin_family = AF_INET;
  ::inet_pton(AF_INET, source.c_str(), &from.sin_addr);
  EXPECT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&from), sizeof from), 0) << errno;
  sockaddr_in to{};
  to.sin_family = AF_INET;
  to.sin_port = htons(static_cast<std::uint16_t>(port));
  ::inet_pton(AF_INET, "127.0.0.1", &to.sin_addr);
  EXPECT_EQ(::connect(fd, reinterpret_cast<sockaddr*>(&to), sizeof to), 0) << errno;
  return fd;
}

// Whether the server closed `fd` (end-of-file or a reset; it never sends on these).
bool Closed(int fd) {
  char c;
  const ssize_t r = ::recv(fd, &c, 1, MSG_DONTWAIT | MSG_PEEK);
  return r == 0 || (r < 0 && errno != EAGAIN && errno != EWOULDBLOCK);
}

// Idle connections from one address: opened, then counted once the server has decided on each.
class IdleConnections {
 public:
  IdleConnections(const std::string& source, int port, int count) {
    for (int i = 0; i < count; ++i) fds_.push_back(ConnectFrom(source, port));
  }
  ~IdleConnections() { CloseFirst(static_cast<int>(fds_.size())); }
  /// How many are still open once `expected_closed` of them were closed (waiting up to 5 s for
  /// that), after a further 0.5 s in which no other may close.
  int Open(int expected_closed) const {
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(5);
    while (CountClosed() < expected_closed && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(500));
    return static_cast<int>(fds_.size()) - CountClosed();
  }
  /// Closes the first n still-open connections on this side, then gives the server 0.3 s to
  /// read their ends and close its side.
  void CloseFirst(int n) {
    for (auto it = fds_.begin(); it != fds_.end() && n > 0;) {
      if (!Closed(*it)) --n;
      ::close(*it);
      it = fds_.erase(it);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(300));
  }

 private:
  int CountClosed() const {
    int closed = 0;
    for (const int fd : fds_) closed += Closed(fd);
    return closed;
  }
  std::vector<int> fds_;
};

// A stub on a connection of its own (no subchannel shared with other channels) that tries to
// connect once within a call's 2 s, so that each refusal the server counts is one call's.
std::unique_ptr<v1::Silhouettes::Stub> OwnConnection(const std::string& target) {
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 10000);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 10000);
  return v1::Silhouettes::NewStub(
      grpc::CreateCustomChannel(target, grpc::InsecureChannelCredentials(), args));
}

// One GetSilhouette on a new connection within 2 s: its status, and the ids into *ids.
grpc::Status Served(const std::string& target, const Eigen::Vector3d& eye,
                    std::vector<PointId>* ids) {
  auto stub = OwnConnection(target);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  v1::GetSilhouetteRequest request;
  request.set_dataset("torus");
  request.mutable_eye()->set_x(eye.x());
  request.mutable_eye()->set_y(eye.y());
  request.mutable_eye()->set_z(eye.z());
  v1::GetSilhouetteResponse response;
  const grpc::Status status = stub->GetSilhouette(&context, request, &response);
  ids->assign(response.silhouette().begin(), response.silhouette().end());
  return status;
}

// A client on a new connection is served within 2 s, with exactly `expected`.
void ExpectServedWithin2s(const std::string& target, const Eigen::Vector3d& eye,
                          const std::vector<PointId>& expected) {
  std::vector<PointId> ids;
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status served = Served(target, eye, &ids);
  EXPECT_TRUE(served.ok()) << served.error_message();
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0);
  EXPECT_EQ(ids, expected);
}

TEST(ConnectionCapTest, ConnectionsPastTheCapsAreClosedAndAnotherClientIsServed) {
  TempDir dir("connections");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--max-connections", "64", "--max-connections-per-client", "24"});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  EXPECT_NE(Slurp(server.log).find("connections capped at 64 (--max-connections), 24 per client"),
            std::string::npos)
      << Slurp(server.log);
  const Points points = SmallTorus();
  {
    Client client(server.target());
    IngestReady(client, "torus", points);
  }
  const auto truth = LocalEngine(points);
  const Eigen::Vector3d eye(3, 1, 1);
  std::vector<PointId> ids;

  // 100 idle connections from one address: 24 are held, the other 76 are closed at once.
  IdleConnections flood("127.0.0.2", server.port, 100);
  EXPECT_EQ(flood.Open(76), 24);
  // Another client is served on a new connection, within 2 s.
  ExpectServedWithin2s(server.target(), eye, truth->BruteForce(eye));
  EXPECT_EQ(flood.Open(76), 24) << "the idle ones stay open meanwhile";

  // Closing held connections makes room for as many: 10 closed, of 12 new ones 10 are held.
  flood.CloseFirst(10);
  IdleConnections more("127.0.0.2", server.port, 12);
  EXPECT_EQ(more.Open(2), 10);

  // The overall cap: 24 more from 127.0.0.3 fit, then of 24 from 127.0.0.4 only those up to 64
  // (24 + 24 held, the client's connection, if still open, and these).
  IdleConnections third("127.0.0.3", server.port, 24);
  EXPECT_EQ(third.Open(0), 24);
  IdleConnections fourth("127.0.0.4", server.port, 24);
  const int fourth_open = fourth.Open(24 - 16);
  EXPECT_GE(fourth_open, 15);
  EXPECT_LE(fourth_open, 16);
  // Full: a new connection is refused (UNAVAILABLE), even from 127.0.0.1, and the log says why.
  EXPECT_EQ(Served(server.target(), eye, &ids).error_code(), grpc::StatusCode::UNAVAILABLE);
  EXPECT_NE(Slurp(server.log).find("refused: 64 connections open (--max-connections 64)"),
            std::string::npos)
      << Slurp(server.log);
  // Room again once some close.
  fourth.CloseFirst(fourth_open);
  const grpc::Status again = Served(server.target(), eye, &ids);
  EXPECT_TRUE(again.ok()) << again.error_message();
  EXPECT_EQ(ids, truth->BruteForce(eye));
}

// The web endpoint's connections count against the same caps as gRPC's, per client and overall,
// and the metrics show the connections open and every refusal by the cap that made it.
TEST(ConnectionCapTest, WebConnectionsCountWithGrpcOnesAndRefusalsShowInTheMetrics) {
  TempDir dir("connections-web");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--max-connections", "40", "--max-connections-per-client", "16",
                        "--http-listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0"});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  const int web = WebPort(server.log), metrics = MetricsPort(server.log);
  ASSERT_GT(web, 0) << Slurp(server.log);
  ASSERT_GT(metrics, 0) << Slurp(server.log);
  auto scrape = [&] { return Scrape(HttpGet(metrics, "/metrics")); };
  auto per_client = [](const Scrape& s) {
    return s("ptsil_limit_rejections_total", {{"limit", "--max-connections-per-client"}});
  };
  auto overall = [](const Scrape& s) {
    return s("ptsil_limit_rejections_total", {{"limit", "--max-connections"}});
  };
  // Once the connections the test closed are gone, exactly `n` are open.
  auto open_becomes = [&](double n) {
    return Eventually([&] { return scrape()("ptsil_connections_open") == n; });
  };
  const Scrape s0 = scrape();
  EXPECT_EQ(per_client(s0), 0) << s0.text();
  EXPECT_EQ(overall(s0), 0) << s0.text();
  const Points points = SmallTorus();
  {
    Client client(server.target());
    IngestReady(client, "torus", points);
  }
  EXPECT_TRUE(open_becomes(0)) << scrape().text();
  const auto truth = LocalEngine(points);
  const Eigen::Vector3d eye(3, 1, 1);
  std::vector<PointId> ids;

  // 30 idle web connections from one address: 16 are held, the other 14 are closed at once.
  const auto t0 = std::chrono::steady_clock::now();
  IdleConnections web_flood("127.0.0.2", web, 30);
  EXPECT_EQ(web_flood.Open(14), 16);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 5.0)
      << "closed as accepted, not after the 30 s request timeout";
  EXPECT_NE(Slurp(server.log).find("(--max-connections-per-client 16)"), std::string::npos)
      << Slurp(server.log);
  // The same address's gRPC connection is past its cap too: both kinds count per client.
  IdleConnections grpc_same("127.0.0.2", server.port, 1);
  EXPECT_EQ(grpc_same.Open(1), 0);
  // A well-behaved client is served on a new connection within 2 s, exactly as brute force.
  ExpectServedWithin2s(server.target(), eye, truth->BruteForce(eye));
  EXPECT_TRUE(open_becomes(16)) << scrape().text();  // its connection closed with its channel
  const Scrape s1 = scrape();
  EXPECT_EQ(per_client(s1), 15) << s1.text();
  EXPECT_EQ(overall(s1), 0) << s1.text();

  // The overall cap, 40: 16 idle gRPC connections from 127.0.0.3 fit, then of 16 from 127.0.0.4
  // only 8 (16 web + 16 + 8).
  IdleConnections grpc_third("127.0.0.3", server.port, 16);
  EXPECT_EQ(grpc_third.Open(0), 16);
  IdleConnections grpc_fourth("127.0.0.4", server.port, 16);
  EXPECT_EQ(grpc_fourth.Open(8), 8);
  // Full: a new gRPC connection is refused (UNAVAILABLE) even from 127.0.0.1, and so is a new
  // web connection.
  EXPECT_EQ(Served(server.target(), eye, &ids).error_code(), grpc::StatusCode::UNAVAILABLE);
  IdleConnections web_fifth("127.0.0.5", web, 1);
  EXPECT_EQ(web_fifth.Open(1), 0);
  EXPECT_NE(Slurp(server.log).find("refused: 40 connections open (--max-connections 40)"),
            std::string::npos)
      << Slurp(server.log);
  const Scrape s2 = scrape();
  EXPECT_EQ(s2("ptsil_connections_open"), 40) << s2.text();
  EXPECT_EQ(per_client(s2), 15) << s2.text();
  EXPECT_EQ(overall(s2), 8 + 1 + 1) << s2.text();

  // Closing web connections makes room for gRPC ones, and the other way round.
  web_flood.CloseFirst(4);
  EXPECT_TRUE(open_becomes(36)) << scrape().text();
  const grpc::Status again = Served(server.target(), eye, &ids);
  EXPECT_TRUE(again.ok()) << again.error_message();
  EXPECT_EQ(ids, truth->BruteForce(eye));
  EXPECT_TRUE(open_becomes(36)) << scrape().text();
  IdleConnections web_refill("127.0.0.5", web, 4);
  EXPECT_EQ(web_refill.Open(0), 4);
  std::string status;
  HttpGet(web, "/v1/datasets", &status);
  EXPECT_EQ(status, "") << "full again: closed before the request is read";
  grpc_fourth.CloseFirst(8);
  const std::string datasets = HttpGet(web, "/v1/datasets", &status);
  EXPECT_NE(status.find(" 200 "), std::string::npos) << status;
  EXPECT_NE(datasets.find("\"torus\""), std::string::npos) << datasets;
  const Scrape s3 = scrape();
  EXPECT_EQ(per_client(s3), 15) << s3.text();
  EXPECT_EQ(overall(s3), 8 + 1 + 1 + 1) << s3.text();
}

// civetweb, which serves /metrics, has no accept hook for the cap; its options bound the
// descriptors it holds instead (metrics.h): 2 worker threads, a queue of 2 and the one its
// accept thread holds while the queue is full, each waiting at most 2 s for a request.
TEST(ConnectionCapTest, MetricsEndpointHoldsAFixedNumberOfDescriptors) {
  TempDir dir("connections-metrics");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--metrics-listen", "127.0.0.1:0"});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  const int metrics = MetricsPort(server.log);
  ASSERT_GT(metrics, 0) << Slurp(server.log);
  ASSERT_GE(Scrape(HttpGet(metrics, "/metrics"))("ptsil_uploads_in_flight"), 0);
  // The fewest over 0.5 s: the server may close a scrape's socket a moment after the client.
  int before = OpenDescriptors(server.pid);
  for (int i = 0; i < 25; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    before = std::min(before, OpenDescriptors(server.pid));
  }
  ASSERT_GT(before, 0);

  // 200 idle connections: the server holds at most 5 more descriptors, also while the workers
  // time theirs out (after 2 s) and take the next ones.
  {
    IdleConnections flood("127.0.0.2", metrics, 200);
    int most = 0;
    for (int i = 0; i < 30; ++i) {  // 3 s
      most = std::max(most, OpenDescriptors(server.pid) - before);
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    EXPECT_GE(most, 1) << "the first ones are accepted";
    EXPECT_LE(most, 5);
    // The first ones accepted have timed out: closed by the server.
    EXPECT_LE(flood.Open(2), 198);
  }
  // Once they are closed, a scrape is answered at once, and the descriptors are given back.
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_GE(Scrape(HttpGet(metrics, "/metrics"))("ptsil_uploads_in_flight"), 0);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0);
  EXPECT_TRUE(Eventually([&] { return OpenDescriptors(server.pid) <= before; }, 5))
      << OpenDescriptors(server.pid) << " open, " << before << " before";

  // Idle connections held open are closed after 2 s each, two at a time, and then another
  // client's scrape, waiting behind them, is answered.
  IdleConnections held("127.0.0.3", metrics, 5);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  const auto t1 = std::chrono::steady_clock::now();
  const Scrape late(HttpGet(metrics, "/metrics", nullptr, 20));
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  EXPECT_GE(late("ptsil_uploads_in_flight"), 0) << late.text();
  EXPECT_GT(waited, 3.0) << "it waited behind the idle ones";
  EXPECT_LT(waited, 10.0);
  EXPECT_EQ(held.Open(5), 0) << "the server timed them all out";
}

TEST(ConnectionCapTest, FlagsAreChecked) {
  TempDir dir("connections-flags");
  for (const char* flag : {"--max-connections", "--max-connections-per-client"}) {
    const std::string log = dir.path() + "/bad.log";
    EXPECT_EQ(WaitExitFor(Spawn({flag, "0", "--data-dir", dir.path() + "/a"}, log), 20), 2);
    EXPECT_NE(Slurp(log).find(flag), std::string::npos) << Slurp(log);
  }
  // The default: 7/8 of the open-file limit, which the server raised to its hard maximum.
  ServerProcess server(dir.path() + "/b", dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  EXPECT_NE(Slurp(server.log).find("connections capped at "), std::string::npos)
      << Slurp(server.log);
}

}  // namespace
}  // namespace ptsil::testing
