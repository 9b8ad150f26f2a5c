// kill -9 at random points, through the real ptsil-server binary on 127.0.0.1: during uploads,
// preprocessing, snapshot writes and deletes. After every kill the data directory loads, every
// acknowledged upload is back with exactly its points, an acknowledged delete stays deleted, and
// whatever else is there is either nothing or a whole upload (never a half-made READY dataset).

#include <signal.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <map>
#include <random>
#include <set>
#include <thread>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

constexpr int kKillPoints = 100;         // at least 50 must be reached ...
constexpr double kBudgetSeconds = 200;   // ... within this time
constexpr std::size_t kMaxDatasets = 6;  // deletes keep restarts cheap

double Seconds(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

Points RandomCloud(std::mt19937_64& rng) {
  const std::size_t n = std::uniform_int_distribution<std::size_t>(1500, 6000)(rng);
  return SmallTorus(n, rng());
}

// Where the kill landed, as the client saw it.
enum Phase { kUploading, kPreprocessing, kReady, kDeleting, kDeleted, kPhases };
const char* kPhaseNames[] = {"upload not yet acknowledged",
                             "acknowledged, not READY (preprocessing or its snapshot write)",
                             "READY", "delete not yet acknowledged", "delete acknowledged"};

// The temporary snapshot files in `dir`: a kill left one when it hit a snapshot write.
int TempFiles(const std::string& dir) {
  int n = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir)) {
    n += e.path().extension() == ".tmp";
  }
  return n;
}

