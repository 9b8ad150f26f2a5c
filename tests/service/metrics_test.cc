// --metrics-listen through the real ptsil-server binary on 127.0.0.1: /metrics is scraped over
// HTTP, and each metric moves as the calls the test makes say it must (counted by the test).

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <map>
#include <optional>
#include <regex>
#include <sstream>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "scrape_util.h"
#include "service_test_util.h"
#include "upload_util.h"

namespace ptsil::testing {
namespace {

constexpr char kService[] = "ptsil.v1.Silhouettes/";

std::map<std::string, std::string> Rpc(const std::string& method, const std::string& code) {
  return {{"method", kService + method}, {"code", code}, {"transport", "grpc"}};
}

TEST(MetricsTest, ScrapedValuesFollowTheCalls) {
  TempDir dir("metrics");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--metrics-listen", "127.0.0.1:0", "--max-uploads-per-client", "1"});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  const int port = MetricsPort(server.log);
  ASSERT_GT(port, 0) << Slurp(server.log);
  auto scrape = [&] { return Scrape(HttpGet(port, "/metrics")); };

  const Scrape s0 = scrape();
  ASSERT_EQ(s0("ptsil_uploads_in_flight"), 0) << s0.text();
  EXPECT_EQ(s0("ptsil_limit_rejections_total", {{"limit", "--max-uploads-per-client"}}), 0)
      << s0.text();
  EXPECT_EQ(s0("ptsil_delta_seconds_count"), 0) << s0.text();
  EXPECT_FALSE(s0.Get("ptsil_dataset_resident_bytes").has_value()) << "no datasets yet";
  EXPECT_GT(s0("ptsil_memory_budget_bytes"), 0) << "the default budget: 3/4 of RAM";

  // One upload: one OK Ingest, and the dataset's resident bytes hold at least its points.
  Client client(server.target());
  const Points torus = SmallTorus(1500, 4);
  IngestReady(client, "torus", torus);
  Scrape s = scrape();
  EXPECT_EQ(s("ptsil_rpcs_total", Rpc("Ingest", "OK")), 1) << s.text();
  EXPECT_GE(s("ptsil_dataset_resident_bytes", {{"dataset", "torus"}}),
            static_cast<double>(torus.size() * sizeof(Eigen::Vector3d)))
      << s.text();
  const double watches =
      s("ptsil_rpcs_total", {{"method", std::string(kService) + "WatchDataset"}});
  EXPECT_GE(watches, 1) << s.text();

  // Calls by code: three NOT_FOUND GetDataset calls, two INVALID_ARGUMENT GetSilhouette ones
  // and one OK.
  for (int i = 0; i < 3; ++i) EXPECT_EQ(CodeOf([&] { client.GetDataset("nope"); }), 5);
  const Eigen::Vector3d nowhere(std::nan(""), 0, 0), eye(3, 0, 1);
  for (int i = 0; i < 2; ++i) {
    EXPECT_EQ(CodeOf([&] { client.GetSilhouette("torus", nowhere); }), 3);
  }
  client.GetSilhouette("torus", eye);
  s = scrape();
  EXPECT_EQ(s("ptsil_rpcs_total", Rpc("GetDataset", "NOT_FOUND")), 3) << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total", Rpc("GetSilhouette", "INVALID_ARGUMENT")), 2) << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total", Rpc("GetSilhouette", "OK")), 1) << s.text();

  // A view stream: open while it is, one histogram sample per delta, and the coalesced views the
  // deltas themselves report.
  const std::string stream_method = std::string(kService) + "StreamSilhouettes";
  std::uint64_t deltas = 0, coalesced = 0;
  {
    auto stream = client.OpenViewStream("torus");
    const auto eyes = OrbitEyes(12);
    for (std::size_t i = 0; i < 6; ++i) {
      const v1::SilhouetteDelta d = stream->Update(eyes[i], i);
      ++deltas;
      coalesced += d.coalesced();
    }
    s = scrape();
    EXPECT_EQ(s("ptsil_open_streams", {{"method", stream_method}}), 1) << s.text();
    // A burst without waiting: the server may skip views; it says how many it did.
    for (std::size_t i = 6; i < eyes.size(); ++i) ASSERT_TRUE(stream->Send(eyes[i], i));
    v1::SilhouetteDelta d;
    do {
      ASSERT_TRUE(stream->Receive(&d));
      ++deltas;
      coalesced += d.coalesced();
    } while (d.seq() != eyes.size() - 1);
    stream->Close();
  }
  ASSERT_TRUE(Eventually([&] {
    return scrape()("ptsil_open_streams", {{"method", stream_method}}) == 0;
  })) << scrape().text();
  s = scrape();
  const std::map<std::string, std::string> grpc = {{"transport", "grpc"}};
  EXPECT_EQ(s("ptsil_delta_seconds_count", grpc), static_cast<double>(deltas)) << s.text();
  EXPECT_GT(s("ptsil_delta_seconds_sum", grpc), 0) << s.text();
  EXPECT_EQ(s("ptsil_delta_seconds_bucket", {{"le", "+Inf"}, {"transport", "grpc"}}),
            static_cast<double>(deltas));
  EXPECT_EQ(s("ptsil_coalesced_views_total", grpc), static_cast<double>(coalesced)) << s.text();
  // None of it is the web endpoint's (tests/service/web_endpoint_test.cc counts those).
  EXPECT_EQ(s("ptsil_delta_seconds_count", {{"transport", "websocket"}}), 0) << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total", Rpc("StreamSilhouettes", "OK")), 1) << s.text();

