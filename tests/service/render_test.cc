// The renderer on core data, without a server: a sphere's silhouette lands on the ring its
// analytic projection predicts, the depth test agrees with the sphere's analytic visibility,
// pictures decode back (PNG) or parse (SVG) at the requested size, line files round-trip, and
// bad input is refused with a message naming what is wrong.

#include "ptsil/render.h"

#include <cmath>
#include <filesystem>
#include <set>
#include <tuple>

#include "picture_test_util.h"
#include "ptsil/arcs.h"
#include "ptsil/error.h"
#include "ptsil/features.h"
#include "service_test_util.h"

// Fontconfig (cairo's font lookup for captions) keeps a process-wide cache it never frees;
// LeakSanitizer builds would report it at exit. Our own allocations stay checked.
extern "C" const char* __lsan_default_suppressions() { return "leak:libfontconfig.so\n"; }

namespace ptsil::testing {
namespace {

class SphereRender : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    SyntheticOptions o;
    o.n = 6000;
    o.seed = 5;
    UmbrellaOptions u;
    u.threads = 2;
    engine_ = new std::shared_ptr<const SilhouetteEngine>(LocalEngine(MakeSphere(o).points, u));
  }
  static void TearDownTestSuite() { delete engine_; }
  const SilhouetteEngine& engine() const { return **engine_; }
  Scene MakeScene() const {
    Scene s;
    s.points = engine().points();
    s.flags = engine().umbrellas().flags;
    s.feature = engine().feature_weights();
    s.boundary_arcs = engine().boundary_arcs();
    return s;
  }
  static std::shared_ptr<const SilhouetteEngine>* engine_;
  TempDir dir_{"render"};
};
std::shared_ptr<const SilhouetteEngine>* SphereRender::engine_ = nullptr;

// Unit sphere at the origin, eye at distance d on a tilted axis, looking at the centre: the
// silhouette is the circle of tangency, seen under the half-angle asin(1/d), so it projects to a
// circle of radius focal·tan(asin(1/d)) about the picture's centre.
TEST_F(SphereRender, SilhouetteIsDarkOnTheExpectedRingAndNowhereInside) {
  const Eigen::Vector3d eye = Eigen::Vector3d(2.0, -2.2, 1.1);
  const double d = eye.norm();
  Camera camera;
  camera.eye = eye;
  camera.target = Eigen::Vector3d::Zero();
  camera.fov_deg = 40;
  const int size = 400;
  const std::vector<PointId> silhouette = engine().Extract(eye);
  ASSERT_GT(silhouette.size(), 50u);
  Panel panel;
  panel.silhouette = silhouette;
  panel.arcs = engine().ConsensusArcs(silhouette, eye);
  ASSERT_GT(panel.arcs.size(), 50u);
  RenderOptions options;
  options.width = options.height = size;
  const std::string path = dir_.path() + "/sphere.png";
  RenderPicture(path, MakeScene(), camera, {panel}, options);

  const Gray g = ReadPng(path);
  ASSERT_EQ(g.width, size);
  ASSERT_EQ(g.height, size);
  const double focal = 0.5 * size / std::tan(20 * kPi / 180);
  // Projected radius of a sphere point at angle b from the eye axis, seen from distance d.
  auto radius_at = [&](double b) { return focal * std::sin(b) / (d - std::cos(b)); };
  const double rim = std::acos(1 / d);  // the rim's angle from the eye axis
  const double expected = focal * std::tan(std::asin(1 / d));
  ASSERT_NEAR(radius_at(rim), expected, 1e-9);
  // SGS points lie within a few spacings of the rim (h ≈ sqrt(4π/n)); the rim is where the
  // projected radius peaks, so they project inside it by at most radius_at(rim ± 3h). Markers
  // (1.8 px dots, 2.2 px lines at scale 0.75) and anti-aliasing add 3 px.
  const double h = std::sqrt(4 * kPi / 6000);
  const double inner = std::min(radius_at(rim - 3 * h), radius_at(rim + 3 * h)) - 3;
  const double outer = expected + 3;
  ASSERT_LT(outer - inner, 0.15 * expected) << "the band must be narrow to mean anything";

  constexpr int kSectors = 72;
  std::vector<int> per_sector(kSectors, 0);
  int dark = 0, off_ring = 0, near_centre = 0;
  for (int y = 0; y < size; ++y) {
    for (int x = 0; x < size; ++x) {
      if (g.at(x, y) >= 80) continue;  // grey points are ~140, dark marks ~10
      ++dark;
      const double dx = x + 0.5 - 0.5 * size, dy = y + 0.5 - 0.5 * size;
      const double r = std::hypot(dx, dy);
      if (r < 0.8 * expected) ++near_centre;
      if (r < inner || r > outer) {
        ++off_ring;
        continue;
      }
      const double a = std::atan2(dy, dx) + kPi;
      ++per_sector[std::min(kSectors - 1, static_cast<int>(a / (2 * kPi) * kSectors))];
    }
  }
  EXPECT_GT(dark, 500);
  EXPECT_EQ(near_centre, 0) << "no dark pixel inside the disc";
  EXPECT_EQ(off_ring, 0) << "dark pixels outside [" << inner << ", " << outer << "] px";
  for (int s = 0; s < kSectors; ++s) {
    EXPECT_GT(per_sector[s], 0) << "no dark pixel on the ring in sector " << s << " of "
                                << kSectors;
  }
}