TEST(CrashTest, KillNineAtRandomPointsLosesNothingAcknowledged) {
  TempDir dir("crash");
  const std::string data = dir.path() + "/data";
  std::mt19937_64 rng(20261217);
  std::map<std::string, Points> sent;  // every upload started, by its (never reused) name
  std::set<std::string> acked, deleted;
  int next_name = 0, kills = 0, in_writes = 0;
  int phases[kPhases] = {};
  // How long an upload takes to be acknowledged and to be READY (ms from its start, per 1000
  // points: both grow with the cloud, whose size varies 4x), and a delete (ms), measured.
  double ack_ms_per_k = 0, ready_ms_per_k = 0, delete_ms = 5;
  double longest_start = 0;
  const auto t0 = std::chrono::steady_clock::now();

  // The first upload is not killed: its times aim the first windows, which then follow the
  // uploads that got to READY. (Guessed times never recover when they are too short: no kill
  // lands after READY, so no run measures it; a sanitized build is that much slower.)
  {
    ServerProcess server(data, dir.path() + "/first.log");
    ASSERT_GT(server.port, 0) << Slurp(server.log);
    Client c(server.target());
    c.ListDatasets();
    const std::string name = "d" + std::to_string(next_name++);
    sent[name] = RandomCloud(rng);
    const double k_points = sent[name].size() / 1000.0;
    v1::UmbrellaParameters p;
    p.set_k(12);
    const auto start = std::chrono::steady_clock::now();
    c.Ingest(name, sent[name], p, {}, 500);
    ack_ms_per_k = Seconds(start) * 1000 / k_points;
    ASSERT_EQ(c.Watch(name).state(), v1::DATASET_STATE_READY) << Slurp(server.log);
    ready_ms_per_k = Seconds(start) * 1000 / k_points;
    acked.insert(name);
  }

  for (;;) {
    const auto start = std::chrono::steady_clock::now();
    // A log of its own: a reused one could still show the previous port.
    ServerProcess server(data, dir.path() + "/server" + std::to_string(kills) + ".log");
    ASSERT_GT(server.port, 0) << "kill " << kills << ": the data dir did not load\n"
                              << Slurp(server.log);
    EXPECT_EQ(TempFiles(data), 0) << "kill " << kills << ": a temporary file was not cleaned up";
    longest_start = std::max(longest_start, Seconds(start));
    Client client(server.target());

    // The invariants after the previous kill.
    std::set<std::string> present;
    for (const v1::Dataset& d : client.ListDatasets()) present.insert(d.name());
    for (const std::string& name : acked) {
      if (!deleted.count(name)) {
        ASSERT_TRUE(present.count(name))
            << "kill " << kills << ": acknowledged '" << name << "' lost\n"
            << Slurp(server.log);
      }
    }
    for (const std::string& name : present) {
      ASSERT_TRUE(sent.count(name)) << name;
      ASSERT_FALSE(deleted.count(name))
          << "kill " << kills << ": '" << name << "' was deleted (acknowledged) and is back";
      const v1::Dataset d = client.Watch(name);
      ASSERT_EQ(d.state(), v1::DATASET_STATE_READY)
          << "kill " << kills << ": '" << name << "': " << d.failure_reason();
      const Points back = client.Export(name, false).points;
      ASSERT_TRUE(back == sent[name]) << "kill " << kills << ": '" << name << "' is not its upload";
      acked.insert(name);  // whole and durable: from now on it must stay
    }
    if (kills >= kKillPoints || Seconds(t0) > kBudgetSeconds) break;

    // The next kill: during a delete (a sixth of the time, when there is one to delete), or at a
    // random moment of an upload's life, aiming in turn at its upload, its preprocessing, the
    // end of its preprocessing (the umbrella snapshot's write, just before READY) and the time
    // after READY. The last waits for the client to see READY: aimed by time alone, a kill lands
    // after READY only as often as the estimate overshoots, which under a loaded or sanitized
    // build can be never; these runs are also the unbiased measurements of READY.
    const bool do_delete = !acked.empty() && (acked.size() >= kMaxDatasets || rng() % 6 == 0);
    std::atomic<int> phase{do_delete ? kDeleting : kUploading};
    std::string victim, name;
    double delay_ms;
    bool after_ready = false;
    if (do_delete) {
      auto it = acked.begin();
      std::advance(it, rng() % acked.size());
      victim = *it;
      delay_ms = std::uniform_real_distribution<double>(0, 4 * delete_ms)(rng);
    } else {
      name = "d" + std::to_string(next_name);
      sent[name] = RandomCloud(rng);
      // This upload's times, from its size (an average cloud's would miss the small and the
      // large ones wherever preprocessing dominates, as in a sanitized build).
      const double k_points = sent[name].size() / 1000.0;
      const double ack_ms = ack_ms_per_k * k_points, ready_ms = ready_ms_per_k * k_points;
      const double windows[3][2] = {
          {0, ack_ms}, {ack_ms, ready_ms}, {ack_ms + 0.7 * (ready_ms - ack_ms), ready_ms * 1.3}};
      const int aim = next_name++ % 4;
      after_ready = aim == 3;
      if (after_ready) {
        delay_ms = std::uniform_real_distribution<double>(0, 0.3 * ready_ms)(rng);
      } else {
        delay_ms = std::uniform_real_distribution<double>(windows[aim][0], windows[aim][1])(rng);
      }
    }
    std::atomic<bool> delete_acked{false};
    std::atomic<double> acked_at{0}, ready_at{0};
    std::atomic<bool> connected{false}, finished{false};
    auto op_start = std::chrono::steady_clock::now();
    std::thread op([&] {
      try {
        Client c(server.target());
        c.ListDatasets();  // connected: the delay counts from the operation itself
        op_start = std::chrono::steady_clock::now();
        connected = true;
        if (do_delete) {
          c.DeleteDataset(victim);
          acked_at = Seconds(op_start) * 1000;
          delete_acked = true;
          return;
        }
        v1::UmbrellaParameters p;
        p.set_k(12);
        c.Ingest(name, sent[name], p, {}, 500);
        acked_at = Seconds(op_start) * 1000;
        phase = kPreprocessing;
        if (c.Watch(name).state() == v1::DATASET_STATE_READY) {
          ready_at = Seconds(op_start) * 1000;
          phase = kReady;
        }
      } catch (const std::exception&) {
        // The server died under it.
      }
      connected = true;
      finished = true;
    });
    while (!connected) std::this_thread::sleep_for(std::chrono::microseconds(100));
    while (after_ready && phase != kReady && !finished) {
      std::this_thread::sleep_for(std::chrono::microseconds(100));
    }
    std::this_thread::sleep_for(std::chrono::duration<double, std::milli>(delay_ms));
    ASSERT_EQ(::kill(server.pid, SIGKILL), 0);
    WaitExit(server.pid);
    server.pid = -1;
    op.join();
    in_writes += TempFiles(data) > 0;
    if (delete_acked) delete_ms = 0.7 * delete_ms + 0.3 * acked_at;
    if (ready_at > 0) {  // a whole run: the windows follow it
      const double k_points = sent[name].size() / 1000.0;
      ack_ms_per_k = 0.7 * ack_ms_per_k + 0.3 * acked_at / k_points;
      ready_ms_per_k = 0.7 * ready_ms_per_k + 0.3 * ready_at / k_points;
    }
    ++phases[delete_acked ? kDeleted : phase.load()];
    if (do_delete) {
      acked.erase(victim);  // unacknowledged: it may be there (whole) or not
      if (delete_acked) deleted.insert(victim);
    } else if (phase >= kPreprocessing) {
      acked.insert(name);
    }
    ++kills;
  }

  for (int p = 0; p < kPhases; ++p) {
    std::printf("[ crash    ] %d kills: %s\n", phases[p], kPhaseNames[p]);
  }
  std::printf("[ crash    ] %d of them left a temporary snapshot file (killed in its write)\n",
              in_writes);
  std::printf(
      "[ crash    ] %d kills in %.1f s, %zu uploads, %zu deletes, slowest start %.2f s; "
      "an upload took %.1f ms to its ack and %.0f ms to READY per 1000 points, a delete %.1f ms\n",
      kills, Seconds(t0), sent.size(), deleted.size(), longest_start, ack_ms_per_k, ready_ms_per_k,
      delete_ms);
  EXPECT_GE(kills, 50);
  for (int p : {kUploading, kPreprocessing, kReady, kDeleting}) {
    EXPECT_GE(phases[p], 3) << kPhaseNames[p];
  }
}

}  // namespace
}  // namespace ptsil::testing
