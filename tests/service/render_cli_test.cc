// The real ptsil-client binary's picture and line commands against an in-process server holding a
// solid with sharp edges and an open rim: render (one method, --compare, SVG), --render-dir, and
// export --lines, checked against the core engine built here and a brute-force kNN.

#include <sys/wait.h>

#include <algorithm>
#include <cstdlib>
#include <filesystem>

#include "picture_test_util.h"
#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

class RenderCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    SyntheticOptions o;
    o.n = 4000;
    o.seed = 9;
    points_ = new Points(MakeDemoSolid(o).points);
    UmbrellaOptions u;
    u.threads = 2;
    truth_ = new std::shared_ptr<const SilhouetteEngine>(LocalEngine(*points_, u));
  }
  static void TearDownTestSuite() {
    delete truth_;
    delete points_;
  }
  void SetUp() override {
    data_ = std::make_unique<TempDir>("render_cli");
    files_ = std::make_unique<TempDir>("render_cli_files");
    server_ = std::make_unique<TestServer>(TestOptions(data_->path()));
    IngestReady(*server_->client, "solid", *points_);
  }

  std::string File(const std::string& leaf) const { return files_->path() + "/" + leaf; }

  CliRun Client(const std::string& args) {
    return RunClientBinary(server_->target, args, files_->path());
  }

  const SilhouetteEngine& truth() const { return **truth_; }

  // The counts a picture's captions must show for `eye`, from the local engine.
  std::string SgsCaption(const Eigen::Vector3d& eye) const {
    const auto s = truth().BruteForce(eye);
    return "SGS: " + std::to_string(s.size()) + " silhouette points, " +
           std::to_string(truth().ConsensusArcs(s, eye).size()) + " consensus arcs";
  }
  std::string ThresholdCaption(const Eigen::Vector3d& eye, double t, const char* shown) const {
    return std::string("normal thresholding (t = ") + shown +
           "): " + std::to_string(truth().Threshold(eye, t).size()) + " silhouette points";
  }

  static Points* points_;
  static std::shared_ptr<const SilhouetteEngine>* truth_;
  std::unique_ptr<TempDir> data_, files_;
  std::unique_ptr<TestServer> server_;
};
Points* RenderCliTest::points_ = nullptr;
std::shared_ptr<const SilhouetteEngine>* RenderCliTest::truth_ = nullptr;

TEST_F(RenderCliTest, CompareWritesAPngOfTheRequestedSizeWithTrueCounts) {
  const std::string path = File("compare.png");
  const CliRun r = Client("render --dataset solid --view \"3 -2.5 2\" --out " + path +
                          " --compare --size 800x300");
  ASSERT_EQ(r.status, 0) << r.err;
  const Gray g = ReadPng(path);
  EXPECT_EQ(g.width, 800);
  EXPECT_EQ(g.height, 300);
  const Eigen::Vector3d eye(3, -2.5, 2);
  EXPECT_NE(r.out.find(ThresholdCaption(eye, 0.1, "0.1")), std::string::npos) << r.out;
  EXPECT_NE(r.out.find(SgsCaption(eye)), std::string::npos) << r.out;
  EXPECT_LT(r.out.find("normal thresholding"), r.out.find("SGS"))
      << "thresholding on the left, SGS on the right";
  // Both halves hold a drawing.
  for (const int x0 : {0, 400}) {
    int dark = 0;
    for (int y = 0; y < 300; ++y) {
      for (int x = x0; x < x0 + 400; ++x) dark += g.at(x, y) < 80;
    }
    EXPECT_GT(dark, 200) << "panel at x = " << x0;
  }
}

TEST_F(RenderCliTest, SvgWithAMethodAndLayers) {
  const std::string path = File("threshold.svg");
  const CliRun r = Client(
      "render --dataset solid --view \"0 -3 1.5  0 0 0.5  0 0 1  30\" --method threshold "
      "--threshold 0.2 --show points,silhouette --size 400x300 --out " +
      path);
  ASSERT_EQ(r.status, 0) << r.err;
  EXPECT_NE(r.out.find(ThresholdCaption(Eigen::Vector3d(0, -3, 1.5), 0.2, "0.2")),
            std::string::npos)
      << r.out;
  const XmlRoot root = ParseXml(ReadText(path));
  ASSERT_EQ(root.name, "svg") << root.error;
  ASSERT_TRUE(root.attributes.count("width") && root.attributes.count("height"));
  EXPECT_TRUE(root.attributes.at("width") == "400px" || root.attributes.at("width") == "400");
  EXPECT_TRUE(root.attributes.at("height") == "300px" || root.attributes.at("height") == "300");
}

TEST_F(RenderCliTest, RenderDirWritesOneNumberedPicturePerView) {
  const std::string views = File("views.txt");
  std::ofstream(views) << "# three views\n3 0 2\n\n0 3 1  0 0 0.6  0 0 1  35  # with a camera\n"
                          "-2 -2 3\n";
  const std::string dir = File("pictures");
  const CliRun r = Client("--stream-views " + views + " --render-dir " + dir +
                          " --dataset solid --size 320x240");
  ASSERT_EQ(r.status, 0) << r.err;
  const std::vector<Eigen::Vector3d> eyes = {{3, 0, 2}, {0, 3, 1}, {-2, -2, 3}};
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    const std::string path = dir + "/view_000" + std::to_string(i) + ".png";
    const Gray g = ReadPng(path);
    EXPECT_EQ(g.width, 320) << path;
    EXPECT_EQ(g.height, 240) << path;
    EXPECT_NE(r.out.find("wrote " + path + ": " + SgsCaption(eyes[i])), std::string::npos) << r.out;
  }
  EXPECT_FALSE(std::filesystem::exists(dir + "/view_0003.png"));

  const CliRun svg = Client("--stream-views " + views + " --render-dir " + dir +
                            " --dataset solid --compare --format svg --size 500x200");
  ASSERT_EQ(svg.status, 0) << svg.err;
  for (int i = 0; i < 3; ++i) {
    const XmlRoot root = ParseXml(ReadText(dir + "/view_000" + std::to_string(i) + ".svg"));
    EXPECT_EQ(root.name, "svg") << root.error;
  }
}