// Visible from e means (e − p)·n > 0 on the convex sphere (n = p). Points behind the front
// sheet by more than the tolerance must be hidden: on a ray at lateral distance ρ < 0.9 the
// sphere is more than 2·sqrt(1 − 0.81) ≈ 0.87 thick, beyond τ = 3h + sqrt(h·D) ≈ 0.5.
TEST_F(SphereRender, DepthTestMatchesAnalyticVisibility) {
  for (const Eigen::Vector3d& eye :
       {Eigen::Vector3d(0, 0, 4), Eigen::Vector3d(3, 1, -2), Eigen::Vector3d(-1.5, 1.2, 0.4)}) {
    Camera camera;
    camera.eye = eye;
    camera.target = Eigen::Vector3d::Zero();
    camera.fov_deg = 70;
    const Points& pts = engine().points();
    const double spacing = EstimateSpacing(pts);
    const auto visible = VisiblePoints(pts, spacing, camera, 500, 500);
    ASSERT_EQ(visible.size(), pts.size());
    int front = 0, front_hidden = 0, back = 0, back_visible = 0;
    for (std::size_t i = 0; i < pts.size(); ++i) {
      const Eigen::Vector3d& p = pts[i];
      if ((eye - p).dot(p) > 0) {
        ++front;
        front_hidden += visible[i] ? 0 : 1;
        continue;
      }
      // Lateral distance of p's ray from the centre, at the centre's depth.
      const Eigen::Vector3d ray = (p - eye).normalized();
      const double lateral = (-eye - ray * (-eye).dot(ray)).norm();
      if (lateral < 0.9) {
        ++back;
        back_visible += visible[i] ? 1 : 0;
      }
    }
    EXPECT_GT(front, 1000);
    EXPECT_GT(back, 1000);
    EXPECT_EQ(front_hidden, 0) << "front-facing points hidden, eye " << eye.transpose();
    EXPECT_EQ(back_visible, 0) << "occluded points visible, eye " << eye.transpose();
  }
}

TEST_F(SphereRender, EstimateSpacingIsTheMeanNearestNeighbourDistance) {
  const Points& pts = engine().points();
  double sum = 0;
  for (std::size_t i = 0; i < pts.size(); ++i) {
    double best = 1e300;
    for (std::size_t j = 0; j < pts.size(); ++j) {
      if (j != i) best = std::min(best, (pts[i] - pts[j]).norm());
    }
    sum += best;
  }
  EXPECT_NEAR(EstimateSpacing(pts), sum / pts.size(), 1e-6);
  EXPECT_EQ(EstimateSpacing({}), 0);
}

TEST_F(SphereRender, PngDecodesAtTheRequestedSizeForOneAndTwoPanels) {
  const Eigen::Vector3d eye(3, 0.5, 1);
  Camera camera;
  camera.eye = eye;  // target: the bounding-box centre
  Panel sgs;
  sgs.silhouette = engine().Extract(eye);
  sgs.arcs = engine().ConsensusArcs(sgs.silhouette, eye);
  sgs.caption = "SGS";
  Panel thr;
  thr.silhouette = engine().Threshold(eye, 0.1);
  thr.caption = "threshold";
  for (const auto& [w, h, panels] : {std::tuple{321, 207, std::vector<Panel>{sgs}},
                                     std::tuple{640, 240, std::vector<Panel>{thr, sgs}}}) {
    RenderOptions options;
    options.width = w;
    options.height = h;
    const std::string path = dir_.path() + "/p" + std::to_string(w) + ".png";
    RenderPicture(path, MakeScene(), camera, panels, options);
    const Gray g = ReadPng(path);
    EXPECT_EQ(g.width, w);
    EXPECT_EQ(g.height, h);
    int dark = 0, white = 0;
    for (const auto v : g.value) {
      dark += v < 80;
      white += v == 255;
    }
    EXPECT_GT(dark, 100) << "silhouettes drawn";
    EXPECT_GT(white, w * h / 4) << "a white background around the sphere";
  }
}

