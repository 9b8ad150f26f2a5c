// ptsil-client export NAME --lines FILE: the dataset's lines (boundary arcs, sharp-feature edges
// and, for a view, consensus silhouette arcs) as PLY edges or OBJ polylines.

#include <charconv>
#include <cstdio>
#include <filesystem>

#include "commands.h"
#include "ptsil/arcs.h"
#include "ptsil/error.h"

namespace ptsil::cli {
namespace {

// An umbrella edge is a sharp-feature edge when both its ends have a feature weight of at least
// this: a dihedral angle of 45° or more between faces meeting at each end (§5).
constexpr double kDefaultFeatureThreshold = 0.5;

void Append(const std::vector<Arc>& arcs, LineKind kind, std::vector<Line>* lines) {
  for (const Arc& a : arcs) lines->push_back({a[0], a[1], kind});
}

}  // namespace

int ExportLines(Client& client, const std::vector<std::string>& args) {
  const Options o(args, {"--lines", "--view", "--boundary", "--feature-threshold"}, {});
  if (o.positional().size() != 1) Usage("export needs exactly one NAME");
  const std::string name = o.positional()[0];
  const std::string path = *o.value("--lines");
  const std::string ext = std::filesystem::path(path).extension().string();
  if (ext != ".ply" && ext != ".obj") Usage("--lines must end in .ply or .obj, got '" + path + "'");
  double threshold = kDefaultFeatureThreshold;
  if (const auto t = o.value("--feature-threshold")) {
    const auto [end, ec] = std::from_chars(t->data(), t->data() + t->size(), threshold);
    if (ec != std::errc() || end != t->data() + t->size() || !(threshold > 0 && threshold <= 1)) {
      Usage("--feature-threshold must be a number in (0, 1], got '" + *t + "'");
    }
  }
  const BoundaryMode boundary = o.boundary();
  std::optional<Camera> camera;
  if (const auto view = o.value("--view")) {
    try {
      camera = ParseCamera(*view, "--view");
    } catch (const Error& e) {
      Usage(e.what());
    }
  }

  Umbrellas umbrellas;
  const Scene scene = LoadScene(client, name, true, &umbrellas);
  std::vector<Line> lines;
  std::vector<Arc> silhouette_arcs;
  if (camera) {
    ViewOptions v;
    v.arcs = true;
    v.boundary = boundary;
    client.GetSilhouette(name, camera->eye, v, &silhouette_arcs);
    Append(silhouette_arcs, LineKind::kSilhouette, &lines);
  }
  Append(scene.boundary_arcs, LineKind::kBoundary, &lines);
  std::vector<PointId> sharp;
  for (PointId i = 0; i < scene.feature.size(); ++i) {
    if (scene.feature[i] >= threshold) sharp.push_back(i);
  }
  const std::vector<Arc> feature_arcs = MutualEdgeArcs(umbrellas, sharp);
  Append(feature_arcs, LineKind::kFeature, &lines);
  WriteLines(path, scene.points, lines);
  std::printf("wrote %s: %zu vertices, %zu lines (%zu silhouette, %zu boundary, %zu feature)\n",
              path.c_str(), scene.points.size(), lines.size(), silhouette_arcs.size(),
              scene.boundary_arcs.size(), feature_arcs.size());
  return 0;
}

}  // namespace ptsil::cli
