#include "mesh_truth.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <map>
#include <numeric>
#include <random>
#include <sstream>
#include <utility>

#include <nanoflann.hpp>

#include "ptsil/error.h"

namespace ptsil::quality {
namespace {

constexpr double kDegree = 3.14159265358979323846 / 180;

// Non-empty lines of a text file with '#' comments removed, split into whitespace tokens, with
// the line number for messages.
class OffLines {
 public:
  OffLines(std::istream& in, const std::string& name) : in_(in), name_(name) {}

  // Reads the next non-empty line into tokens(); false at the end of the stream.
  bool Next() {
    std::string line;
    while (std::getline(in_, line)) {
      ++line_;
      const std::size_t hash = line.find('#');
      if (hash != std::string::npos) line.resize(hash);
      std::istringstream words(line);
      tokens_.clear();
      for (std::string w; words >> w;) tokens_.push_back(std::move(w));
      if (!tokens_.empty()) return true;
    }
    if (in_.bad()) Fail("read error");
    tokens_.clear();
    return false;
  }

  // Next(), failing with "expected <what>" at the end of the file.
  void Require(const std::string& what) {
    if (!Next()) Fail("unexpected end of file, expected " + what);
  }

  const std::vector<std::string>& tokens() const { return tokens_; }

  [[noreturn]] void Fail(const std::string& what) const {
    throw Error(ErrorCode::kInvalidArgument, name_ + ":" + std::to_string(line_) + ": " + what);
  }

  double Number(std::size_t i, const std::string& what) const {
    if (i >= tokens_.size()) Fail("expected " + what + ", found end of line");
    const char* s = tokens_[i].c_str();
    char* end = nullptr;
    errno = 0;
    const double v = std::strtod(s, &end);
    if (end == s || *end != '\0') Fail("expected " + what + ", found '" + tokens_[i] + "'");
    if (!std::isfinite(v) || errno == ERANGE) {
      Fail(what + " '" + tokens_[i] + "' is not a finite number");
    }
    return v;
  }

  std::uint64_t Count(std::size_t i, const std::string& what, std::uint64_t limit) const {
    if (i >= tokens_.size()) Fail("expected " + what + ", found end of line");
    const std::string& t = tokens_[i];
    if (t.empty() || t.size() > 19 ||
        !std::all_of(t.begin(), t.end(), [](char c) { return c >= '0' && c <= '9'; })) {
      Fail("expected " + what + " (a non-negative integer), found '" + t + "'");
    }
    const std::uint64_t v = std::stoull(t);
    if (v > limit)
      Fail(what + " " + t + " is out of range (at most " + std::to_string(limit) + ")");
    return v;
  }

 private:
  std::istream& in_;
  const std::string& name_;
  std::size_t line_ = 0;
  std::vector<std::string> tokens_;
};

// Whether triangle t traverses edge (a, b) from a to b.
bool Traverses(const Triangle& t, PointId a, PointId b) {
  for (int i = 0; i < 3; ++i) {
    if (t[i] == a) return t[(i + 1) % 3] == b;
  }
  return false;
}

Eigen::Vector3d AreaVector(const Points& v, const Triangle& t) {
  return (v[t[1]] - v[t[0]]).cross(v[t[2]] - v[t[0]]);
}

PointGraph GraphFromPairs(std::size_t n, std::vector<std::pair<PointId, PointId>> pairs) {
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  PointGraph g;
  g.begin.assign(n + 1, 0);
  for (const auto& [a, b] : pairs) ++g.begin[a + 1];
  std::partial_sum(g.begin.begin(), g.begin.end(), g.begin.begin());
  g.adjacent.reserve(pairs.size());
  for (const auto& pair : pairs) g.adjacent.push_back(pair.second);
  return g;
}

// An indexed binary max-heap of weights with decrease-key, ties by smaller id first.
class WeightHeap {
 public:
  explicit WeightHeap(std::vector<double> weight) : weight_(std::move(weight)) {
    heap_.resize(weight_.size());
    std::iota(heap_.begin(), heap_.end(), 0);
    slot_.resize(weight_.size());
    for (std::size_t i = 0; i < heap_.size(); ++i) slot_[heap_[i]] = i;
    for (std::size_t i = heap_.size() / 2; i-- > 0;) Down(i);
  }
  bool empty() const { return heap_.empty(); }
  std::uint32_t PopMax() {
    const std::uint32_t top = heap_[0];
    Swap(0, heap_.size() - 1);
    heap_.pop_back();
    slot_[top] = kGone;
    if (!heap_.empty()) Down(0);
    return top;
  }
  bool Contains(std::uint32_t id) const { return slot_[id] != kGone; }
  void Decrease(std::uint32_t id, double by) {
    weight_[id] -= by;
    Down(slot_[id]);
  }

