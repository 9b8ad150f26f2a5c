#include "ptsil/render.h"

#include <cairo-svg.h>
#include <cairo.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <memory>
#include <sstream>

#include <Eigen/Geometry>

#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/umbrella.h"

namespace ptsil {
namespace {

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// World to pixel projection of one panel's drawing area (origin top left, y down).
class Projector {
 public:
  Projector(const Camera& camera, const Eigen::Vector3d& default_target, int width, int height)
      : eye_(camera.eye), width_(width), height_(height) {
    if (!camera.eye.allFinite()) throw Error(ErrorCode::kInvalidArgument, "the eye is not finite");
    if (!(camera.fov_deg > 0 && camera.fov_deg < 180)) {
      throw Error(ErrorCode::kInvalidArgument,
                  "fov_deg " + std::to_string(camera.fov_deg) + " is not in (0, 180)");
    }
    const Eigen::Vector3d target = camera.target.value_or(default_target);
    forward_ = target - eye_;
    if (!(forward_.norm() > 0)) {
      throw Error(ErrorCode::kInvalidArgument, "the eye is at the target: no view direction");
    }
    forward_.normalize();
    for (const Eigen::Vector3d& up :
         {camera.up, Eigen::Vector3d::UnitY().eval(), Eigen::Vector3d::UnitX().eval()}) {
      right_ = forward_.cross(up);
      if (right_.norm() > 1e-6 * up.norm()) break;
    }
    right_.normalize();
    up_ = right_.cross(forward_);
    focal_ = 0.5 * height / std::tan(0.5 * camera.fov_deg * kPi / 180);
  }

  // Pixel position and depth along the view direction; false behind (or at) the eye.
  bool Project(const Eigen::Vector3d& p, double* x, double* y, double* depth) const {
    const Eigen::Vector3d d = p - eye_;
    const double z = d.dot(forward_);
    if (!(z > near_)) return false;
    *x = 0.5 * width_ + focal_ * d.dot(right_) / z;
    *y = 0.5 * height_ - focal_ * d.dot(up_) / z;
    *depth = z;
    return true;
  }
  void set_near(double near) { near_ = near; }
  double focal() const { return focal_; }

 private:
  Eigen::Vector3d eye_, forward_, right_, up_;
  int width_, height_;
  double focal_ = 1;
  double near_ = 0;
};

struct Projected {
  float x = 0, y = 0;
  bool front = false;  // in front of the eye
};

std::vector<Projected> ProjectAll(const Projector& projector, const Points& points) {
  std::vector<Projected> out(points.size());
  for (std::size_t i = 0; i < points.size(); ++i) {
    double x, y, z;
    if (projector.Project(points[i], &x, &y, &z)) {
      out[i] = {static_cast<float>(x), static_cast<float>(y), true};
    }
  }
  return out;
}

std::vector<std::uint8_t> Visibility(const Projector& projector, const Points& points,
                                     double spacing, double diagonal, int width, int height,
                                     double splat_radius) {
  std::vector<float> zbuf(std::size_t(width) * height, std::numeric_limits<float>::infinity());
  std::vector<double> xs(points.size()), ys(points.size()), zs(points.size(), -1);
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!projector.Project(points[i], &xs[i], &ys[i], &zs[i])) {
      zs[i] = -1;
      continue;
    }
    // Splats larger than 64 pixels only come from points next to the eye; capping them keeps the
    // cost bounded without changing what is hidden behind the rest of the cloud.
    const double r = std::clamp(splat_radius * spacing * projector.focal() / zs[i], 0.5, 64.0);
    const int x0 = std::max(0, static_cast<int>(std::floor(xs[i] - r)));
    const int x1 = std::min(width - 1, static_cast<int>(std::floor(xs[i] + r)));
    const int y0 = std::max(0, static_cast<int>(std::floor(ys[i] - r)));
    const int y1 = std::min(height - 1, static_cast<int>(std::floor(ys[i] + r)));
    const float z = static_cast<float>(zs[i]);
    for (int y = y0; y <= y1; ++y) {
      const double dy = y + 0.5 - ys[i];
      for (int x = x0; x <= x1; ++x) {
        const double dx = x + 0.5 - xs[i];
        if (dx * dx + dy * dy > r * r) continue;
        float& cell = zbuf[std::size_t(y) * width + x];
        cell = std::min(cell, z);
      }
    }
  }
  const double tau = 3 * spacing + std::sqrt(spacing * diagonal);
  std::vector<std::uint8_t> visible(points.size(), 0);
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (zs[i] < 0) continue;
    const int x = static_cast<int>(std::floor(xs[i])), y = static_cast<int>(std::floor(ys[i]));
    if (x < 0 || y < 0 || x >= width || y >= height) {
      visible[i] = 1;  // outside the picture: nothing to compare with, and never drawn
      continue;
    }
    visible[i] = zs[i] <= zbuf[std::size_t(y) * width + x] + tau ? 1 : 0;
  }
  return visible;
}