// Brute force: b is among a's k nearest (distance, then id) or a among b's.
bool Neighbours(const Points& points, PointId a, PointId b, int k) {
  auto in_knn = [&](PointId p, PointId q) {
    const double d = (points[q] - points[p]).squaredNorm();
    int closer = 0;
    for (PointId j = 0; j < points.size(); ++j) {
      if (j == p || j == q) continue;
      const double dj = (points[j] - points[p]).squaredNorm();
      if (dj < d || (dj == d && j < q)) ++closer;
    }
    return closer < k;
  };
  return in_knn(a, b) || in_knn(b, a);
}

TEST_F(RenderCliTest, ExportLinesHoldsBoundaryFeatureAndSilhouetteEdgesBetweenNeighbours) {
  const Eigen::Vector3d eye(2.5, -3, 2);
  const std::vector<Arc> want_silhouette = truth().ConsensusArcs(truth().BruteForce(eye), eye);
  for (const std::string ext : {".ply", ".obj"}) {
    const std::string path = File("lines" + ext);
    const bool view = ext == ".ply";
    const CliRun r = Client("export solid --lines " + path + (view ? " --view \"2.5 -3 2\"" : ""));
    ASSERT_EQ(r.status, 0) << r.err;
    const LineFile f = ext == ".ply" ? ParsePlyLines(path) : ParseObjLines(path);
    ASSERT_TRUE(f.error.empty()) << f.error;
    ASSERT_EQ(f.vertices.size(), points_->size());
    for (std::size_t i = 0; i < f.vertices.size(); i += 97) {
      EXPECT_LT((f.vertices[i] - (*points_)[i]).norm(), 1e-6);
    }
    std::map<std::string, std::vector<Arc>> by_kind;
    for (std::size_t i = 0; i < f.edges.size(); ++i) {
      by_kind[f.kinds[i]].push_back({f.edges[i][0], f.edges[i][1]});
    }
    EXPECT_EQ(by_kind["boundary"], truth().boundary_arcs()) << ext;
    EXPECT_EQ(by_kind["silhouette"], view ? want_silhouette : std::vector<Arc>{}) << ext;
    const auto& features = by_kind["feature"];
    EXPECT_GT(features.size(), 100u) << "the solid's sharp edges";
    for (const Arc& a : features) {
      EXPECT_GE(truth().feature_weights()[a[0]], 0.5f);
      EXPECT_GE(truth().feature_weights()[a[1]], 0.5f);
    }
    EXPECT_GT(by_kind["boundary"].size(), 100u) << "the open bottom rim";
    // Every edge joins neighbouring points (checked on a spread sample: brute force is O(n) each).
    int checked = 0;
    for (std::size_t i = 0; i < f.edges.size(); i += 7, ++checked) {
      EXPECT_TRUE(Neighbours(*points_, f.edges[i][0], f.edges[i][1], 16))
          << f.kinds[i] << " edge " << f.edges[i][0] << "-" << f.edges[i][1];
    }
    EXPECT_GT(checked, 50);
  }
}

TEST_F(RenderCliTest, BadInputExitsWithAClearMessage) {
  CliRun r = Client("render --dataset solid --out " + File("a.png"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--view"), std::string::npos) << r.err;
  r = Client("render --dataset solid --view \"1 2\" --out " + File("a.png"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--view: expected 3, 6, 9 or 10 numbers"), std::string::npos) << r.err;
  r = Client("render --dataset solid --view \"3 0 0\" --size 10x10 --out " + File("a.png"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("--size"), std::string::npos) << r.err;
  r = Client("render --dataset solid --view \"3 0 0\" --show dots --out " + File("a.png"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find("unknown layer 'dots'"), std::string::npos) << r.err;
  r = Client("render --dataset solid --view \"3 0 0\" --out " + File("a.jpg"));
  EXPECT_EQ(r.status, 2);
  r = Client("render --dataset nope --view \"3 0 0\" --out " + File("a.png"));
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(File("a.png")));
  r = Client("export solid --lines " + File("a.stl"));
  EXPECT_EQ(r.status, 2);
  EXPECT_NE(r.err.find(".ply or .obj"), std::string::npos) << r.err;
  const std::string views = File("bad_views.txt");
  std::ofstream(views) << "1 2 3\n1 2 3 4\n";
  r = Client("--stream-views " + views + " --render-dir " + File("d") + " --dataset solid");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find(views + ":2: expected 3, 6, 9 or 10 numbers"), std::string::npos) << r.err;
  EXPECT_FALSE(std::filesystem::exists(File("d"))) << "views are checked before anything else";
}

}  // namespace
}  // namespace ptsil::testing
