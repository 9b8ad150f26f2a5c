// The viewer in a real browser (label `browser`): a server on 127.0.0.1 with the 10^5-point demo
// and the web endpoint, client/web/test/browser_test.mjs driving Debian's headless Chromium
// through playwright-core, and this test checking what the page held against GetSilhouette, what
// it drew against the geometry, and its progress bar against a dataset held in PREPROCESSING.

#include <signal.h>
#include <sys/prctl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <sstream>
#include <thread>

#include "../service/process_util.h"
#include "../service/service_test_util.h"

namespace ptsil::testing {
namespace {

// Runs `argv` in `dir` with its output in `log`; its exit status, or -2 after `seconds`.
int RunFor(const std::vector<std::string>& argv, const std::string& dir, const std::string& log,
           double seconds) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::prctl(PR_SET_PDEATHSIG, SIGKILL);
    ::setpgid(0, 0);  // its own group: a timeout kills the browser with it
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    ::dup2(fd, 1);
    ::dup2(fd, 2);
    if (::chdir(dir.c_str()) != 0) ::_exit(126);
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    ::execv(args[0], args.data());
    ::_exit(127);
  }
  const int status = WaitExitFor(pid, seconds);
  if (status == -2) ::kill(-pid, SIGKILL);
  return status;
}

struct PageView {
  std::string method;
  Eigen::Vector3d eye;
  std::vector<PointId> ids;
};