Projector MakeProjector(const Points& points, const Camera& camera, int width, int height,
                        double* diagonal) {
  const Bounds bounds = ComputeBounds(points);
  *diagonal = bounds.Diagonal();
  Projector projector(camera, bounds.Center(), width, height);
  // Points closer than a millionth of the cloud's size would project to infinity.
  projector.set_near(1e-6 * std::max(*diagonal, 1e-300));
  return projector;
}

struct Rgb {
  double r, g, b;
};
constexpr Rgb kGrey{0.55, 0.55, 0.58};
constexpr Rgb kDark{0.03, 0.03, 0.08};
constexpr Rgb kBlue{0.10, 0.40, 0.90};
constexpr Rgb kOrange{0.95, 0.45, 0.05};
constexpr double kHiddenAlpha = 0.22;  // hidden things are drawn this much fainter

using CairoPtr = std::unique_ptr<cairo_t, decltype(&cairo_destroy)>;
using SurfacePtr = std::unique_ptr<cairo_surface_t, decltype(&cairo_surface_destroy)>;

void AddDot(cairo_t* cr, const Projected& p, double radius) {
  cairo_new_sub_path(cr);
  cairo_arc(cr, p.x, p.y, radius, 0, 2 * kPi);
}

void Fill(cairo_t* cr, const Rgb& c, double alpha) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
  cairo_fill(cr);
}

void Stroke(cairo_t* cr, const Rgb& c, double alpha, double width) {
  cairo_set_source_rgba(cr, c.r, c.g, c.b, alpha);
  cairo_set_line_width(cr, width);
  cairo_set_line_cap(cr, CAIRO_LINE_CAP_ROUND);
  cairo_stroke(cr);
}

// Dots for `ids` in one colour, visible ones at `alpha`, hidden ones fainter: two fills.
template <typename Ids>
void DrawDots(cairo_t* cr, const std::vector<Projected>& at, const std::vector<std::uint8_t>& vis,
              const Ids& ids, double radius, const Rgb& c, double alpha) {
  for (int pass = 1; pass >= 0; --pass) {
    bool any = false;
    for (const PointId id : ids) {
      if (!at[id].front || vis[id] != pass) continue;
      AddDot(cr, at[id], radius);
      any = true;
    }
    if (any) Fill(cr, c, pass ? alpha : alpha * kHiddenAlpha);
  }
}

void DrawArcs(cairo_t* cr, const std::vector<Projected>& at, const std::vector<std::uint8_t>& vis,
              const std::vector<Arc>& arcs, double width, const Rgb& c) {
  for (int pass = 1; pass >= 0; --pass) {
    bool any = false;
    for (const Arc& a : arcs) {
      if (!at[a[0]].front || !at[a[1]].front) continue;
      if ((vis[a[0]] || vis[a[1]]) != (pass == 1)) continue;
      cairo_move_to(cr, at[a[0]].x, at[a[0]].y);
      cairo_line_to(cr, at[a[1]].x, at[a[1]].y);
      any = true;
    }
    if (any) Stroke(cr, c, pass ? 1.0 : kHiddenAlpha, width);
  }
}

void CheckIds(const std::vector<PointId>& ids, std::size_t n, const char* what) {
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] >= n) {
      throw Error(ErrorCode::kInvalidArgument,
                  std::string(what) + "[" + std::to_string(i) + "] = " + std::to_string(ids[i]) +
                      " is not a point id (the cloud has " + std::to_string(n) + " points)");
    }
  }
}

