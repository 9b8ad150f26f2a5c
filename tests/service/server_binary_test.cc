// The real ptsil-server binary as a child process: flags, the built-in demo dataset (checked
// against the core engine built here from the same generator), the shipped orbit, and graceful
// shutdown on SIGTERM with exit status 0.

#include <signal.h>

#include <fstream>
#include <sstream>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

std::vector<Eigen::Vector3d> OrbitFileEyes(std::size_t count) {
  std::ifstream in(PTSIL_SOURCE_DIR "/deploy/views/orbit.txt");
  std::vector<Eigen::Vector3d> eyes;
  std::string line;
  while (std::getline(in, line) && eyes.size() < count) {
    if (line.empty() || line[0] == '#') continue;
    std::istringstream s(line);
    Eigen::Vector3d e;
    s >> e.x() >> e.y() >> e.z();
    eyes.push_back(e);
  }
  return eyes;
}

TEST(ServerBinaryTest, HelpAndBadFlags) {
  TempDir dir("flags");
  EXPECT_EQ(WaitExit(Spawn({"--help"}, dir.path() + "/help.log")), 0);
  EXPECT_NE(Slurp(dir.path() + "/help.log").find("--data-dir"), std::string::npos);
  EXPECT_EQ(WaitExit(Spawn({"--bogus"}, dir.path() + "/bad.log")), 2);
  EXPECT_NE(Slurp(dir.path() + "/bad.log").find("--bogus"), std::string::npos);
  EXPECT_EQ(WaitExit(Spawn({"--threads", "many"}, dir.path() + "/bad.log")), 2);
  EXPECT_EQ(WaitExit(Spawn({"--log-level", "loud"}, dir.path() + "/bad.log")), 2);
  EXPECT_EQ(WaitExit(Spawn(
                {"--listen", "256.1.1.1:99999", "--no-demo", "--data-dir", dir.path() + "/data"},
                dir.path() + "/bad.log")),
            2);
}

TEST(ServerBinaryTest, DemoIsServedAndSigtermStopsCleanly) {
  TempDir dir("demo");
  const std::string log = dir.path() + "/server.log";
  const pid_t pid = Spawn({"--listen", "127.0.0.1:0", "--data-dir", dir.path() + "/data",
                           "--threads", "2", "--log-level", "info"},
                          log);
  const int port = LoggedPort(log);
  ASSERT_GT(port, 0) << Slurp(log);
  Client client("127.0.0.1:" + std::to_string(port));

  SyntheticOptions o;  // what the server generates for `demo`
  o.n = 100000;
  o.seed = 1;
  const Points points = MakeDemoSolid(o).points;
  const auto truth = LocalEngine(points);

  const v1::Dataset demo = client.Watch("demo");
  ASSERT_EQ(demo.state(), v1::DATASET_STATE_READY) << demo.failure_reason();
  EXPECT_EQ(demo.stats().points(), points.size());
  EXPECT_EQ(demo.stats().umbrellas(), truth->umbrellas().num_umbrellas());

  ViewOptions arcs;
  arcs.arcs = true;
  auto stream = client.OpenViewStream("demo", arcs);
  const auto eyes = OrbitFileEyes(6);
  ASSERT_EQ(eyes.size(), 6u);
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    stream->Update(eyes[i], i);
    const auto brute = truth->BruteForce(eyes[i]);
    EXPECT_EQ(stream->silhouette(), brute) << "orbit view " << i;
    EXPECT_EQ(stream->arcs(), truth->ConsensusArcs(brute, eyes[i])) << "orbit view " << i;
  }
  stream->Close();

  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  EXPECT_EQ(WaitExit(pid), 0) << Slurp(log);
  EXPECT_NE(Slurp(log).find("stopped"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/data/demo.snap"))
      << "the built-in demo is generated, not persisted";
}

}  // namespace
}  // namespace ptsil::testing