TEST(ViewerBrowserTest, OrbitScreenshotProgressAndWebSocketErrorsInHeadlessChromium) {
  ASSERT_EQ(::access(PTSIL_CHROMIUM, X_OK), 0)
      << PTSIL_CHROMIUM << " is missing: bash deploy/install-deps.sh installs Debian's chromium";
  ASSERT_EQ(::access(PTSIL_NODE, X_OK), 0) << PTSIL_NODE << " is missing";
  TempDir dir("browser");
  server::ServerOptions options = TestOptions(dir.path() + "/data");
  options.demo = true;  // the 10^5-point built-in dataset
  options.http_listen = "127.0.0.1:0";
  // "slow" stays PREPROCESSING until the page has shown its progress bar and created the gate
  // file (at most 120 s), then preprocesses as any upload.
  const std::string gate = dir.path() + "/gate";
  std::atomic<bool> held{false};
  options.before_preprocess = [&](const std::string& name) {
    if (name != "slow") return;
    held = true;
    const auto t0 = std::chrono::steady_clock::now();
    while (::access(gate.c_str(), F_OK) != 0 &&
           std::chrono::steady_clock::now() - t0 < std::chrono::seconds(120)) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  };
  TestServer server(options);
  Client& client = *server.client;
  ASSERT_EQ(client.Watch("demo").state(), v1::DATASET_STATE_READY);
  IngestReady(client, "torus", SmallTorus());          // deleted while the page views it
  const Points slow_points = FibonacciSphere(300000);  // about a second of preprocessing
  client.Ingest("slow", slow_points);
  while (!held) std::this_thread::sleep_for(std::chrono::milliseconds(10));
  ASSERT_EQ(client.GetDataset("slow").state(), v1::DATASET_STATE_PREPROCESSING);

  const std::string out = dir.path() + "/page.txt", log = dir.path() + "/browser.log";
  const std::string shot = ::testing::TempDir() + "/ptsil-viewer-screenshot.png";
  std::vector<std::string> argv = {
      PTSIL_NODE,     "test/browser_test.mjs",
      "--url",        "http://127.0.0.1:" + std::to_string(server.server->http_port()) + "/",
      "--out",        out,
      "--client",     PTSIL_CLIENT_BINARY,
      "--grpc",       server.target,
      "--views",      "33",
      "--delete",     "torus",
      "--screenshot", shot,
      "--slow",       "slow",
      "--gate",       gate};
  if (const char* gl = std::getenv("PTSIL_BROWSER_GL")) argv.insert(argv.end(), {"--gl", gl});
  const int status = RunFor(argv, PTSIL_WEB_DIR, log, 240);
  std::ofstream(gate).flush();  // "slow" is released however the page fared
  ASSERT_EQ(status, 0) << "browser_test.mjs failed; its output:\n" << Slurp(log);

  std::vector<PageView> views, orbit;
  std::map<std::string, std::string> closes, measures;
  long idle_frames = -1, frames_before_idle = 0;
  long hits = 0, sampled = 0, clean = -1, tested = 0, visible = 0, hidden = 0, grazing = 0;
  double dark = 1;
  struct Bar {
    std::string state;
    double value;
    bool shown;
  };
  std::vector<Bar> bars;
  std::optional<PageView> opened;  // its `method` holds the dataset's name
  bool done = false;
  std::istringstream lines(Slurp(out));
  for (std::string line; std::getline(lines, line);) {
    std::istringstream in(line);
    std::string kind;
    in >> kind;
    if (kind == "view") {
      PageView v;
      in >> v.method >> v.eye.x() >> v.eye.y() >> v.eye.z();
      for (PointId id; in >> id;) v.ids.push_back(id);
      views.push_back(std::move(v));
    } else if (kind == "orbit") {
      PageView v;
      in >> v.method >> v.eye.x() >> v.eye.y() >> v.eye.z();
      for (PointId id; in >> id;) v.ids.push_back(id);
      orbit.push_back(std::move(v));
    } else if (kind == "screenshot") {
      in >> hits >> sampled >> dark;
    } else if (kind == "idle") {
      in >> idle_frames >> frames_before_idle;
    } else if (kind == "occluded") {
      in >> clean >> tested >> visible >> hidden >> grazing;
    } else if (kind == "progress") {
      Bar b;
      int shown = 0;
      in >> b.state >> b.value >> shown;
      b.shown = shown != 0;
      bars.push_back(b);
    } else if (kind == "opened") {
      PageView v;
      in >> v.method >> v.eye.x() >> v.eye.y() >> v.eye.z();
      for (PointId id; in >> id;) v.ids.push_back(id);
      opened = std::move(v);
    } else if (kind == "close") {
      std::string which, rest;
      in >> which;
      std::getline(in, rest);
      closes[which] = rest.substr(rest.empty() ? 0 : 1);
    } else if (kind == "measure") {
      std::string key, value;
      in >> key;
      std::getline(in >> std::ws, value);
      measures[key] = value;
    } else if (kind == "done") {
      done = true;
    }
  }
  ASSERT_TRUE(done) << Slurp(log);

  // After every orbit step the page held exactly GetSilhouette at the eye it last sent.
  int sgs = 0, threshold = 0;
  for (std::size_t i = 0; i < views.size(); ++i) {
    ViewOptions o;
    if (views[i].method == "threshold") {
      o.method = SilhouetteMethod::kThreshold;
      ++threshold;
    } else {
      ++sgs;
    }
    const std::vector<PointId> truth = client.GetSilhouette("demo", views[i].eye, o);
    ASSERT_FALSE(truth.empty());
    EXPECT_EQ(views[i].ids, truth) << "view " << i << " (" << views[i].method << ")";
  }
  EXPECT_GE(sgs, 33);
  EXPECT_GE(threshold, 10);
  // Every step moved the camera.
  std::optional<Eigen::Vector3d> previous;
  for (std::size_t i = 0; i < views.size(); ++i) {
    if (views[i].method != "sgs") continue;
    if (previous) {
      EXPECT_GT((views[i].eye - *previous).norm(), 1e-6) << "view " << i;
    }
    previous = views[i].eye;
  }

  // The orbit: at least 120 frames, each moving the camera; where a full frame is slow (8 ms of
  // GL or more, as in software rendering) the page draws its coarse subset while the camera
  // moves. Every view answered during the orbit (one in flight at a time) held GetSilhouette at
  // its eye. Its frame rate is printed below, not asserted: speed is measured by the bench
  // program (client/web/test/frame_factors.mjs, README "Web viewer"), not by a timed test.
  auto measure = [&](const std::string& key) {
    return measures.count(key) ? std::stod(measures[key]) : -1.0;
  };
  EXPECT_GE(measure("orbit_frames"), 120);
  if (measure("full_frame_ms") >= 8) {
    EXPECT_GT(measure("orbit_coarse_points"), 0)
        << "a full frame took " << measures["full_frame_ms"] << " ms, yet no coarse subset";
  }
  ASSERT_GE(orbit.size(), 20u) << "views answered during the orbit";
  for (std::size_t i = 0; i < orbit.size(); ++i) {
    EXPECT_EQ(orbit[i].ids, client.GetSilhouette("demo", orbit[i].eye)) << "orbit view " << i;
  }

  // The silhouette is drawn where the surface does not hide it: nearly every silhouette point
  // the geometry says is visible has dark ink within 2 px, while most of the picture is not
  // dark; and none of those it hides (behind the surface by more than 10 spacings) leaves ink
  // at its pixel.
  ASSERT_GT(sampled, 100) << visible << " visible, " << hidden << " hidden, " << grazing
                          << " grazing";
  EXPECT_GE(static_cast<double>(hits) / sampled, 0.9) << hits << " of " << sampled;
  EXPECT_LT(dark, 0.2);
  ASSERT_GE(tested, 20) << "hidden silhouette points to test: " << hidden << " hidden, " << tested
                        << " away from visible ink";
  EXPECT_EQ(clean, tested) << "hidden silhouette points drawn through the surface";

  // The page draws only when something changed: no frame for a second once settled.
  EXPECT_GT(frames_before_idle, 33);
  EXPECT_EQ(idle_frames, 0);

  // The progress bar: shown while "slow" was PREPROCESSING, its value never going back, and the
  // dataset opened once READY with the page holding GetSilhouette at its eye.
  ASSERT_GE(bars.size(), 2u);
  EXPECT_EQ(bars.front().state, "PREPROCESSING");
  EXPECT_TRUE(bars.front().shown);
  EXPECT_LT(bars.front().value, 1);
  for (std::size_t i = 1; i < bars.size(); ++i) {
    EXPECT_GE(bars[i].value, bars[i - 1].value) << "step " << i;
  }
  EXPECT_EQ(bars.back().state, "opened");
  EXPECT_FALSE(bars.back().shown) << "the bar is hidden once the dataset is READY";
  ASSERT_TRUE(opened.has_value());
  EXPECT_EQ(opened->method, "slow") << "the page opened another dataset";
  EXPECT_EQ(opened->ids, client.GetSilhouette("slow", opened->eye));
  std::ostringstream bar_values;
  for (const Bar& b : bars)
    bar_values << " " << b.state << " " << b.value << (b.shown ? "" : " hidden") << ";";

  // The WebSocket's documented closes.
  EXPECT_EQ(closes["text"],
            "1003 frame 1 is text: send binary frames, each a serialized ptsil.v1.ViewRequest");
  EXPECT_EQ(closes["garbage"], "1007 frame 2 is not a serialized ptsil.v1.ViewRequest");
  EXPECT_EQ(closes["unknown"], "4404 dataset 'nope' not found");
  EXPECT_EQ(closes["deleted"], "4404 dataset 'torus' was deleted");

  std::cout << "headless Chromium (" << measures["gl"] << "), demo (" << measures["points"]
            << " points):\n  dragged: fps " << measures["fps_median"]
            << ", page's own time per frame p50 " << measures["drag_frame_ms_p50"] << " ms, p99 "
            << measures["drag_frame_ms_p99"] << " ms, delta latency p50 "
            << measures["latency_p50_ms"] << " ms, p99 " << measures["latency_p99_ms"]
            << " ms over " << measures["deltas"] << " deltas\n"
            << "  spinning: fps " << measures["spin_fps"] << " (" << measures["spin_frames"]
            << " frames), page's own time per frame p50 " << measures["spin_frame_ms_p50"]
            << " ms, p99 " << measures["spin_frame_ms_p99"] << " ms; per delta applied p50 "
            << measures["delta_apply_ms_p50"] << " ms, p99 " << measures["delta_apply_ms_p99"]
            << " ms\n  one frame: draw calls " << measures["draw_ms"] << " ms, then the GL "
            << measures["gl_ms"] << " ms; without the splats " << measures["draw_ms_without_splats"]
            << " + " << measures["gl_ms_without_splats"] << " ms, with the coarse subset ("
            << measures["coarse_points"] << " points) the GL " << measures["gl_ms_coarse"]
            << " ms\n  orbit of " << measures["orbit_frames"] << " frames ("
            << measures["orbit_seconds"] << " s, " << measures["orbit_views"] << " views answered, "
            << measures["orbit_coarse_points"] << " coarse points; a full frame took "
            << measures["full_frame_ms"] << " ms of GL at load): fps median "
            << measures["orbit_fps_median"] << ", p10 " << measures["orbit_fps_p10"] << ", mean "
            << measures["orbit_fps_mean"] << "; page's own time per frame p50 "
            << measures["orbit_frame_ms_p50"]
            << " ms\n  the full set in every frame instead: fps median "
            << measures["full_orbit_fps_median"] << ", mean " << measures["full_orbit_fps_mean"]
            << " (" << measures["full_orbit_frames"]
            << " frames in 2 s)\n  silhouette points: " << visible << " visible, " << hidden
            << " hidden, " << grazing << " grazing\n  progress bar:" << bar_values.str()
            << "\n  screenshot " << shot << "\n";
}

}  // namespace
}  // namespace ptsil::testing