void CheckArcs(const std::vector<Arc>& arcs, std::size_t n, const char* what) {
  for (std::size_t i = 0; i < arcs.size(); ++i) {
    if (arcs[i][0] >= n || arcs[i][1] >= n) {
      throw Error(ErrorCode::kInvalidArgument, std::string(what) + "[" + std::to_string(i) +
                                                   "] has an endpoint that is not a point id " +
                                                   "(the cloud has " + std::to_string(n) +
                                                   " points)");
    }
  }
}

void DrawPanel(cairo_t* cr, const Scene& scene, const std::vector<Projected>& at,
               const std::vector<std::uint8_t>& vis, const Panel& panel, unsigned show,
               double scale) {
  const std::size_t n = scene.points.size();
  if (show & kShowPoints) {
    struct All {
      std::size_t n;
      struct It {
        PointId i;
        PointId operator*() const { return i; }
        It& operator++() { return ++i, *this; }
        bool operator!=(const It& o) const { return i != o.i; }
      };
      It begin() const { return {0}; }
      It end() const { return {static_cast<PointId>(n)}; }
    };
    DrawDots(cr, at, vis, All{n}, 0.9 * scale, kGrey, 0.85);
  }
  if ((show & kShowFeatures) && scene.feature.size() == n) {
    // §5: the weight is the dot's opacity; ten opacity levels keep the number of fills small.
    constexpr int kLevels = 10;
    std::vector<std::vector<PointId>> levels(kLevels);
    for (PointId i = 0; i < n; ++i) {
      const int level = static_cast<int>(std::clamp(scene.feature[i], 0.0f, 1.0f) * kLevels);
      if (level > 0) levels[std::min(level, kLevels) - 1].push_back(i);
    }
    for (int l = 0; l < kLevels; ++l) {
      DrawDots(cr, at, vis, levels[l], 1.5 * scale, kOrange, (l + 1.0) / kLevels);
    }
  }
  if (show & kShowBoundary) {
    DrawArcs(cr, at, vis, scene.boundary_arcs, 1.6 * scale, kBlue);
    if (scene.flags.size() == n) {
      std::vector<PointId> boundary;
      for (PointId i = 0; i < n; ++i) {
        if (scene.flags[i] & kBoundary) boundary.push_back(i);
      }
      DrawDots(cr, at, vis, boundary, 1.3 * scale, kBlue, 1.0);
    }
  }
  if (show & kShowArcs) DrawArcs(cr, at, vis, panel.arcs, 2.2 * scale, kDark);
  if (show & kShowSilhouette) DrawDots(cr, at, vis, panel.silhouette, 1.8 * scale, kDark, 1.0);
}

void DrawCaption(cairo_t* cr, const std::string& text, double width, double top, double height,
                 double scale) {
  cairo_select_font_face(cr, "sans-serif", CAIRO_FONT_SLANT_NORMAL, CAIRO_FONT_WEIGHT_NORMAL);
  cairo_set_font_size(cr, 15 * scale);
  cairo_text_extents_t extents;
  cairo_text_extents(cr, text.c_str(), &extents);
  const double x = std::max(2.0, 0.5 * (width - extents.width) - extents.x_bearing);
  const double y = top + 0.5 * (height - extents.height) - extents.y_bearing;
  cairo_set_source_rgb(cr, 0.1, 0.1, 0.1);
  cairo_move_to(cr, x, y);
  cairo_show_text(cr, text.c_str());
}

}  // namespace

unsigned ParseShow(const std::string& list) {
  static const std::pair<const char*, Show> kNames[] = {{"points", kShowPoints},
                                                        {"silhouette", kShowSilhouette},
                                                        {"arcs", kShowArcs},
                                                        {"boundary", kShowBoundary},
                                                        {"features", kShowFeatures}};
  unsigned show = 0;
  std::stringstream in(list);
  std::string word;
  while (std::getline(in, word, ',')) {
    bool known = false;
    for (const auto& [name, bit] : kNames) {
      if (word == name) {
        show |= bit;
        known = true;
      }
    }
    if (!known) {
      throw Error(ErrorCode::kInvalidArgument,
                  "--show: unknown layer '" + word +
                      "' (expected points, silhouette, arcs, boundary, features)");
    }
  }
  if (show == 0) throw Error(ErrorCode::kInvalidArgument, "--show: no layer given");
  return show;
}