  // An upload in flight, and a second one from the same client refused by its limit.
  HeaderOnlyUpload held(server.target(), "held");
  ASSERT_TRUE(held.sent());
  ASSERT_TRUE(Eventually([&] { return scrape()("ptsil_uploads_in_flight") == 1; }))
      << scrape().text();
  EXPECT_EQ(scrape()("ptsil_upload_reserved_bytes"), 0) << "a header reserves nothing";
  {
    auto stub = v1::Silhouettes::NewStub(
        grpc::CreateChannel(server.target(), grpc::InsecureChannelCredentials()));
    grpc::ClientContext context;
    v1::IngestResponse response;
    auto second = stub->Ingest(&context, &response);
    v1::IngestRequest header;
    header.mutable_header()->set_name("second");
    second->Write(header);
    second->WritesDone();
    EXPECT_EQ(second->Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  }
  s = scrape();
  EXPECT_EQ(s("ptsil_limit_rejections_total", {{"limit", "--max-uploads-per-client"}}), 1)
      << s.text();
  // The refused call is counted, and its stream closed, on the server after its status reached
  // the client.
  const std::map<std::string, std::string> ingest = {{"method", std::string(kService) + "Ingest"}};
  EXPECT_TRUE(Eventually([&] {
    const Scrape now = scrape();
    return now("ptsil_rpcs_total", Rpc("Ingest", "RESOURCE_EXHAUSTED")) == 1 &&
           now("ptsil_open_streams", ingest) == 1;
  })) << scrape().text();
  held.Cancel();
  ASSERT_TRUE(Eventually([&] { return scrape()("ptsil_uploads_in_flight") == 0; }))
      << scrape().text();

  // Deleted: its resident bytes are gone from the scrape.
  client.DeleteDataset("torus");
  s = scrape();
  EXPECT_FALSE(s.Get("ptsil_dataset_resident_bytes", {{"dataset", "torus"}}).has_value())
      << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total", Rpc("DeleteDataset", "OK")), 1) << s.text();

  std::string status;
  HttpGet(port, "/nothing-here", &status);
  EXPECT_NE(status.find("404"), std::string::npos) << status;
}

TEST(MetricsTest, MetricsAddressIsCheckedAndOffHostNeedsInsecure) {
  TempDir dir("metrics-flags");
  const std::string log = dir.path() + "/bad.log";
  EXPECT_EQ(WaitExitFor(Spawn({"--metrics-listen", "127.0.0.1:99999", "--data-dir",
                               dir.path() + "/a", "--no-demo"},
                              log),
                        20),
            2);
  EXPECT_NE(Slurp(log).find("--metrics-listen: "), std::string::npos) << Slurp(log);
  ServerProcess open(dir.path() + "/b", dir.path() + "/open.log",
                     {"--metrics-listen", "0.0.0.0:0"});
  EXPECT_EQ(open.ExitStatus(20), 1) << Slurp(open.log);
  EXPECT_NE(Slurp(open.log).find("refusing to serve metrics on 0.0.0.0:0"), std::string::npos)
      << Slurp(open.log);
  // The port is taken by another listener: the server says so and exits.
  ServerProcess first(dir.path() + "/c", dir.path() + "/first.log",
                      {"--metrics-listen", "127.0.0.1:0"});
  const int taken = MetricsPort(first.log);
  ASSERT_GT(taken, 0) << Slurp(first.log);
  ServerProcess second(dir.path() + "/d", dir.path() + "/second.log",
                       {"--metrics-listen", "127.0.0.1:" + std::to_string(taken)});
  EXPECT_EQ(second.ExitStatus(20), 1) << Slurp(second.log);
  EXPECT_NE(Slurp(second.log).find("--metrics-listen: cannot listen on"), std::string::npos)
      << Slurp(second.log);
}

}  // namespace
}  // namespace ptsil::testing