 private:
  static constexpr std::size_t kGone = std::numeric_limits<std::size_t>::max();
  bool Before(std::uint32_t a, std::uint32_t b) const {
    return weight_[a] > weight_[b] || (weight_[a] == weight_[b] && a < b);
  }
  void Swap(std::size_t i, std::size_t j) {
    std::swap(heap_[i], heap_[j]);
    slot_[heap_[i]] = i;
    slot_[heap_[j]] = j;
  }
  void Down(std::size_t i) {
    for (;;) {
      std::size_t best = i;
      for (std::size_t c = 2 * i + 1; c <= 2 * i + 2 && c < heap_.size(); ++c) {
        if (Before(heap_[c], heap_[best])) best = c;
      }
      if (best == i) return;
      Swap(i, best);
      i = best;
    }
  }
  std::vector<double> weight_;
  std::vector<std::uint32_t> heap_;
  std::vector<std::size_t> slot_;
};

// The distance from x to segment ab.
double SegmentDistance(const Eigen::Vector3d& x, const Eigen::Vector3d& a,
                       const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double len2 = ab.squaredNorm();
  const double s = len2 > 0 ? std::clamp((x - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + s * ab - x).norm();
}

}  // namespace

TriMesh ReadOffMesh(std::istream& in, const std::string& name) {
  OffLines lines(in, name);
  lines.Require("an OFF header");
  const std::string& keyword = lines.tokens()[0];
  const std::size_t off = keyword.size() >= 3 ? keyword.size() - 3 : 0;
  if (keyword.size() < 3 || keyword.compare(off, 3, "OFF") != 0 ||
      keyword.find_first_not_of("STCN") < off) {
    lines.Fail("expected an OFF header ([ST][C][N]OFF), found '" + keyword + "'");
  }
  std::size_t first = 1;
  if (lines.tokens().size() > 1 && lines.tokens()[1] == "BINARY") {
    lines.Fail("binary OFF is not supported");
  }
  if (lines.tokens().size() == 1) {
    lines.Require("the vertex and face counts");
    first = 0;
  }
  constexpr std::uint64_t kMaxCount = std::numeric_limits<PointId>::max();
  const std::uint64_t num_vertices = lines.Count(first, "the vertex count", kMaxCount);
  const std::uint64_t num_faces = lines.Count(first + 1, "the face count", kMaxCount);
  TriMesh mesh;
  constexpr std::uint64_t kReserve = 1 << 24;  // a header's counts are not trusted with memory
  mesh.vertices.reserve(std::min(num_vertices, kReserve));
  for (std::uint64_t v = 0; v < num_vertices; ++v) {
    lines.Require("vertex " + std::to_string(v));
    const std::string what = "coordinate of vertex " + std::to_string(v);
    mesh.vertices.emplace_back(lines.Number(0, "the x " + what), lines.Number(1, "the y " + what),
                               lines.Number(2, "the z " + what));
  }
  mesh.polygons = num_faces;
  mesh.triangles.reserve(std::min(num_faces, kReserve));
  std::vector<PointId> polygon;
  for (std::uint64_t f = 0; f < num_faces; ++f) {
    const std::string face = "face " + std::to_string(f);
    lines.Require(face);
    const std::uint64_t size = lines.Count(0, "the vertex count of " + face, 1u << 20);
    if (size == 0) lines.Fail(face + " has no vertices");
    polygon.clear();
    for (std::uint64_t j = 0; j < size; ++j) {
      const std::uint64_t id =
          lines.Count(1 + j, "vertex index " + std::to_string(j) + " of " + face, kMaxCount);
      if (id >= num_vertices) {
        lines.Fail("vertex index " + std::to_string(id) + " of " + face + " is out of range (" +
                   std::to_string(num_vertices) + " vertices)");
      }
      polygon.push_back(static_cast<PointId>(id));
    }
    std::vector<PointId> distinct = polygon;
    std::sort(distinct.begin(), distinct.end());
    if (std::unique(distinct.begin(), distinct.end()) - distinct.begin() < 3) {
      ++mesh.skipped_faces;
      continue;
    }
    for (std::size_t j = 1; j + 1 < polygon.size(); ++j) {
      const Triangle t = {polygon[0], polygon[j], polygon[j + 1]};
      if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2]) {
        ++mesh.skipped_faces;
        continue;
      }
      mesh.triangles.push_back(t);
    }
  }
  if (lines.Next()) lines.Fail("unexpected data after the last face");
  return mesh;
}

