// ptsil-client render and --stream-views ... --render-dir: pictures through the same API a
// front-end uses (Export once for the view-independent layers, GetSilhouette or a view stream per
// view).

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <stdexcept>

#include "commands.h"
#include "ptsil/arcs.h"
#include "ptsil/error.h"

// Fontconfig (cairo's font lookup for captions) keeps a process-wide cache it never frees;
// LeakSanitizer builds would report it at exit. Our own allocations stay checked.
extern "C" const char* __lsan_default_suppressions() { return "leak:libfontconfig.so\n"; }

namespace ptsil::cli {

const char kPictureUsage[] = R"(
Pictures and lines:
  render --dataset NAME --view "ex ey ez [tx ty tz [ux uy uz [fov_deg]]]" --out FILE.png|FILE.svg
         [--method sgs|threshold] [--threshold T] [--boundary none|front|always]
         [--show points,silhouette,arcs,boundary,features] [--size WxH] [--compare]
      A perspective picture from that view (target: the cloud's centre, up: +z, fov: 40°).
      --compare: normal thresholding on the left, SGS on the right, counts under each.
      --size defaults to 1200x900 (1600x700 with --compare).
  --stream-views FILE --render-dir DIR [--dataset demo] [--method sgs|threshold] [--threshold T]
                 [--boundary none|front|always] [--show ...] [--size WxH] [--compare]
                 [--format png|svg]
      One picture per view of FILE, DIR/view_0000.png, DIR/view_0001.png, ...
  export NAME --lines FILE.ply|FILE.obj [--view "ex ey ez"] [--boundary none|front|always]
         [--feature-threshold 0.5]
      Boundary arcs, sharp-feature edges (both ends with feature weight >= the threshold) and,
      with --view, the consensus silhouette arcs, as PLY edges or OBJ lines.
)";

Scene LoadScene(Client& client, const std::string& name, bool umbrellas, Umbrellas* out) {
  ExportedDataset e = client.Export(name, umbrellas);
  Scene scene;
  scene.points = std::move(e.points);
  scene.flags = e.umbrellas.flags;
  scene.feature = std::move(e.feature);
  if (umbrellas) scene.boundary_arcs = BoundaryArcs(e.umbrellas);
  scene.spacing = EstimateSpacing(scene.points);
  if (out) *out = std::move(e.umbrellas);
  return scene;
}

namespace {

// Settings shared by render and --render-dir.
struct PictureSettings {
  SilhouetteMethod method = SilhouetteMethod::kSgs;
  std::optional<double> threshold;
  BoundaryMode boundary = BoundaryMode::kNone;
  bool compare = false;
  RenderOptions render;
};

PictureSettings ParseSettings(const Options& o) {
  PictureSettings s;
  s.method = o.method();
  if (const auto t = o.threshold()) s.threshold = *t;
  s.boundary = o.boundary();
  s.compare = o.flag("--compare");
  if (s.compare && o.value("--method")) Usage("--compare draws both methods; drop --method");
  s.render.width = s.compare ? 1600 : 1200;
  s.render.height = s.compare ? 700 : 900;
  if (const auto size = o.value("--size")) {
    int w = 0, h = 0;
    char x = 0, extra = 0;
    if (std::sscanf(size->c_str(), "%d%c%d%c", &w, &x, &h, &extra) != 3 || x != 'x' || w < 16 ||
        h < 16 || w > 16384 || h > 16384) {
      Usage("--size must be WxH with both in 16..16384, got '" + *size + "'");
    }
    s.render.width = w;
    s.render.height = h;
  }
  if (const auto show = o.value("--show")) {
    try {
      s.render.show = ParseShow(*show);
    } catch (const Error& e) {
      Usage(e.what());
    }
  }
  return s;
}

std::string ThresholdCaption(const PictureSettings& s, std::size_t points) {
  char buf[128];
  std::snprintf(buf, sizeof buf, "normal thresholding (t = %g): %zu silhouette points",
                s.threshold.value_or(0.1), points);
  return buf;
}

std::string SgsCaption(std::size_t points, std::size_t arcs) {
  return "SGS: " + std::to_string(points) + " silhouette points, " + std::to_string(arcs) +
         " consensus arcs";
}

std::string Caption(const PictureSettings& s, SilhouetteMethod method, const Panel& p) {
  return method == SilhouetteMethod::kSgs ? SgsCaption(p.silhouette.size(), p.arcs.size())
                                          : ThresholdCaption(s, p.silhouette.size());
}

// The methods drawn, left to right.
std::vector<SilhouetteMethod> Methods(const PictureSettings& s) {
  if (s.compare) return {SilhouetteMethod::kThreshold, SilhouetteMethod::kSgs};
  return {s.method};
}

ViewOptions MakeViewOptions(const PictureSettings& s, SilhouetteMethod method) {
  ViewOptions v;
  v.method = method;
  v.threshold = s.threshold;
  v.arcs = true;
  v.boundary = s.boundary;
  return v;
}

void PrintPicture(const std::string& path, const std::vector<Panel>& panels) {
  std::printf("wrote %s:", path.c_str());
  for (std::size_t i = 0; i < panels.size(); ++i) {
    std::printf("%s %s", i ? ";" : "", panels[i].caption.c_str());
  }
  std::printf("\n");
}

}  // namespace

int Render(Client& client, const std::vector<std::string>& args) {
  const Options o(
      args,
      {"--dataset", "--view", "--out", "--method", "--threshold", "--boundary", "--show", "--size"},
      {"--compare"});
  if (!o.positional().empty()) Usage("unexpected argument '" + o.positional()[0] + "' to render");
  const auto dataset = o.value("--dataset");
  const auto view = o.value("--view");
  const auto out = o.value("--out");
  if (!dataset) Usage("render needs --dataset NAME");
  if (!view) Usage("render needs --view \"ex ey ez [tx ty tz [ux uy uz [fov_deg]]]\"");
  if (!out) Usage("render needs --out FILE.png or FILE.svg");
  const std::filesystem::path out_path(*out);
  if (out_path.extension() != ".png" && out_path.extension() != ".svg") {
    Usage("--out must end in .png or .svg, got '" + *out + "'");
  }
  const PictureSettings s = ParseSettings(o);
  Camera camera;
  try {
    camera = ParseCamera(*view, "--view");
  } catch (const Error& e) {
    Usage(e.what());
  }

  const Scene scene = LoadScene(client, *dataset, (s.render.show & kShowBoundary) != 0);
  std::vector<Panel> panels;
  for (const SilhouetteMethod method : Methods(s)) {
    Panel p;
    p.silhouette = client.GetSilhouette(*dataset, camera.eye, MakeViewOptions(s, method), &p.arcs);
    p.caption = Caption(s, method, p);
    panels.push_back(std::move(p));
  }
  RenderPicture(*out, scene, camera, panels, s.render);
  PrintPicture(*out, panels);
  return 0;
}

int RenderViews(Client& client, const std::string& views_file,
                const std::vector<std::string>& args) {
  const Options o(args,
                  {"--render-dir", "--dataset", "--method", "--threshold", "--boundary", "--show",
                   "--size", "--format"},
                  {"--compare"});
  if (!o.positional().empty()) {
    Usage("unexpected argument '" + o.positional()[0] + "' with --render-dir");
  }
  const auto dir = o.value("--render-dir");
  if (!dir || dir->empty()) Usage("--render-dir needs DIR");
  const std::string format = o.value("--format").value_or("png");
  if (format != "png" && format != "svg")
    Usage("--format must be png or svg, got '" + format + "'");
  const PictureSettings s = ParseSettings(o);
  const std::string dataset = o.value("--dataset").value_or("demo");

  // Every view is checked before connecting, as --stream-views does.
  const std::vector<Camera> cameras = ReadViewsFile(views_file);
  std::error_code ec;
  std::filesystem::create_directories(*dir, ec);
  if (ec || !std::filesystem::is_directory(*dir)) {
    throw std::runtime_error("cannot create directory " + *dir + ": " + ec.message());
  }

  const Scene scene = LoadScene(client, dataset, (s.render.show & kShowBoundary) != 0);
  const std::vector<SilhouetteMethod> methods = Methods(s);
  std::vector<std::unique_ptr<ViewStream>> streams;
  for (const SilhouetteMethod m : methods) {
    streams.push_back(client.OpenViewStream(dataset, MakeViewOptions(s, m)));
  }
  for (std::size_t seq = 0; seq < cameras.size(); ++seq) {
    std::vector<Panel> panels;
    for (std::size_t i = 0; i < methods.size(); ++i) {
      streams[i]->Update(cameras[seq].eye, seq);
      Panel p;
      p.silhouette = streams[i]->silhouette();
      p.arcs = streams[i]->arcs();
      p.caption = Caption(s, methods[i], p);
      panels.push_back(std::move(p));
    }
    char name[32];
    std::snprintf(name, sizeof name, "view_%04zu.%s", seq, format.c_str());
    const std::string path = (std::filesystem::path(*dir) / name).string();
    RenderPicture(path, scene, cameras[seq], panels, s.render);
    PrintPicture(path, panels);
  }
  for (auto& stream : streams) stream->Close();
  return 0;
}

}  // namespace ptsil::cli
