// The real ptsil-client binary against an in-process server: every command of the contract, its
// output, and its exit status and message for bad input.

#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <sstream>

#include "process_util.h"
#include "ptsil/io.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

void WriteText(const std::string& path, const std::string& text) {
  std::ofstream(path, std::ios::trunc) << text;
}

// Finds every number inside the JSON array that follows "key": (nested arrays are flattened).
std::vector<long> JsonArray(const std::string& line, const std::string& key) {
  const std::string tag = "\"" + key + "\": [";
  const std::size_t at = line.find(tag);
  if (at == std::string::npos) {
    ADD_FAILURE() << "no " << key << " in " << line.substr(0, 200);
    return {};
  }
  std::vector<long> out;
  int depth = 0;
  for (std::size_t i = at + tag.size() - 1; i < line.size(); ++i) {
    const char c = line[i];
    if (c == '[') ++depth;
    if (c == ']' && --depth == 0) break;
    if (std::isdigit(static_cast<unsigned char>(c))) {
      std::size_t used = 0;
      out.push_back(std::stol(line.substr(i), &used));
      i += used - 1;
    }
  }
  return out;
}

double JsonNumber(const std::string& line, const std::string& key) {
  const std::string tag = "\"" + key + "\": ";
  const std::size_t at = line.find(tag);
  if (at == std::string::npos) {
    ADD_FAILURE() << "no " << key;
    return -1;
  }
  return std::stod(line.substr(at + tag.size()));
}

class CliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    points_ = new Points(SmallTorus(2000, 11));
    truth_ = new std::shared_ptr<const SilhouetteEngine>(LocalEngine(*points_));
  }
  static void TearDownTestSuite() {
    delete truth_;
    delete points_;
  }
  void SetUp() override {
    dir_ = std::make_unique<TempDir>("cli");
    files_ = std::make_unique<TempDir>("cli_files");
    server_ = std::make_unique<TestServer>(TestOptions(dir_->path()));
  }

  std::string File(const std::string& leaf) const { return files_->path() + "/" + leaf; }

  // Runs ptsil-client with `args` against the test server (or `server` if given).
  CliRun Client(const std::string& args, const std::string& server = "") {
    return RunClientBinary(server.empty() ? server_->target : server, args, files_->path());
  }

  std::string TorusPly() {
    const std::string path = File("torus.ply");
    WritePly(path, *points_, {}, {}, /*double_coords=*/true);
    return path;
  }

  const SilhouetteEngine& truth() { return **truth_; }

  static Points* points_;
  static std::shared_ptr<const SilhouetteEngine>* truth_;
  std::unique_ptr<TempDir> dir_, files_;
  std::unique_ptr<TestServer> server_;
};
Points* CliTest::points_ = nullptr;
std::shared_ptr<const SilhouetteEngine>* CliTest::truth_ = nullptr;

TEST_F(CliTest, IngestListInfoDelete) {
  CliRun r = Client("ingest " + TorusPly() + " --name donut --k 12 --omega-deg 28 --gamma 2.5");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("dataset donut: READY"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("points            2000"), std::string::npos) << r.out;
  EXPECT_EQ(r.err.find('#'), std::string::npos) << "no progress bar when stderr is no terminal";

  r = Client("list");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("donut"), std::string::npos);
  EXPECT_NE(r.out.find("READY"), std::string::npos);

  r = Client("info donut");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("k=12 omega=28°"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("gamma=2.5 jet_smoothing=0"), std::string::npos) << r.out;

  r = Client("delete donut");
  EXPECT_EQ(r.status, 0) << r.err;
  r = Client("info donut");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("donut"), std::string::npos) << r.err;
}

TEST_F(CliTest, IngestNamesTheDatasetAfterTheFile) {
  std::string xyz;
  for (const auto& p : *points_) {
    xyz += std::to_string(p.x()) + " " + std::to_string(p.y()) + " " + std::to_string(p.z()) + "\n";
  }
  WriteText(File("my-cloud.xyz"), xyz);
  const CliRun r = Client("ingest " + File("my-cloud.xyz"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(server_->client->GetDataset("my-cloud").state(), v1::DATASET_STATE_READY);
}

TEST_F(CliTest, IngestJetSmoothingReachesTheServerAndOutOfRangeIsRefused) {
  CliRun r = Client("ingest " + TorusPly() + " --name smooth --jet-smoothing 1");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(server_->client->GetDataset("smooth").parameters().jet_smoothing(), 1u);
  r = Client("info smooth");
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find("jet_smoothing=1"), std::string::npos) << r.out;
  r = Client("ingest " + TorusPly() + " --name rough --jet-smoothing 17");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("parameters.jet_smoothing"), std::string::npos) << r.err;
  EXPECT_EQ(Client("ingest " + TorusPly() + " --name rough --jet-smoothing 1.5").status, 2);
  EXPECT_EQ(Client("ingest " + TorusPly() + " --name rough --jet-smoothing -1").status, 2);
}