TriMesh ReadOffMesh(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kNotFound, path + ": cannot open the file");
  return ReadOffMesh(in, path);
}

MeshEdges BuildEdges(const std::vector<Triangle>& triangles) {
  std::vector<std::pair<std::uint64_t, std::uint32_t>> uses;
  uses.reserve(3 * triangles.size());
  for (std::uint32_t f = 0; f < triangles.size(); ++f) {
    for (int i = 0; i < 3; ++i) {
      const PointId a = triangles[f][i], b = triangles[f][(i + 1) % 3];
      uses.emplace_back(std::uint64_t{std::min(a, b)} << 32 | std::max(a, b), f);
    }
  }
  std::sort(uses.begin(), uses.end());
  MeshEdges edges;
  edges.faces.reserve(uses.size());
  for (std::size_t i = 0; i < uses.size(); ++i) {
    if (i == 0 || uses[i].first != uses[i - 1].first) {
      edges.face_begin.push_back(static_cast<std::uint32_t>(edges.faces.size()));
      edges.ends.push_back({static_cast<PointId>(uses[i].first >> 32),
                            static_cast<PointId>(uses[i].first & 0xffffffffu)});
    }
    edges.faces.push_back(uses[i].second);
  }
  edges.face_begin.push_back(static_cast<std::uint32_t>(edges.faces.size()));
  return edges;
}

OrientReport OrientFaces(const MeshEdges& edges, std::vector<Triangle>* triangles) {
  std::vector<Triangle>& t = *triangles;
  const std::size_t num_faces = t.size();
  // Faces adjacent through manifold edges, with the edge.
  std::vector<std::uint32_t> begin(num_faces + 1, 0);
  for (std::size_t e = 0; e < edges.size(); ++e) {
    if (edges.FaceCount(e) != 2) continue;
    ++begin[edges.faces[edges.face_begin[e]] + 1];
    ++begin[edges.faces[edges.face_begin[e] + 1] + 1];
  }
  std::partial_sum(begin.begin(), begin.end(), begin.begin());
  std::vector<std::pair<std::uint32_t, std::uint32_t>> adjacent(begin.back());
  std::vector<std::uint32_t> fill(begin.begin(), begin.end() - 1);
  for (std::uint32_t e = 0; e < edges.size(); ++e) {
    if (edges.FaceCount(e) != 2) continue;
    const std::uint32_t f = edges.faces[edges.face_begin[e]];
    const std::uint32_t g = edges.faces[edges.face_begin[e] + 1];
    adjacent[fill[f]++] = {g, e};
    adjacent[fill[g]++] = {f, e};
  }
  OrientReport report;
  std::vector<std::uint8_t> seen(num_faces, 0);
  std::vector<std::uint32_t> queue;
  for (std::uint32_t start = 0; start < num_faces; ++start) {
    if (seen[start]) continue;
    ++report.components;
    seen[start] = 1;
    queue.assign(1, start);
    for (std::size_t head = 0; head < queue.size(); ++head) {
      const std::uint32_t f = queue[head];
      for (std::uint32_t i = begin[f]; i < begin[f + 1]; ++i) {
        const auto [g, e] = adjacent[i];
        if (seen[g]) continue;
        const PointId a = edges.ends[e][0], b = edges.ends[e][1];
        if (Traverses(t[f], a, b) == Traverses(t[g], a, b)) {
          std::swap(t[g][1], t[g][2]);
          ++report.flipped;
        }
        seen[g] = 1;
        queue.push_back(g);
      }
    }
  }
  for (std::size_t e = 0; e < edges.size(); ++e) {
    if (edges.FaceCount(e) != 2) continue;
    const PointId a = edges.ends[e][0], b = edges.ends[e][1];
    report.conflicts += Traverses(t[edges.faces[edges.face_begin[e]]], a, b) ==
                        Traverses(t[edges.faces[edges.face_begin[e] + 1]], a, b);
  }
  return report;
}

