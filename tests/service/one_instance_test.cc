// One server per data directory and per port, through the real ptsil-server binary: a second
// server on the same --data-dir or the same port exits at once with a message saying why, the
// first keeps serving every connection, and --listen is validated before anything starts.

#include <signal.h>

#include <filesystem>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

TEST(OneInstanceTest, SecondServerOnTheSameDataDirExitsAndTheFirstKeepsServing) {
  TempDir dir("lock");
  const std::string data = dir.path() + "/data";
  ServerProcess first(data, dir.path() + "/first.log");
  ASSERT_GT(first.port, 0) << Slurp(first.log);
  Client client(first.target());
  IngestReady(client, "torus", SmallTorus(800, 3));

  ServerProcess second(data, dir.path() + "/second.log");
  EXPECT_EQ(second.ExitStatus(20), 1) << Slurp(second.log);
  const std::string text = Slurp(second.log);
  EXPECT_NE(text.find("in use by another ptsil-server (pid " + std::to_string(first.pid) + ")"),
            std::string::npos)
      << text;
  EXPECT_EQ(text.find("listening on"), std::string::npos) << "it must not start serving";
  // The first server's datasets are untouched and still served.
  EXPECT_EQ(client.GetDataset("torus").state(), v1::DATASET_STATE_READY);
  EXPECT_TRUE(std::filesystem::exists(data + "/torus.snap"));

  // kill -9 releases the lock (flock dies with the process): a new server takes the directory.
  ::kill(first.pid, SIGKILL);
  WaitExit(first.pid);
  first.pid = -1;
  ServerProcess third(data, dir.path() + "/third.log");
  ASSERT_GT(third.port, 0) << Slurp(third.log);
  Client again(third.target());
  EXPECT_EQ(again.Watch("torus").state(), v1::DATASET_STATE_READY);
}

TEST(OneInstanceTest, SecondServerOnTheSamePortExitsAndConnectionsStayWithTheFirst) {
  TempDir dir("port");
  ServerProcess first(dir.path() + "/a", dir.path() + "/first.log");
  ASSERT_GT(first.port, 0) << Slurp(first.log);
  Client client(first.target());
  IngestReady(client, "mine", SmallTorus(600, 2));

  ServerProcess second(dir.path() + "/b", dir.path() + "/second.log", {"--listen", first.target()});
  EXPECT_EQ(second.ExitStatus(20), 1) << Slurp(second.log);
  EXPECT_NE(Slurp(second.log).find("cannot listen on " + first.target()), std::string::npos)
      << Slurp(second.log);
  // Every new connection reaches the first server: each sees its dataset.
  for (int i = 0; i < 20; ++i) {
    Client fresh(first.target());
    ASSERT_EQ(fresh.ListDatasets().size(), 1u) << "connection " << i;
  }
}

TEST(OneInstanceTest, ListenAddressIsValidated) {
  TempDir dir("listen");
  const struct {
    const char* listen;
    const char* says;
  } cases[] = {
      {"127.0.0.1:99999", "above 65535"},    {"127.0.0.1:-1", "[0, 65535]"},
      {"127.0.0.1:", "[0, 65535]"},          {"127.0.0.1", "no ':'"},
      {":50051", "host is empty"},           {"256.1.1.1:80", "not an IPv4 address"},
      {"::1:80", "enclosed in [ ]"},         {"[::1:80", "enclosed in [ ]"},
      {"[zz::1]:80", "not an IPv6 address"}, {"bad_host:80", "outside [A-Za-z0-9.-]"},
  };
  for (const auto& c : cases) {
    const std::string log = dir.path() + "/bad.log";
    EXPECT_EQ(
        WaitExitFor(Spawn({"--listen", c.listen, "--data-dir", dir.path() + "/data"}, log), 20), 2)
        << c.listen;
    EXPECT_NE(Slurp(log).find(c.says), std::string::npos) << c.listen << ": " << Slurp(log);
  }
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/data")) << "nothing may start";
  // The accepted forms start (IPv6 loopback only where the machine has it).
  ServerProcess ok(dir.path() + "/data", dir.path() + "/ok.log", {"--listen", "localhost:0"});
  EXPECT_GT(ok.port, 0) << Slurp(ok.log);
}

}  // namespace
}  // namespace ptsil::testing