TEST_F(CliTest, BadInputFilesFailWithTheFileNamed) {
  CliRun r = Client("ingest " + File("missing.ply"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(File("missing.ply")), std::string::npos) << r.err;

  WriteText(File("broken.ply"),
            "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            "property float z\nend_header\n0 0 0\n1 1\n");
  r = Client("ingest " + File("broken.ply"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(File("broken.ply")), std::string::npos) << r.err;

  WriteText(File("nan.xyz"), "0 0 0\n1 0 0\n0 nan 1\n0 1 0\n1 1 1\n");
  r = Client("ingest " + File("nan.xyz"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(File("nan.xyz")), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("line 3"), std::string::npos) << r.err;

  EXPECT_TRUE(server_->client->ListDatasets().empty()) << "no dataset from a bad file";
}

TEST_F(CliTest, UnknownDatasetAndServerErrors) {
  CliRun r = Client("info nope");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << r.err;
  r = Client("delete nope");
  EXPECT_EQ(r.status, 1);
  r = Client("export nope --out " + File("x.ply"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << r.err;
  WriteText(File("views.txt"), "3 0 0\n");
  r = Client("--stream-views " + File("views.txt") + " --dataset nope");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("'nope'"), std::string::npos) << r.err;
  // The default dataset is demo, absent on this server.
  r = Client("--stream-views " + File("views.txt"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("'demo'"), std::string::npos) << r.err;

  r = Client("ingest " + TorusPly() + " --name t --k 2");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("INVALID_ARGUMENT"), std::string::npos) << r.err;
  EXPECT_NE(r.err.find("parameters.k"), std::string::npos) << r.err;

  r = Client("list", "127.0.0.1:1");  // nothing listens there
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("UNAVAILABLE"), std::string::npos) << r.err;
}

TEST_F(CliTest, UsageErrorsExitWithTwo) {
  EXPECT_EQ(Client("").status, 2);
  EXPECT_EQ(Client("frobnicate").status, 2);
  EXPECT_EQ(Client("info").status, 2);
  EXPECT_EQ(Client("list --bogus").status, 2);
  WriteText(File("views.txt"), "3 0 0\n");
  EXPECT_EQ(Client("--stream-views " + File("views.txt") + " --method magic").status, 2);
  const CliRun help = Client("--help");
  EXPECT_EQ(help.status, 0);
  EXPECT_NE(help.out.find("--stream-views"), std::string::npos);
}

TEST_F(CliTest, MalformedViewsLineNamesFileAndLine) {
  server_->client->Ingest("t", *points_);
  server_->client->Watch("t");
  const std::string views = File("views.txt");
  WriteText(views, "# orbit\n3 0 0\n0 3 zero\n");
  CliRun r = Client("--stream-views " + views + " --dataset t");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(views + ":3:"), std::string::npos) << r.err;
  EXPECT_TRUE(r.out.empty()) << "nothing streamed from a bad file";

  WriteText(views, "3 0 0\n\n0 3 0 0 0\n");
  r = Client("--stream-views " + views + " --dataset t");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(views + ":3:"), std::string::npos) << r.err;

  r = Client("--stream-views " + File("no-views.txt") + " --dataset t");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(File("no-views.txt")), std::string::npos) << r.err;
}

TEST_F(CliTest, StreamViewsWritesOneJsonObjectPerViewThatReproducesTheSilhouette) {
  server_->client->Ingest("t", *points_);
  server_->client->Watch("t");
  const std::string views = File("views.txt");
  WriteText(views,
            "# eye [target [up [fov]]]\n"
            "3 0 0\n"
            "\n"
            "0 3 1   0 0 0\n"
            "-2 -2 2 0 0 0  0 0 1\n"
            "0.2 0.1 2.5 0 0 0 0 1 0 45   # a comment after a view\n"
            "1 -3 -1\n");
  const std::vector<Eigen::Vector3d> eyes = {
      {3, 0, 0}, {0, 3, 1}, {-2, -2, 2}, {0.2, 0.1, 2.5}, {1, -3, -1}};
  const std::string out = File("stream.jsonl");
  const CliRun r = Client("--stream-views " + views + " --dataset t --full --arcs --out " + out);
  ASSERT_EQ(r.status, 0) << r.err;
  std::istringstream lines(Slurp(out));
  std::string line;
  std::vector<long> held;
  std::vector<long> held_arcs;  // flattened pairs
  std::size_t seq = 0;
  for (; std::getline(lines, line); ++seq) {
    ASSERT_LT(seq, eyes.size());
    EXPECT_EQ(line.rfind("{\"seq\": " + std::to_string(seq) + ", \"eye\": [", 0), 0u) << line;
    double ex = 0, ey = 0, ez = 0;
    ASSERT_EQ(
        std::sscanf(line.c_str() + line.find("\"eye\": [") + 8, "%lf, %lf, %lf", &ex, &ey, &ez), 3)
        << line;
    EXPECT_EQ(Eigen::Vector3d(ex, ey, ez), eyes[seq]);
    std::vector<long> next;
    const auto removed = JsonArray(line, "removed");
    std::set_difference(held.begin(), held.end(), removed.begin(), removed.end(),
                        std::back_inserter(next));
    EXPECT_EQ(next.size() + removed.size(), held.size()) << "removes only held ids";
    const auto added = JsonArray(line, "added");
    next.insert(next.end(), added.begin(), added.end());
    std::sort(next.begin(), next.end());
    held = next;
    const auto brute = truth().BruteForce(eyes[seq]);
    EXPECT_EQ(held, std::vector<long>(brute.begin(), brute.end())) << "view " << seq;
    EXPECT_EQ(JsonArray(line, "silhouette"), held);
    EXPECT_EQ(JsonNumber(line, "size"), static_cast<double>(held.size()));
    EXPECT_GE(JsonNumber(line, "latency_ms"), JsonNumber(line, "server_ms"));
    EXPECT_GE(JsonNumber(line, "server_ms"), 0);
    // Arcs: apply pairs the same way and compare with the core's consensus arcs.
    std::vector<Arc> arcs;
    for (std::size_t i = 0; i + 1 < held_arcs.size(); i += 2) {
      arcs.push_back({PointId(held_arcs[i]), PointId(held_arcs[i + 1])});
    }
    const auto ar = JsonArray(line, "arcs_removed"), aa = JsonArray(line, "arcs_added");
    std::vector<Arc> rem, add;
    for (std::size_t i = 0; i + 1 < ar.size(); i += 2)
      rem.push_back({PointId(ar[i]), PointId(ar[i + 1])});
    for (std::size_t i = 0; i + 1 < aa.size(); i += 2)
      add.push_back({PointId(aa[i]), PointId(aa[i + 1])});
    std::vector<Arc> kept;
    std::set_difference(arcs.begin(), arcs.end(), rem.begin(), rem.end(), std::back_inserter(kept));
    kept.insert(kept.end(), add.begin(), add.end());
    std::sort(kept.begin(), kept.end());
    EXPECT_EQ(kept, truth().ConsensusArcs(brute, eyes[seq])) << "arcs at view " << seq;
    held_arcs.clear();
    for (const Arc& a : kept) {
      EXPECT_LT(a[0], a[1]);
      held_arcs.push_back(a[0]);
      held_arcs.push_back(a[1]);
    }
  }
  EXPECT_EQ(seq, eyes.size());

  // Without --out the same lines go to stdout; threshold method answers too.
  const CliRun s =
      Client("--stream-views " + views + " --dataset t --method threshold --threshold 0.2");
  ASSERT_EQ(s.status, 0) << s.err;
  EXPECT_EQ(std::count(s.out.begin(), s.out.end(), '\n'), static_cast<long>(eyes.size()));
  const std::string first = s.out.substr(0, s.out.find('\n'));
  const auto expected = truth().Threshold(eyes[0], 0.2);
  EXPECT_EQ(JsonArray(first, "added"), std::vector<long>(expected.begin(), expected.end()));
  EXPECT_EQ(first.find("silhouette"), std::string::npos) << "no --full, no silhouette";
}

TEST_F(CliTest, StreamViewsBoundaryOptionSelectsTheModeAndRejectsOtherValues) {
  SyntheticOptions o;
  o.n = 2000;
  o.seed = 9;
  const Points half = MakeShape("hemisphere", o).points;
  const auto half_truth = LocalEngine(half);
  server_->client->Ingest("half", half);
  server_->client->Watch("half");
  const std::string views = File("views.txt");
  WriteText(views, "3 0 1\n2.9 0.4 1\n0 -3 2\n0.5 0.5 -2\n");
  const std::vector<Eigen::Vector3d> eyes = {{3, 0, 1}, {2.9, 0.4, 1}, {0, -3, 2}, {0.5, 0.5, -2}};
  std::vector<std::vector<long>> none_sets;
  for (const auto& [flag, mode] : std::vector<std::pair<std::string, BoundaryMode>>{
           {"", BoundaryMode::kNone},
           {" --boundary none", BoundaryMode::kNone},
           {" --boundary front", BoundaryMode::kFrontFacing},
           {" --boundary always", BoundaryMode::kAlwaysOn}}) {
    const CliRun r = Client("--stream-views " + views + " --dataset half --full" + flag);
    ASSERT_EQ(r.status, 0) << flag << ": " << r.err;
    std::istringstream lines(r.out);
    std::string line;
    std::size_t seq = 0;
    for (; std::getline(lines, line); ++seq) {
      ASSERT_LT(seq, eyes.size());
      const auto brute = half_truth->BruteForce(eyes[seq], mode);
      EXPECT_EQ(JsonArray(line, "silhouette"), std::vector<long>(brute.begin(), brute.end()))
          << flag << " view " << seq;
      if (mode == BoundaryMode::kNone) {
        none_sets.push_back(JsonArray(line, "silhouette"));
      } else {
        EXPECT_NE(JsonArray(line, "silhouette"), none_sets[seq]) << flag << " view " << seq;
      }
    }
    EXPECT_EQ(seq, eyes.size()) << flag;
  }
  // render takes it too: its caption counts the silhouette under the mode.
  for (const auto& [flag, mode] : std::vector<std::pair<std::string, BoundaryMode>>{
           {"", BoundaryMode::kNone}, {" --boundary always", BoundaryMode::kAlwaysOn}}) {
    const CliRun r =
        Client("render --dataset half --view \"3 0 1\" --out " + File("half.png") + flag);
    ASSERT_EQ(r.status, 0) << r.err;
    const std::size_t n = half_truth->BruteForce(eyes[0], mode).size();
    EXPECT_NE(r.out.find("SGS: " + std::to_string(n) + " silhouette points"), std::string::npos)
        << flag << ": " << r.out;
  }
  // Other values are usage errors naming the flag and the value, for every command taking it.
  for (const std::string& command :
       {"--stream-views " + views + " --dataset half",
        std::string("render --dataset half --view \"3 0 1\" --out ") + File("x.png"),
        std::string("load --dataset half --duration 1")}) {
    const CliRun r = Client(command + " --boundary sometimes");
    EXPECT_EQ(r.status, 2) << command;
    EXPECT_NE(r.err.find("--boundary"), std::string::npos) << r.err;
    EXPECT_NE(r.err.find("'sometimes'"), std::string::npos) << r.err;
  }
  const CliRun help = Client("--help");
  EXPECT_NE(help.out.find("--boundary none|front|always"), std::string::npos);
  EXPECT_NE(help.out.find("contour generator"), std::string::npos);
}

TEST_F(CliTest, ExportWritesOneVertexPerPointInInputOrder) {
  server_->client->Ingest("t", *points_);
  server_->client->Watch("t");
  const std::string ply = File("export.ply");
  CliRun r = Client("export t --out " + ply + " --faces");
  ASSERT_EQ(r.status, 0) << r.err;
  const std::string bytes = Slurp(ply);
  const std::string header = bytes.substr(0, bytes.find("end_header"));
  for (const char* p : {"element vertex 2000", "property float x", "property float nx",
                        "property float nz", "property uchar boundary", "property float feature",
                        "property uchar umbrellas", "element face"}) {
    EXPECT_NE(header.find(p), std::string::npos) << p << " missing in\n" << header;
  }
  std::size_t faces = 0;
  for (std::size_t u = 0; u < truth().umbrellas().num_umbrellas(); ++u) {
    faces += truth().umbrellas().NumFaces(u);
  }
  EXPECT_NE(header.find("element face " + std::to_string(faces)), std::string::npos) << header;
  const Points back = ReadPointCloud(ply);
  ASSERT_EQ(back.size(), points_->size());
  for (std::size_t i = 0; i < back.size(); ++i) {
    ASSERT_NEAR((back[i] - (*points_)[i]).norm(), 0, 1e-6) << "point " << i;
  }
  r = Client("export t --out " + File("no-faces.ply"));
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_EQ(Slurp(File("no-faces.ply")).find("element face"), std::string::npos);
}

}  // namespace
}  // namespace ptsil::testing