namespace {

// Boundary loops (components of the boundary edges, by union-find) and the vertices of those at
// most kSmallHoleEdges mean edge lengths across.
void MarkSmallHoles(MeshTruth& truth, MeshFacts& facts) {
  const Points& v = truth.mesh.vertices;
  std::vector<PointId> parent(v.size());
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](PointId x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  double length = 0;
  for (std::size_t e = 0; e < truth.edges.size(); ++e) {
    const auto [a, b] = truth.edges.ends[e];
    length += (v[a] - v[b]).norm();
    if (truth.edges.FaceCount(e) == 1) parent[find(a)] = find(b);
  }
  truth.small_hole.assign(v.size(), 0);
  if (truth.edges.size() == 0) return;
  const double limit = kSmallHoleEdges * length / truth.edges.size();
  std::map<PointId, std::vector<PointId>> loops;
  for (PointId x = 0; x < v.size(); ++x) {
    if (truth.vertex_features[x] & kBoundaryFeature) loops[find(x)].push_back(x);
  }
  facts.boundary_loops = loops.size();
  for (const auto& [root, loop] : loops) {
    // A box side beyond the limit already rules the loop out (and keeps the pairwise scan off
    // long rims); what is left lies in a small box, so holds few vertices.
    Eigen::Vector3d lo = v[loop[0]], hi = v[loop[0]];
    for (const PointId x : loop) {
      lo = lo.cwiseMin(v[x]);
      hi = hi.cwiseMax(v[x]);
    }
    if ((hi - lo).maxCoeff() > limit) continue;
    double across = 0;
    for (const PointId a : loop)
      for (const PointId b : loop) across = std::max(across, (v[a] - v[b]).norm());
    if (across > limit) continue;
    for (const PointId x : loop) truth.small_hole[x] = 1;
    facts.small_hole_vertices += loop.size();
  }
}

}  // namespace