double EstimateSpacing(const Points& points) {
  if (points.size() < 2) return 0;
  KnnOptions options;
  options.k = 1;
  const KnnGraph knn = ComputeKnn(points, options);
  double sum = 0;
  for (const float d : knn.distances) sum += d;
  return sum / knn.distances.size();
}

std::vector<std::uint8_t> VisiblePoints(const Points& points, double spacing, const Camera& camera,
                                        int width, int height, double splat_radius) {
  if (width < 1 || height < 1) {
    throw Error(ErrorCode::kInvalidArgument, "picture size " + std::to_string(width) + "x" +
                                                 std::to_string(height) + " is empty");
  }
  double diagonal = 0;
  const Projector projector = MakeProjector(points, camera, width, height, &diagonal);
  return Visibility(projector, points, spacing, diagonal, width, height, splat_radius);
}

void RenderPicture(const std::string& path, const Scene& scene, const Camera& camera,
                   const std::vector<Panel>& panels, const RenderOptions& options) {
  const bool png = EndsWith(path, ".png"), svg = EndsWith(path, ".svg");
  if (!png && !svg) {
    throw Error(ErrorCode::kInvalidArgument,
                "picture file '" + path + "' must end in .png or .svg");
  }
  const int w = options.width, h = options.height;
  if (w < 16 || h < 16 || w > 16384 || h > 16384) {
    throw Error(ErrorCode::kInvalidArgument, "picture size " + std::to_string(w) + "x" +
                                                 std::to_string(h) +
                                                 " is outside 16x16 .. 16384x16384");
  }
  if (panels.empty()) throw Error(ErrorCode::kInvalidArgument, "nothing to draw: no panel");
  const std::size_t n = scene.points.size();
  if (!scene.flags.empty() && scene.flags.size() != n) {
    throw Error(ErrorCode::kInvalidArgument, "scene: " + std::to_string(scene.flags.size()) +
                                                 " flags for " + std::to_string(n) + " points");
  }
  if (!scene.feature.empty() && scene.feature.size() != n) {
    throw Error(ErrorCode::kInvalidArgument, "scene: " + std::to_string(scene.feature.size()) +
                                                 " feature weights for " + std::to_string(n) +
                                                 " points");
  }
  CheckArcs(scene.boundary_arcs, n, "boundary_arcs");
  for (const Panel& p : panels) {
    CheckIds(p.silhouette, n, "silhouette");
    CheckArcs(p.arcs, n, "arcs");
  }

  // Markers scale with the height, but never below what stays visible in a small picture.
  const double scale = std::max(0.75, h / 600.0);
  const int panel_w = w / static_cast<int>(panels.size());
  const bool captions =
      std::any_of(panels.begin(), panels.end(), [](const Panel& p) { return !p.caption.empty(); });
  const int caption_h = captions ? static_cast<int>(std::lround(kCaptionHeight * scale)) : 0;
  const int draw_h = h - caption_h;
  if (panel_w < 16 || draw_h < 16) {
    throw Error(ErrorCode::kInvalidArgument, "picture size " + std::to_string(w) + "x" +
                                                 std::to_string(h) +
                                                 " leaves panels smaller than 16x16 pixels");
  }
  const double spacing = scene.spacing > 0 ? scene.spacing : EstimateSpacing(scene.points);
  double diagonal = 0;
  const Projector projector = MakeProjector(scene.points, camera, panel_w, draw_h, &diagonal);
  const std::vector<Projected> at = ProjectAll(projector, scene.points);
  const std::vector<std::uint8_t> vis =
      Visibility(projector, scene.points, spacing, diagonal, panel_w, draw_h, options.splat_radius);

  SurfacePtr surface(png ? cairo_image_surface_create(CAIRO_FORMAT_ARGB32, w, h)
                         : cairo_svg_surface_create(path.c_str(), w, h),
                     cairo_surface_destroy);
  if (cairo_surface_status(surface.get()) != CAIRO_STATUS_SUCCESS) {
    throw Error(ErrorCode::kNotFound,
                "cannot create " + path + ": " +
                    cairo_status_to_string(cairo_surface_status(surface.get())));
  }
  if (svg) cairo_svg_surface_set_document_unit(surface.get(), CAIRO_SVG_UNIT_PX);
  CairoPtr cr(cairo_create(surface.get()), cairo_destroy);
  cairo_t* c = cr.get();
  cairo_set_source_rgb(c, 1, 1, 1);
  cairo_paint(c);
  for (std::size_t i = 0; i < panels.size(); ++i) {
    cairo_save(c);
    cairo_translate(c, static_cast<double>(i) * panel_w, 0);
    cairo_rectangle(c, 0, 0, panel_w, draw_h);
    cairo_clip(c);
    DrawPanel(c, scene, at, vis, panels[i], options.show, scale);
    cairo_reset_clip(c);
    if (!panels[i].caption.empty()) {
      DrawCaption(c, panels[i].caption, panel_w, draw_h, caption_h, scale);
    }
    if (i > 0) {
      cairo_move_to(c, 0.5, 0);
      cairo_line_to(c, 0.5, h);
      Stroke(c, {0.8, 0.8, 0.8}, 1.0, 1.0);
    }
    cairo_restore(c);
  }
  cr.reset();
  cairo_status_t status = CAIRO_STATUS_SUCCESS;
  if (png) {
    status = cairo_surface_write_to_png(surface.get(), path.c_str());
  } else {
    cairo_surface_finish(surface.get());
    status = cairo_surface_status(surface.get());
  }
  if (status != CAIRO_STATUS_SUCCESS) {
    throw Error(ErrorCode::kNotFound,
                "cannot write " + path + ": " + cairo_status_to_string(status));
  }
}

