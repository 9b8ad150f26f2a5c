// deploy/cluster.sh for real: 3 ptsil-server replicas sharing a store behind HAProxy on
// 127.0.0.1, tokens required. 6 datasets ingested through the balancer, 4 viewers streaming on
// each, one replica killed with SIGKILL: the other datasets' viewers see nothing, the killed
// replica's viewers are answered again within 2 s by the replicas the hash now names (which
// load the snapshots from the store, never preprocessing them), every stream's set equals brute
// force at its last view; the killed replica restarted serves its datasets again from the store.

#include <signal.h>
#include <sys/stat.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <fstream>
#include <map>
#include <mutex>
#include <regex>
#include <set>
#include <thread>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

constexpr int kReplicas = 3;
constexpr int kDatasets = 6;
constexpr int kViewersPerDataset = 4;
constexpr char kToken[] = "cluster-test-admin-token-0123456789";

std::string DatasetName(int i) { return "cluster-" + std::to_string(i); }

// deploy/cluster.sh COMMAND with its state under `run`; returns its exit status, output in `out`.
int ClusterSh(const std::string& run, const std::string& command, std::string* out) {
  const std::string log = run + "/cluster-sh.out";
  const std::string line =
      "PTSIL_CLUSTER_DIR=" + run + " PTSIL_SERVER_BINARY=" + PTSIL_SERVER_BINARY + " bash " +
      PTSIL_SOURCE_DIR + "/deploy/cluster.sh " + command + " >" + log + " 2>&1 </dev/null";
  const int raw = std::system(line.c_str());
  *out = Slurp(log);
  return WIFEXITED(raw) ? WEXITSTATUS(raw) : -1;
}

pid_t PidOf(const std::string& run, const std::string& name) {
  return std::stoi(Slurp(run + "/" + name + ".pid"));
}

// The replica (1-based) whose log says it preprocessed `name`, 0 if none within 5 s (the line
// follows the READY a watcher sees).
int Preprocessor(const std::string& run, const std::string& name) {
  for (int attempt = 0; attempt < 100; ++attempt) {
    for (int r = 1; r <= kReplicas; ++r) {
      if (Slurp(run + "/replica-" + std::to_string(r) + ".log")
              .find("dataset " + name + ": READY in") != std::string::npos) {
        return r;
      }
    }
    std::this_thread::sleep_for(50ms);
  }
  return 0;
}

bool Logged(const std::string& run, int replica, const std::string& text) {
  return Slurp(run + "/replica-" + std::to_string(replica) + ".log").find(text) !=
         std::string::npos;
}

// GetSilhouette, asked again while the dataset fails over (UNAVAILABLE while it loads).
std::vector<PointId> SilhouetteWithRetry(Client& client, const std::string& dataset,
                                         const Eigen::Vector3d& eye) {
  const auto deadline = Clock::now() + 10s;
  for (;;) {
    try {
      return client.GetSilhouette(dataset, eye);
    } catch (const ClientError& e) {
      if (!Reconnectable(e.code(), false) || Clock::now() > deadline) throw;
      std::this_thread::sleep_for(50ms);
    }
  }
}

// One viewer: streams views along an orbit until told to stop, recording every answer's time.
struct Viewer {
  int dataset = 0;
  std::unique_ptr<ViewStream> stream;
  std::mutex mu;
  std::vector<Clock::time_point> answers;
  std::string error;
  Eigen::Vector3d last_eye = Eigen::Vector3d::Zero();
  std::thread thread;

  void Run(const std::atomic<bool>& stop, int phase) {
    const std::vector<Eigen::Vector3d> eyes = OrbitEyes(48);
    std::uint64_t seq = 0;
    try {
      while (!stop.load()) {
        const Eigen::Vector3d eye = eyes[(seq + phase) % eyes.size()];
        const v1::SilhouetteDelta delta = stream->Update(eye, seq);
        if (delta.seq() != seq) throw std::runtime_error("answered seq " + std::to_string(seq));
        {
          std::lock_guard<std::mutex> lock(mu);
          answers.push_back(Clock::now());
          last_eye = eye;
        }
        ++seq;
        std::this_thread::sleep_for(20ms);
      }
      stream->Close();
    } catch (const std::exception& e) {
      std::lock_guard<std::mutex> lock(mu);
      error = e.what();
    }
  }
  // The first answer at or after `t`, if any.
  std::optional<Clock::time_point> FirstAnswerAfter(Clock::time_point t) {
    std::lock_guard<std::mutex> lock(mu);
    for (const auto& a : answers) {
      if (a >= t) return a;
    }
    return std::nullopt;
  }
};