MeshTruth AnalyzeMesh(TriMesh mesh, double sharp_angle_deg) {
  MeshTruth truth;
  MeshFacts& facts = truth.facts;
  truth.edges = BuildEdges(mesh.triangles);
  const OrientReport orient = OrientFaces(truth.edges, &mesh.triangles);
  truth.mesh = std::move(mesh);
  const Points& v = truth.mesh.vertices;
  const std::vector<Triangle>& tris = truth.mesh.triangles;
  const std::size_t nv = v.size(), nf = tris.size();
  facts.vertices = nv;
  facts.polygons = truth.mesh.polygons;
  facts.triangles = nf;
  facts.skipped_faces = truth.mesh.skipped_faces;
  facts.components = orient.components;
  facts.flipped_faces = orient.flipped;
  facts.orientation_conflicts = orient.conflicts;
  facts.edges = truth.edges.size();

  truth.face_normals.resize(nf);
  truth.face_centroids.resize(nf);
  truth.vertex_normals.assign(nv, Eigen::Vector3d::Zero());
  truth.vertex_face_begin.assign(nv + 1, 0);
  for (std::size_t f = 0; f < nf; ++f) {
    const Triangle& t = tris[f];
    const Eigen::Vector3d area = AreaVector(v, t);
    const double norm = area.norm();
    facts.zero_area_faces += !(norm > 0);
    truth.face_normals[f] = norm > 0 ? Eigen::Vector3d(area / norm) : Eigen::Vector3d::Zero();
    truth.face_centroids[f] = (v[t[0]] + v[t[1]] + v[t[2]]) / 3;
    for (PointId x : t) {
      truth.vertex_normals[x] += area;
      ++truth.vertex_face_begin[x + 1];
    }
  }
  std::partial_sum(truth.vertex_face_begin.begin(), truth.vertex_face_begin.end(),
                   truth.vertex_face_begin.begin());
  truth.vertex_faces.resize(3 * nf);
  std::vector<std::uint32_t> fill(truth.vertex_face_begin.begin(),
                                  truth.vertex_face_begin.end() - 1);
  for (std::uint32_t f = 0; f < nf; ++f) {
    for (PointId x : tris[f]) truth.vertex_faces[fill[x]++] = f;
  }
  for (Eigen::Vector3d& n : truth.vertex_normals) {
    const double norm = n.norm();
    n = norm > 0 ? Eigen::Vector3d(n / norm) : Eigen::Vector3d::Zero();
  }

  const double cos_sharp = std::cos(sharp_angle_deg * kDegree);
  truth.edge_features.assign(truth.edges.size(), 0);
  truth.vertex_features.assign(nv, 0);
  for (std::size_t e = 0; e < truth.edges.size(); ++e) {
    const std::size_t count = truth.edges.FaceCount(e);
    std::uint8_t feature = 0;
    if (count == 1) {
      feature = kBoundaryFeature;
      ++facts.boundary_edges;
    } else if (count >= 3) {
      feature = kNonManifoldFeature;
      ++facts.non_manifold_edges;
    } else {
      const std::uint32_t f = truth.edges.faces[truth.edges.face_begin[e]];
      const std::uint32_t g = truth.edges.faces[truth.edges.face_begin[e] + 1];
      const PointId a = truth.edges.ends[e][0], b = truth.edges.ends[e][1];
      const double sign = Traverses(tris[f], a, b) == Traverses(tris[g], a, b) ? -1 : 1;
      const Eigen::Vector3d &nf_ = truth.face_normals[f], &ng = truth.face_normals[g];
      if (!nf_.isZero() && !ng.isZero() && sign * nf_.dot(ng) <= cos_sharp) {
        feature = kSharpFeature;
        ++facts.sharp_edges;
      }
    }
    truth.edge_features[e] = feature;
    truth.vertex_features[truth.edges.ends[e][0]] |= feature;
    truth.vertex_features[truth.edges.ends[e][1]] |= feature;
  }
  for (PointId x = 0; x < nv; ++x) {
    const bool has_faces = truth.vertex_face_begin[x + 1] > truth.vertex_face_begin[x];
    facts.isolated_vertices += !has_faces;
    facts.boundary_vertices += (truth.vertex_features[x] & kBoundaryFeature) != 0;
    facts.sharp_vertices += (truth.vertex_features[x] & kSharpFeature) != 0;
    facts.smooth_vertices += truth.IsSmoothVertex(x);
  }
  MarkSmallHoles(truth, facts);
  std::vector<PointId> order(nv);
  std::iota(order.begin(), order.end(), 0);
  auto less = [&](PointId a, PointId b) {
    return std::lexicographical_compare(v[a].data(), v[a].data() + 3, v[b].data(), v[b].data() + 3);
  };
  std::sort(order.begin(), order.end(), less);
  for (std::size_t i = 1; i < nv; ++i) facts.duplicate_vertices += v[order[i]] == v[order[i - 1]];

  if (nv > 0) {
    Eigen::Vector3d lo = v[0], hi = v[0];
    for (const Eigen::Vector3d& x : v) {
      lo = lo.cwiseMin(x);
      hi = hi.cwiseMax(x);
    }
    truth.centre = (lo + hi) / 2;
    for (const Eigen::Vector3d& x : v) {
      truth.bounding_radius = std::max(truth.bounding_radius, (x - truth.centre).norm());
    }
  }
  return truth;
}

