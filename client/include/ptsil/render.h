#pragma once

// Pictures and lines of a silhouetted point cloud (paper §5, Figures 1, 2 and 12): a perspective
// renderer drawing points, silhouette points, consensus arcs, boundary arcs and sharp-feature
// weights with cairo to PNG or SVG, and writers for edge sets as PLY / OBJ line files. Independent
// of the service: the inputs are plain core types.

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/silhouette.h"

namespace ptsil {

/// A perspective camera. The picture's vertical field of view is `fov_deg`; the target is at the
/// picture's centre and `up` points up in it.
struct Camera {
  Eigen::Vector3d eye = Eigen::Vector3d::Zero();  // in the cloud's coordinates
  std::optional<Eigen::Vector3d> target;          // unset = the centre of the bounding box
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  // projected onto the picture plane; when
                                                  // parallel to the view direction, +y (or +x)
  double fov_deg = 40;                            // vertical field of view, (0, 180)
};

/// Parses "ex ey ez [tx ty tz [ux uy uz [fov_deg]]]" (3, 6, 9 or 10 finite numbers, blanks between
/// them). Throws Error(kInvalidArgument) naming the offending token, count or value; `what`
/// prefixes the message (e.g. "views.txt:7" or "--view").
Camera ParseCamera(const std::string& text, const std::string& what);

/// Reads a views file (CONTRACT.md "Views file"): one ParseCamera line per view, `#` starts a
/// comment, blank lines are skipped. Throws Error(kInvalidArgument) naming "FILE:LINE" for a
/// malformed line, and for a file that cannot be opened or holds no views.
std::vector<Camera> ReadViewsFile(const std::string& path);

/// Which layers a picture shows (bit set of Show values).
enum Show : unsigned {
  kShowPoints = 1,      // every point, small and grey
  kShowSilhouette = 2,  // silhouette points, dark and bold
  kShowArcs = 4,        // consensus silhouette arcs, dark and bold
  kShowBoundary = 8,    // boundary arcs and boundary points, blue
  kShowFeatures = 16,   // sharp-feature weights as the alpha of orange dots (§5)
  kShowAll = 31,
};

/// Parses a comma-separated list of "points", "silhouette", "arcs", "boundary", "features" into
/// Show bits; throws Error(kInvalidArgument) naming an unknown word or an empty list.
unsigned ParseShow(const std::string& list);

/// The view-independent part of a picture.
struct Scene {
  Points points;
  std::vector<std::uint8_t> flags;  // per point PointFlag bits (kBoundary is drawn); may be empty
  std::vector<float> feature;       // per point sharp-feature weight in [0, 1]; may be empty
  std::vector<Arc> boundary_arcs;   // view-independent boundary arcs
  double spacing = 0;  // typical distance between neighbouring points; 0 = EstimateSpacing
};

/// Mean distance from a point to its nearest neighbour (over every point; 0 for fewer than 2
/// points). The scale of the hidden-point test and of nothing else.
double EstimateSpacing(const Points& points);

/// What one panel of a picture shows for the camera's eye.
struct Panel {
  std::vector<PointId> silhouette;  // sorted silhouette ids
  std::vector<Arc> arcs;            // consensus arcs (or the edges drawn for thresholding)
  std::string caption;              // drawn under the panel in a strip of kCaptionHeight pixels
                                    // scaled as the markers are; empty = no strip
};

/// Height in pixels of a caption strip in a picture 600 pixels high (it scales with the height).
constexpr int kCaptionHeight = 28;

/// Picture settings.
struct RenderOptions {
  int width = 1200;  // pixels of the whole picture (with --compare, both panels together)
  int height = 900;  // pixels, caption strips included
  unsigned show = kShowAll;
  double splat_radius = 1.5;  // z-buffer splat radius, in units of Scene::spacing
};

/// Per point, 1 when the point is visible from the camera in a picture `width` x `height` pixels,
/// 0 when hidden or behind the eye. The depth test: every point in front of the eye is splatted
/// into a per-pixel z-buffer as a disc of radius splat_radius·h (h = spacing) at its depth; a
/// point is hidden when its own depth exceeds the z-buffer's at its pixel by more than
/// τ = 3h + sqrt(h·D) (D = bounding-box diagonal). The sqrt term is the depth a smooth surface of
/// curvature radius up to D/2 gains within one splat at a rim, so rims (where silhouettes lie)
/// stay visible while other sheets of the surface behind them are hidden.
std::vector<std::uint8_t> VisiblePoints(const Points& points, double spacing, const Camera& camera,
                                        int width, int height, double splat_radius = 1.5);

/// Draws `panels` side by side (each width / panels.size() pixels wide), all from `camera`, to
/// `path`: PNG for a name ending ".png", SVG (pixel units) for ".svg". Hidden points, silhouette
/// points and arcs (VisiblePoints; an arc is hidden when both ends are) are drawn faint rather
/// than culled. Throws Error(kInvalidArgument) for another extension, a size outside 16..16384,
/// ids out of range or no panel; Error(kNotFound) when the file cannot be written.
void RenderPicture(const std::string& path, const Scene& scene, const Camera& camera,
                   const std::vector<Panel>& panels, const RenderOptions& options = {});

/// What an exported line is (its colour in PLY files).
enum class LineKind : std::uint8_t {
  kSilhouette,  // consensus silhouette arc for a view: black
  kBoundary,    // boundary arc: blue
  kFeature,     // sharp-feature edge: orange
};

/// One exported edge between two point ids.
struct Line {
  PointId a = 0, b = 0;
  LineKind kind = LineKind::kBoundary;
};

/// Writes every point as a vertex (vertex i = point id i, so ids survive) and `lines` as edges:
/// ASCII PLY (".ply": `element vertex` x y z float, `element edge` vertex1 vertex2 int with
/// red green blue uchar by kind) or Wavefront OBJ (".obj": `v x y z`, then `l a b` with 1-based
/// indices, one group `g silhouette|boundary|feature` per kind). Throws Error(kInvalidArgument)
/// for another extension or an id out of range, Error(kNotFound) when the file cannot be written.
void WriteLines(const std::string& path, const Points& points, const std::vector<Line>& lines);

}  // namespace ptsil