void WriteLines(const std::string& path, const Points& points, const std::vector<Line>& lines) {
  const bool ply = EndsWith(path, ".ply"), obj = EndsWith(path, ".obj");
  if (!ply && !obj) {
    throw Error(ErrorCode::kInvalidArgument, "line file '" + path + "' must end in .ply or .obj");
  }
  for (std::size_t i = 0; i < lines.size(); ++i) {
    if (lines[i].a >= points.size() || lines[i].b >= points.size()) {
      throw Error(ErrorCode::kInvalidArgument, "line " + std::to_string(i) +
                                                   " has an endpoint that is not a point id (" +
                                                   std::to_string(points.size()) + " points)");
    }
  }
  std::unique_ptr<std::FILE, decltype(&std::fclose)> file(std::fopen(path.c_str(), "wb"),
                                                          std::fclose);
  if (!file) {
    throw Error(ErrorCode::kNotFound, "cannot create " + path + ": " + std::strerror(errno));
  }
  std::FILE* f = file.get();
  static const char* kKindNames[] = {"silhouette", "boundary", "feature"};
  static const int kKindRgb[][3] = {{0, 0, 0}, {25, 100, 230}, {240, 115, 15}};
  if (ply) {
    std::fprintf(f,
                 "ply\nformat ascii 1.0\ncomment ptsil lines: vertex i is point id i; edge colour "
                 "black = silhouette arc, blue = boundary arc, orange = sharp-feature edge\n"
                 "element vertex %zu\nproperty float x\nproperty float y\nproperty float z\n"
                 "element edge %zu\nproperty int vertex1\nproperty int vertex2\n"
                 "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
                 points.size(), lines.size());
    for (const auto& p : points) std::fprintf(f, "%.9g %.9g %.9g\n", p.x(), p.y(), p.z());
    for (const Line& l : lines) {
      const int* rgb = kKindRgb[static_cast<int>(l.kind)];
      std::fprintf(f, "%u %u %d %d %d\n", l.a, l.b, rgb[0], rgb[1], rgb[2]);
    }
  } else {
    std::fprintf(f, "# ptsil lines: vertex i is point id i (1-based in 'l' lines)\n");
    for (const auto& p : points) std::fprintf(f, "v %.9g %.9g %.9g\n", p.x(), p.y(), p.z());
    for (int kind = 0; kind < 3; ++kind) {
      bool group = false;
      for (const Line& l : lines) {
        if (static_cast<int>(l.kind) != kind) continue;
        if (!group) std::fprintf(f, "g %s\n", kKindNames[kind]);
        group = true;
        std::fprintf(f, "l %u %u\n", l.a + 1, l.b + 1);
      }
    }
  }
  const bool failed = std::ferror(f) != 0;
  if (std::fclose(file.release()) != 0 || failed) {
    throw Error(ErrorCode::kNotFound, "cannot write " + path + ": " + std::strerror(errno));
  }
}

}  // namespace ptsil