std::vector<std::uint8_t> FrontFaces(const MeshTruth& truth, const Eigen::Vector3d& eye) {
  std::vector<std::uint8_t> front(truth.face_normals.size());
  for (std::size_t f = 0; f < front.size(); ++f) {
    front[f] = truth.face_normals[f].dot(eye - truth.face_centroids[f]) > 0;
  }
  return front;
}

std::vector<Eigen::Vector3d> RandomEyes(const MeshTruth& truth, int count, double distance,
                                        std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss;
  std::vector<Eigen::Vector3d> eyes;
  while (static_cast<int>(eyes.size()) < count) {
    const Eigen::Vector3d d(gauss(rng), gauss(rng), gauss(rng));
    if (!(d.norm() > 1e-9)) continue;
    eyes.push_back(truth.centre + distance * truth.bounding_radius * d.normalized());
  }
  return eyes;
}

struct PointIndex::Impl {
  struct Adaptor {
    const Points* points;
    std::size_t kdtree_get_point_count() const { return points->size(); }
    double kdtree_get_pt(std::size_t i, std::size_t d) const { return (*points)[i][d]; }
    template <class Box>
    bool kdtree_get_bbox(Box&) const {
      return false;
    }
  };
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, Adaptor>,
                                                   Adaptor, 3, PointId>;
  explicit Impl(const Points& p)
      : points(p),
        adaptor{&points},
        tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16)) {
    tree.buildIndex();
  }
  Points points;
  Adaptor adaptor;
  Tree tree;
};

PointIndex::PointIndex(const Points& points) : impl_(std::make_unique<Impl>(points)) {}
PointIndex::~PointIndex() = default;

PointId PointIndex::Nearest(const Eigen::Vector3d& q) const {
  PointId id = 0;
  double d2 = 0;
  impl_->tree.knnSearch(q.data(), 1, &id, &d2);
  return id;
}

void PointIndex::Nearest(const Eigen::Vector3d& q, std::size_t k, std::vector<PointId>* out) const {
  out->resize(std::min(k, impl_->points.size()));
  std::vector<double> d2(out->size());
  out->resize(impl_->tree.knnSearch(q.data(), out->size(), out->data(), d2.data()));
}

void PointIndex::Within(const Eigen::Vector3d& q, double radius, std::vector<PointId>* out) const {
  std::vector<std::pair<PointId, double>> found;
  nanoflann::SearchParams params;
  params.sorted = false;
  impl_->tree.radiusSearch(q.data(), radius * radius, found, params);
  out->clear();
  for (const auto& f : found) out->push_back(f.first);
}

