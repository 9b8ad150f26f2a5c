// --memory-budget through the real ptsil-server binary on 127.0.0.1: resident datasets plus the
// bytes uploads in flight have received stay within it; a header's claim reserves nothing; an
// upload that would pass it fails with RESOURCE_EXHAUSTED naming the flag, leaves nothing and
// gives its bytes back, while another client is still served.

#include <chrono>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "service_test_util.h"
#include "upload_util.h"

namespace ptsil::testing {
namespace {

// The resident bytes of `points` as dataset `name` once READY, on a server without a budget.
std::uint64_t ResidentOf(const std::string& dir, const Points& points) {
  ServerProcess server(dir + "/measure", dir + "/measure.log");
  EXPECT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target());
  return IngestReady(client, "measure", points).stats().resident_bytes();
}

bool Listed(Client& client, const std::string& name) {
  for (const auto& d : client.ListDatasets()) {
    if (d.name() == name) return true;
  }
  return false;
}

TEST(MemoryBudgetTest, UploadsReserveAsBytesArriveAndTheBudgetHolds) {
  TempDir dir("budget");
  const Points a = SmallTorus(20000, 5);
  const std::uint64_t resident = ResidentOf(dir.path(), a);
  ASSERT_GT(resident, a.size() * sizeof(Eigen::Vector3d));
  // Room for `a` READY plus 600 kB: another 20 000-point upload (480 kB) fits while it streams.
  const std::uint64_t budget = resident + 600000;
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--memory-budget", std::to_string(budget)});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target()), other(server.target());
  IngestReady(client, "a", a);
  EXPECT_EQ(client.GetDataset("a").stats().resident_bytes(), resident);

  // A header claiming 10^7 points reserves nothing: the next upload still fits beside it.
  HeaderOnlyUpload claim(server.target(), "claim", 10'000'000);
  ASSERT_TRUE(claim.sent());
  IngestReady(client, "b", SmallTorus(20000, 6));

  // Now the datasets alone pass the budget: the next upload is refused at its first chunk,
  // naming the flag, and leaves nothing behind; another client is served meanwhile.
  const Points c = SmallTorus(1000, 7);
  const std::string message = MessageOf([&] { client.Ingest("c", c); });
  EXPECT_EQ(CodeOf([&] { client.Ingest("c", c); }), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(message.find("--memory-budget"), std::string::npos) << message;
  EXPECT_FALSE(Listed(client, "c"));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(other.GetSilhouette("a", Eigen::Vector3d(3, 0, 1)).empty());
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0);

  // A delete frees its share.
  client.DeleteDataset("b");
  IngestReady(client, "c", c);

  // An upload larger than what is left fails part way, after some of its chunks were taken,
  // and gives back what it had reserved: a smaller upload fits afterwards.
  const Points d = SmallTorus(50000, 8);  // 1.2 MB of coordinates, 5000 points a chunk
  std::string refused;
  try {
    client.Ingest("d", d, {}, {}, 5000);
  } catch (const ClientError& e) {
    EXPECT_EQ(e.code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    refused = e.what();
  }
  EXPECT_NE(refused.find("--memory-budget"), std::string::npos) << refused;
  EXPECT_NE(refused.find("uploads in flight"), std::string::npos) << refused;
  EXPECT_FALSE(Listed(client, "d"));
  IngestReady(client, "e", SmallTorus(10000, 9));  // 240 kB: fits beside a and c
}

TEST(MemoryBudgetTest, FlagIsCheckedAndItsDefaultIsLogged) {
  TempDir dir("budget-flag");
  const std::string log = dir.path() + "/bad.log";
  EXPECT_EQ(
      WaitExitFor(Spawn({"--memory-budget", "lots", "--data-dir", dir.path() + "/a"}, log), 20), 2);
  EXPECT_NE(Slurp(log).find("--memory-budget"), std::string::npos) << Slurp(log);
  ServerProcess server(dir.path() + "/b", dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  EXPECT_NE(Slurp(server.log).find("memory budget "), std::string::npos) << Slurp(server.log);
}

}  // namespace
}  // namespace ptsil::testing