TEST(ClusterTest, ViewersSurviveAReplicaKilledAndItRejoinsFromTheStore) {
  const TempDir dir("cluster");
  const std::string run = dir.path() + "/run", store = dir.path() + "/store";
  const std::string tokens = dir.path() + "/tokens";
  std::filesystem::create_directories(run);
  std::ofstream(tokens) << "admin " << kToken << "\n";
  ASSERT_EQ(::chmod(tokens.c_str(), 0600), 0);

  struct Down {  // whatever happens, stop exactly what the script started
    std::string run;
    ~Down() {
      std::string ignored;
      ClusterSh(run, "down", &ignored);
    }
  } down{run};
  std::string out;
  ASSERT_EQ(ClusterSh(run,
                      "up " + std::to_string(kReplicas) + " --store " + store +
                          " -- --no-demo --threads 1 --auth-tokens " + tokens,
                      &out),
            0)
      << out;
  std::smatch m;
  ASSERT_TRUE(std::regex_search(out, m, std::regex("front (127\\.0\\.0\\.1:[0-9]+)"))) << out;
  const std::string front = m[1];
  Connection with_token;
  with_token.token = kToken;
  Client client(front, with_token);

  // Tokens pass through the balancer: the replicas check them.
  Client anonymous(front);
  EXPECT_EQ(CodeOf([&] { anonymous.ListDatasets(); }), grpc::StatusCode::UNAUTHENTICATED);

  // 6 datasets through the balancer, each preprocessed once, by the replica its name hashes to.
  std::vector<std::shared_ptr<const SilhouetteEngine>> truth;
  for (int d = 0; d < kDatasets; ++d) {
    const Points points = SmallTorus(1500 + 100 * d, 10 + d);
    truth.push_back(LocalEngine(points));
    IngestReady(client, DatasetName(d), points);
  }
  std::map<int, std::vector<int>> by_replica;  // replica → its datasets
  for (int d = 0; d < kDatasets; ++d) {
    const int r = Preprocessor(run, DatasetName(d));
    ASSERT_GT(r, 0) << DatasetName(d) << " was preprocessed by no replica";
    by_replica[r].push_back(d);
  }
  // Any replica lists every dataset from the store (ListDatasets has no dataset: round-robin).
  for (int i = 0; i < kReplicas; ++i) {
    const auto list = client.ListDatasets();
    ASSERT_EQ(list.size(), static_cast<std::size_t>(kDatasets));
    for (const auto& d : list) EXPECT_EQ(d.state(), v1::DATASET_STATE_READY) << d.name();
  }
  int victim = 0;
  for (const auto& [r, ds] : by_replica) {
    if (victim == 0 || ds.size() > by_replica[victim].size()) victim = r;
  }
  ASSERT_LT(by_replica[victim].size(), static_cast<std::size_t>(kDatasets))
      << "the hash put every dataset on one replica";
  const std::set<int> victims(by_replica[victim].begin(), by_replica[victim].end());

  // 4 viewers per dataset, streaming.
  std::atomic<bool> stop{false};
  std::vector<std::unique_ptr<Viewer>> viewers;
  for (int d = 0; d < kDatasets; ++d) {
    for (int v = 0; v < kViewersPerDataset; ++v) {
      auto viewer = std::make_unique<Viewer>();
      viewer->dataset = d;
      viewer->stream = client.OpenViewStream(DatasetName(d));
      viewers.push_back(std::move(viewer));
    }
  }
  for (std::size_t i = 0; i < viewers.size(); ++i) {
    Viewer* v = viewers[i].get();
    v->thread = std::thread([v, &stop, i] { v->Run(stop, static_cast<int>(7 * i)); });
  }
  std::this_thread::sleep_for(1s);
  for (const auto& v : viewers) {
    ASSERT_TRUE(v->FirstAnswerAfter(Clock::time_point()).has_value())
        << DatasetName(v->dataset) << ": a viewer had no answer before the kill: " << v->error;
  }

  const pid_t victim_pid = PidOf(run, "replica-" + std::to_string(victim));
  const Clock::time_point killed = Clock::now();
  ASSERT_EQ(::kill(victim_pid, SIGKILL), 0);
  std::this_thread::sleep_for(3s);
  stop = true;
  for (auto& v : viewers) v->thread.join();

  double longest_pause = 0;
  for (const auto& v : viewers) {
    const std::string name = DatasetName(v->dataset);
    SCOPED_TRACE(name + (victims.count(v->dataset) ? " (on the killed replica)" : ""));
    EXPECT_EQ(v->error, "");
    const auto after = v->FirstAnswerAfter(killed + 2s);
    ASSERT_TRUE(after.has_value()) << "no answers after the kill";
    if (victims.count(v->dataset)) {
      EXPECT_GE(v->stream->reconnects(), 1u);
      const auto first = v->FirstAnswerAfter(killed);
      ASSERT_TRUE(first.has_value());
      longest_pause =
          std::max(longest_pause, std::chrono::duration<double>(*first - killed).count());
      EXPECT_LT(*first - killed, 2s)
          << "answered again after " << std::chrono::duration<double>(*first - killed).count()
          << " s";
    } else {
      EXPECT_EQ(v->stream->reconnects(), 0u) << "a viewer of a surviving replica reconnected";
    }
    // The set the stream holds is the silhouette at its last view.
    EXPECT_EQ(v->stream->silhouette(), truth[v->dataset]->BruteForce(v->last_eye));
  }
  std::printf(
      "replica %d killed: %zu of %d datasets moved, their viewers answered again after "
      "at most %.3f s\n",
      victim, victims.size(), kDatasets, longest_pause);
  // The killed replica's datasets were loaded from the store by the others, not preprocessed.
  for (int d : victims) {
    const std::string name = DatasetName(d);
    int loaders = 0;
    for (int r = 1; r <= kReplicas; ++r) {
      if (r == victim) continue;
      EXPECT_FALSE(Logged(run, r, "dataset " + name + ": READY in")) << name << " on " << r;
      loaders += Logged(run, r, "dataset " + name + ": loaded from") ? 1 : 0;
    }
    EXPECT_GE(loaders, 1) << name << " was loaded by no surviving replica";
  }

  // The killed replica restarted rejoins: the hash names it again for its datasets, which it
  // loads from the store, without preprocessing anything.
  const std::string victim_log = run + "/replica-" + std::to_string(victim) + ".log";
  const std::size_t log_before = Slurp(victim_log).size();
  ASSERT_EQ(ClusterSh(run, "start " + std::to_string(victim), &out), 0) << out;
  std::this_thread::sleep_for(1500ms);  // the balancer's checks see it up (rise 2 × 250 ms)
  for (int d : victims) {
    const Eigen::Vector3d eye(2.5, -1.0, 0.7);
    EXPECT_EQ(SilhouetteWithRetry(client, DatasetName(d), eye), truth[d]->BruteForce(eye));
  }
  const std::string restarted = Slurp(victim_log).substr(log_before);
  EXPECT_EQ(restarted.find(": READY in"), std::string::npos) << restarted;
  for (int d : victims) {
    EXPECT_NE(restarted.find("dataset " + DatasetName(d) + ": loaded from"), std::string::npos)
        << DatasetName(d) << " was not served by the restarted replica:\n"
        << restarted;
  }
  const pid_t restarted_pid = PidOf(run, "replica-" + std::to_string(victim));
  const pid_t haproxy_pid = PidOf(run, "haproxy");

  // down stops exactly what the script started.
  ASSERT_EQ(ClusterSh(run, "down", &out), 0) << out;
  EXPECT_NE(out.find("stopped " + std::to_string(kReplicas + 1) + " process(es)"),
            std::string::npos)
      << out;
  for (pid_t pid : {restarted_pid, haproxy_pid}) EXPECT_NE(::kill(pid, 0), 0) << pid;
}

}  // namespace
}  // namespace ptsil::testing