SurfaceSamples BlueNoiseSamples(const MeshTruth& truth, std::size_t target, std::uint64_t seed,
                                double oversampling) {
  const Points& v = truth.mesh.vertices;
  const std::vector<Triangle>& tris = truth.mesh.triangles;
  std::vector<double> cumulative(tris.size());
  double area = 0;
  for (std::size_t f = 0; f < tris.size(); ++f) {
    area += AreaVector(v, tris[f]).norm() / 2;
    cumulative[f] = area;
  }
  SurfaceSamples candidates;
  if (!(area > 0) || target == 0) return candidates;
  const std::size_t m = std::max(
      target, static_cast<std::size_t>(std::ceil(oversampling * static_cast<double>(target))));
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> uniform(0.0, 1.0);
  for (std::size_t i = 0; i < m; ++i) {
    const double at = uniform(rng) * area;
    const std::size_t f = std::min<std::size_t>(
        std::upper_bound(cumulative.begin(), cumulative.end(), at) - cumulative.begin(),
        tris.size() - 1);
    const double s = std::sqrt(uniform(rng)), u = uniform(rng);
    const Triangle& t = tris[f];
    candidates.points.push_back((1 - s) * v[t[0]] + s * (1 - u) * v[t[1]] + s * u * v[t[2]]);
    candidates.faces.push_back(static_cast<std::uint32_t>(f));
  }
  // In face order: as coherent in space as the mesh's faces, which makes the queries below fast.
  std::vector<std::uint32_t> by_face(m);
  std::iota(by_face.begin(), by_face.end(), 0);
  std::stable_sort(by_face.begin(), by_face.end(), [&](std::uint32_t a, std::uint32_t b) {
    return candidates.faces[a] < candidates.faces[b];
  });
  SurfaceSamples sorted;
  for (std::uint32_t i : by_face) {
    sorted.points.push_back(candidates.points[i]);
    sorted.faces.push_back(candidates.faces[i]);
  }
  candidates = std::move(sorted);
  if (m == target) return candidates;

  // Weighted sample elimination: each candidate's weight sums (1 − d̂/2r_max)^8 over the others
  // within 2r_max, d̂ = max(d, r_min); the heaviest is removed until `target` remain.
  const double r_max = std::sqrt(area / (2 * std::sqrt(3.0) * static_cast<double>(target)));
  const double ratio = static_cast<double>(target) / static_cast<double>(m);
  const double r_min = r_max * (1 - std::pow(ratio, 1.5)) * 0.65;
  const PointIndex index(candidates.points);
  std::vector<std::uint32_t> begin(m + 1, 0);
  std::vector<std::pair<std::uint32_t, double>> neighbours;
  std::vector<double> weight(m, 0);
  std::vector<PointId> found;
  for (std::size_t i = 0; i < m; ++i) {
    index.Within(candidates.points[i], 2 * r_max, &found);
    std::sort(found.begin(), found.end());
    for (PointId j : found) {
      if (j == i) continue;
      const double d = std::max(r_min, (candidates.points[i] - candidates.points[j]).norm());
      const double x = std::max(0.0, 1 - d / (2 * r_max)), x2 = x * x, x4 = x2 * x2;
      const double w = x4 * x4;
      neighbours.emplace_back(j, w);
      weight[i] += w;
    }
    begin[i + 1] = static_cast<std::uint32_t>(neighbours.size());
  }
  WeightHeap heap(std::move(weight));
  for (std::size_t alive = m; alive > target; --alive) {
    const std::uint32_t i = heap.PopMax();
    for (std::uint32_t k = begin[i]; k < begin[i + 1]; ++k) {
      if (heap.Contains(neighbours[k].first))
        heap.Decrease(neighbours[k].first, neighbours[k].second);
    }
  }
  SurfaceSamples samples;
  for (std::uint32_t i = 0; i < m; ++i) {
    if (!heap.Contains(i)) continue;
    samples.points.push_back(candidates.points[i]);
    samples.faces.push_back(candidates.faces[i]);
  }
  return samples;
}

CloudTruth VerticesCloud(const MeshTruth& truth) {
  CloudTruth c;
  c.kind = CloudKind::kVertices;
  c.points = truth.mesh.vertices;
  const std::size_t n = c.points.size();
  c.boundary.resize(n);
  c.crease.resize(n);
  c.smooth.resize(n);
  for (PointId x = 0; x < n; ++x) {
    c.boundary[x] = (truth.vertex_features[x] & kBoundaryFeature) != 0;
    c.crease[x] = (truth.vertex_features[x] & kSharpFeature) != 0;
    c.smooth[x] = truth.IsSmoothVertex(x);
  }
  c.normals = truth.vertex_normals;
  std::vector<std::pair<PointId, PointId>> pairs;
  double length = 0;
  for (const auto& [a, b] : truth.edges.ends) {
    pairs.emplace_back(a, b);
    pairs.emplace_back(b, a);
  }
  c.one_ring = GraphFromPairs(n, std::move(pairs));
  if (n > 1) {
    const PointIndex index(c.points);
    std::vector<PointId> near;
    for (const Eigen::Vector3d& x : c.points) {
      index.Nearest(x, 2, &near);
      length += (c.points[near.back()] - x).norm();
    }
    c.spacing = length / static_cast<double>(n);
  }
  return c;
}

std::size_t ResampledSize(const MeshTruth& truth) {
  return std::max<std::size_t>(truth.mesh.vertices.size(), 5000);
}