TEST_F(SphereRender, SvgIsWellFormedXmlWithTheRequestedSize) {
  Camera camera;
  camera.eye = Eigen::Vector3d(0, -3, 1);
  Panel panel;
  panel.silhouette = engine().Extract(camera.eye);
  panel.arcs = engine().ConsensusArcs(panel.silhouette, camera.eye);
  panel.caption = "SGS: " + std::to_string(panel.silhouette.size()) + " points & <arcs>";
  RenderOptions options;
  options.width = 300;
  options.height = 200;
  const std::string path = dir_.path() + "/sphere.svg";
  RenderPicture(path, MakeScene(), camera, {panel, panel}, options);
  const XmlRoot root = ParseXml(ReadText(path));
  ASSERT_EQ(root.name, "svg") << root.error;
  ASSERT_TRUE(root.attributes.count("width") && root.attributes.count("height"));
  for (const auto& [key, value] : {std::pair{"width", 300}, std::pair{"height", 200}}) {
    std::string v = root.attributes.at(key);
    if (v.size() > 2 && v.substr(v.size() - 2) == "px") v.resize(v.size() - 2);
    EXPECT_EQ(v, std::to_string(value)) << key << " = " << root.attributes.at(key);
  }
  // The checker itself rejects what is not well-formed.
  EXPECT_TRUE(ParseXml("<svg><g></svg></g>").name.empty());
  EXPECT_TRUE(ParseXml("<svg width=3></svg>").name.empty());
  EXPECT_TRUE(ParseXml("<svg></svg><svg></svg>").name.empty());
  EXPECT_TRUE(ParseXml("<svg>").name.empty());
}

TEST_F(SphereRender, LayersFollowShow) {
  const Eigen::Vector3d eye(0, 0, 3.5);
  Camera camera;
  camera.eye = eye;
  Panel panel;
  panel.silhouette = engine().Extract(eye);
  panel.arcs = engine().ConsensusArcs(panel.silhouette, eye);
  RenderOptions options;
  options.width = options.height = 300;
  auto count = [&](unsigned show, int below) {
    options.show = show;
    const std::string path = dir_.path() + "/show.png";
    RenderPicture(path, MakeScene(), camera, {panel}, options);
    const Gray g = ReadPng(path);
    int n = 0;
    for (const auto v : g.value) n += v < below;
    return n;
  };
  EXPECT_EQ(count(kShowBoundary, 255), 0) << "a sphere has no boundary: a blank picture";
  EXPECT_GT(count(kShowPoints, 255), 5000) << "grey points cover the disc";
  EXPECT_EQ(count(kShowPoints, 80), 0) << "points alone are never dark";
  EXPECT_GT(count(kShowSilhouette, 80), 100);
  EXPECT_GT(count(kShowArcs, 80), 100);
  EXPECT_EQ(ParseShow("points,arcs"), unsigned(kShowPoints | kShowArcs));
  EXPECT_EQ(ParseShow("points,silhouette,arcs,boundary,features"), unsigned(kShowAll));
  EXPECT_THROW(ParseShow("points,edges"), Error);
  EXPECT_THROW(ParseShow(""), Error);
}

