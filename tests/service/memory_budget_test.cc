// --memory-budget through the real ptsil-server binary on 127.0.0.1: resident datasets, the
// bytes uploads in flight have received and preprocessing's transient memory stay within it; a
// header's claim reserves nothing; an upload that would pass it fails with RESOURCE_EXHAUSTED
// naming the flag, leaves nothing and gives its bytes back, while another client is still served.

#include <chrono>
#include <functional>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "memory_budget.h"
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

// The ClientError `f` throws (code 0, no message, if it returns).
ClientError ErrorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const ClientError& e) {
    return e;
  }
  return ClientError(0, "");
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
  // Room for `a` READY plus another 20 000-point upload (480 kB) and its preprocessing, with
  // 120 kB to spare.
  const std::uint64_t budget = resident + server::PreprocessReserve(20000) + 600000;
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--memory-budget", std::to_string(budget)});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target()), other(server.target());
  IngestReady(client, "a", a);
  EXPECT_EQ(client.GetDataset("a").stats().resident_bytes(), resident);

  // A header claiming 10^7 points reserves nothing, and a's preprocessing gave its transient
  // memory back: the next upload still fits beside them.
  HeaderOnlyUpload claim(server.target(), "claim", 10'000'000);
  ASSERT_TRUE(claim.sent());
  IngestReady(client, "b", SmallTorus(20000, 6));

  // Now a third dataset's preprocessing does not fit: refused when its upload ends, naming the
  // flag, leaving nothing behind; another client is served meanwhile.
  const Points c = SmallTorus(20000, 7);
  const ClientError error = ErrorOf([&] { client.Ingest("c", c); });
  const std::string message = error.what();
  EXPECT_EQ(error.code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << message;
  EXPECT_NE(message.find("--memory-budget"), std::string::npos) << message;
  EXPECT_NE(message.find("preprocessing its 20000 points"), std::string::npos) << message;
  EXPECT_FALSE(Listed(client, "c"));
  const auto t0 = std::chrono::steady_clock::now();
  EXPECT_FALSE(other.GetSilhouette("a", Eigen::Vector3d(3, 0, 1)).empty());
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 2.0);

  // A delete frees its share.
  client.DeleteDataset("b");
  IngestReady(client, "c", c);

  // An upload larger than what is left fails part way, after some of its chunks were taken,
  // and gives back what it had reserved: a smaller upload fits afterwards.
  const Points d = FibonacciSphere(450000);  // 10.8 MB of coordinates, 5000 points a chunk
  const std::uint64_t held = client.GetDataset("a").stats().resident_bytes() +
                             client.GetDataset("c").stats().resident_bytes();
  ASSERT_GT(d.size() * sizeof(Eigen::Vector3d), budget - held);
  const ClientError part_way = ErrorOf([&] { client.Ingest("d", d, {}, {}, 5000); });
  const std::string refused = part_way.what();
  EXPECT_EQ(part_way.code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << refused;
  EXPECT_NE(refused.find("--memory-budget"), std::string::npos) << refused;
  EXPECT_NE(refused.find("uploads in flight"), std::string::npos) << refused;
  EXPECT_NE(refused.find("this chunk"), std::string::npos) << refused;
  EXPECT_FALSE(Listed(client, "d"));
  IngestReady(client, "e", SmallTorus(10000, 9));  // fits beside a and c, preprocessing included
}

// Preprocessing's transient memory (kNN graph, umbrella passes, index build) is reserved from the
// end of the upload until the dataset is READY: a budget with room for a dataset's points but not
// for preprocessing them refuses the upload (RESOURCE_EXHAUSTED, not queued), and a client whose
// dataset fits is served.
TEST(MemoryBudgetTest, PreprocessingReservesItsTransientMemory) {
  TempDir dir("budget-preprocess");
  const std::uint64_t budget = server::PreprocessReserve(20000) + 20000 * 24 + 100000;
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--memory-budget", std::to_string(budget)});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client client(server.target()), other(server.target());

  const Points big = SmallTorus(40000, 11);  // 960 kB: its chunks fit, preprocessing does not
  ASSERT_LT(big.size() * sizeof(Eigen::Vector3d), budget);
  const ClientError error = ErrorOf([&] { client.Ingest("big", big); });
  const std::string message = error.what();
  EXPECT_EQ(error.code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << message;
  EXPECT_NE(message.find("--memory-budget"), std::string::npos) << message;
  EXPECT_NE(message.find("of " + std::to_string(budget) + " bytes"), std::string::npos) << message;
  EXPECT_NE(message.find("preprocessing its 40000 points (" +
                         std::to_string(server::kPreprocessBytesPerPoint) + " bytes per point)"),
            std::string::npos)
      << message;
  EXPECT_FALSE(Listed(client, "big"));

  // The well-behaved client: a dataset whose preprocessing fits is READY and answers exactly.
  const Points small = SmallTorus(20000, 12);
  const auto t0 = std::chrono::steady_clock::now();
  IngestReady(other, "small", small);
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 60.0);
  const Eigen::Vector3d eye(3, 0.5, 1);
  EXPECT_EQ(other.GetSilhouette("small", eye), LocalEngine(small)->BruteForce(eye));
  // The name of the refused upload is free.
  EXPECT_FALSE(Listed(other, "big"));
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