CloudTruth ResampledCloud(const MeshTruth& truth, std::size_t points, std::uint64_t seed) {
  CloudTruth c;
  c.kind = CloudKind::kResampled;
  SurfaceSamples samples = BlueNoiseSamples(truth, points, seed);
  c.points = std::move(samples.points);
  c.sample_faces = std::move(samples.faces);
  const std::size_t n = c.points.size();
  c.boundary.assign(n, 0);
  c.crease.assign(n, 0);
  c.smooth.assign(n, 1);
  c.normals.resize(n);
  for (std::size_t i = 0; i < n; ++i) c.normals[i] = truth.face_normals[c.sample_faces[i]];
  if (n == 0) {
    c.one_ring.begin.assign(1, 0);
    return c;
  }
  auto index = std::make_shared<const PointIndex>(c.points);
  c.index = index;
  constexpr std::size_t kGraphK = 8;
  std::vector<std::pair<PointId, PointId>> pairs;
  std::vector<PointId> near;
  double length = 0;
  for (PointId i = 0; i < n; ++i) {
    index->Nearest(c.points[i], kGraphK + 1, &near);
    std::size_t kept = 0;
    for (PointId j : near) {
      if (j == i || kept == kGraphK) continue;
      if (kept == 0) length += (c.points[j] - c.points[i]).norm();
      ++kept;
      pairs.emplace_back(i, j);
      pairs.emplace_back(j, i);
    }
  }
  c.spacing = length / static_cast<double>(n);
  c.one_ring = GraphFromPairs(n, std::move(pairs));
  const Points& v = truth.mesh.vertices;
  const double r = c.spacing;
  std::vector<PointId> found;
  for (std::size_t e = 0; e < truth.edges.size(); ++e) {
    const std::uint8_t feature = truth.edge_features[e];
    if (feature == 0) continue;
    const Eigen::Vector3d &a = v[truth.edges.ends[e][0]], &b = v[truth.edges.ends[e][1]];
    std::vector<std::uint8_t>* marks = feature & kBoundaryFeature ? &c.boundary
                                       : feature & kSharpFeature  ? &c.crease
                                                                  : nullptr;
    if (marks != nullptr) {
      ForEachPointAlong(a, b, r / 4,
                        [&](const Eigen::Vector3d& x) { (*marks)[index->Nearest(x)] = 1; });
    }
    index->Within((a + b) / 2, (b - a).norm() / 2 + 2 * r + 1e-12 * (1 + r), &found);
    for (PointId s : found) {
      if (SegmentDistance(c.points[s], a, b) <= 2 * r) c.smooth[s] = 0;
    }
  }
  return c;
}

std::vector<std::uint8_t> TrueSilhouette(const MeshTruth& truth, const CloudTruth& cloud,
                                         const Eigen::Vector3d& eye) {
  const std::vector<std::uint8_t> front = FrontFaces(truth, eye);
  std::vector<std::uint8_t> out(cloud.points.size(), 0);
  auto mixed = [&](const std::vector<std::uint32_t>& faces, std::uint32_t begin,
                   std::uint32_t end) {
    bool any_front = false, any_back = false;
    for (std::uint32_t i = begin; i < end; ++i) (front[faces[i]] ? any_front : any_back) = true;
    return any_front && any_back;
  };
  if (cloud.kind == CloudKind::kVertices) {
    for (PointId x = 0; x < out.size(); ++x) {
      out[x] =
          mixed(truth.vertex_faces, truth.vertex_face_begin[x], truth.vertex_face_begin[x + 1]);
    }
    return out;
  }
  if (!cloud.index) return out;
  const Points& v = truth.mesh.vertices;
  for (std::size_t e = 0; e < truth.edges.size(); ++e) {
    if (!mixed(truth.edges.faces, truth.edges.face_begin[e], truth.edges.face_begin[e + 1])) {
      continue;
    }
    ForEachPointAlong(v[truth.edges.ends[e][0]], v[truth.edges.ends[e][1]], cloud.spacing / 4,
                      [&](const Eigen::Vector3d& x) { out[cloud.index->Nearest(x)] = 1; });
  }
  return out;
}

}  // namespace ptsil::quality