TEST(RenderInput, BadInputIsRefusedWithAClearMessage) {
  TempDir dir("render_bad");
  Scene scene;
  scene.points = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1, 0, 0), Eigen::Vector3d(0, 1, 0)};
  Camera camera;
  camera.eye = Eigen::Vector3d(0, 0, 5);
  auto message = [&](const std::string& path, const std::vector<Panel>& panels,
                     RenderOptions options = {}) -> std::string {
    try {
      RenderPicture(path, scene, camera, panels, options);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  Panel ok;
  ok.silhouette = {0, 2};
  EXPECT_NE(message(dir.path() + "/a.jpg", {ok}).find(".png or .svg"), std::string::npos);
  Panel bad_id;
  bad_id.silhouette = {0, 3};
  EXPECT_NE(message(dir.path() + "/a.png", {bad_id}).find("silhouette[1] = 3"), std::string::npos);
  Panel bad_arc;
  bad_arc.arcs = {{0, 1}, {1, 7}};
  EXPECT_NE(message(dir.path() + "/a.png", {bad_arc}).find("arcs[1]"), std::string::npos);
  EXPECT_NE(message(dir.path() + "/a.png", {}).find("no panel"), std::string::npos);
  RenderOptions tiny;
  tiny.width = 8;
  EXPECT_NE(message(dir.path() + "/a.png", {ok}, tiny).find("8x900"), std::string::npos);
  EXPECT_NE(message(dir.path() + "/missing/a.png", {ok}).find("cannot write"), std::string::npos);
  EXPECT_NE(message(dir.path() + "/missing/a.svg", {ok}).find("cannot create"), std::string::npos);
  camera.eye = scene.points[0];
  camera.target = scene.points[0];
  EXPECT_NE(message(dir.path() + "/a.png", {ok}).find("eye is at the target"), std::string::npos);
  EXPECT_FALSE(std::filesystem::exists(dir.path() + "/a.png"));
}

TEST(RenderInput, ParseCameraReadsEveryFormAndNamesTheProblem) {
  Camera c = ParseCamera("1 2 3", "v");
  EXPECT_EQ(c.eye, Eigen::Vector3d(1, 2, 3));
  EXPECT_FALSE(c.target);
  EXPECT_EQ(c.up, Eigen::Vector3d::UnitZ());
  EXPECT_EQ(c.fov_deg, 40);
  c = ParseCamera(" 1 2 3  4 5 6\t0 1 0 25 ", "v");
  EXPECT_EQ(*c.target, Eigen::Vector3d(4, 5, 6));
  EXPECT_EQ(c.up, Eigen::Vector3d::UnitY());
  EXPECT_EQ(c.fov_deg, 25);
  auto message = [](const std::string& text) -> std::string {
    try {
      ParseCamera(text, "views.txt:7");
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  };
  EXPECT_NE(message("1 2").find("views.txt:7: expected 3, 6, 9 or 10 numbers"), std::string::npos);
  EXPECT_NE(message("1 2 x").find("'x' is not a finite number"), std::string::npos);
  EXPECT_NE(message("1 2 nan").find("'nan'"), std::string::npos);
  EXPECT_NE(message("1 2 3 0 0 0 0 0 1 180").find("fov_deg 180"), std::string::npos);
  EXPECT_NE(message("1 2 3 0 0 0 0 0 0").find("up vector is zero"), std::string::npos);
  EXPECT_NE(message("1 2 3 1 2 3").find("eye is at the target"), std::string::npos);
}

TEST(RenderInput, LineFilesRoundTripAsPlyAndObj) {
  TempDir dir("lines");
  const Points points = {Eigen::Vector3d(0, 0, 0), Eigen::Vector3d(1.5, 0, 0),
                         Eigen::Vector3d(0, -2.25, 1e-3), Eigen::Vector3d(1, 1, 1)};
  const std::vector<Line> lines = {{0, 1, LineKind::kBoundary},
                                   {1, 2, LineKind::kFeature},
                                   {0, 3, LineKind::kSilhouette},
                                   {2, 3, LineKind::kBoundary}};
  for (const std::string ext : {".ply", ".obj"}) {
    const std::string path = dir.path() + "/lines" + ext;
    WriteLines(path, points, lines);
    const LineFile f = ext == ".ply" ? ParsePlyLines(path) : ParseObjLines(path);
    ASSERT_TRUE(f.error.empty()) << f.error;
    ASSERT_EQ(f.vertices.size(), points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      EXPECT_LT((f.vertices[i] - points[i]).norm(), 1e-6) << ext << " vertex " << i;
    }
    std::multiset<std::tuple<std::uint32_t, std::uint32_t, std::string>> want, got;
    static const char* kNames[] = {"silhouette", "boundary", "feature"};
    for (const Line& l : lines) want.insert({l.a, l.b, kNames[static_cast<int>(l.kind)]});
    for (std::size_t i = 0; i < f.edges.size(); ++i) {
      got.insert({f.edges[i][0], f.edges[i][1], f.kinds[i]});
    }
    EXPECT_EQ(got, want) << ext;
  }
  EXPECT_THROW(WriteLines(dir.path() + "/x.stl", points, lines), Error);
  EXPECT_THROW(WriteLines(dir.path() + "/x.ply", points, {{0, 4, LineKind::kFeature}}), Error);
  EXPECT_THROW(WriteLines(dir.path() + "/no/x.obj", points, lines), Error);
}

}  // namespace
}  // namespace ptsil::testing
