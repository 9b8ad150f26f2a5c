#pragma once

// Ground truth from triangle meshes, for the real-data quality harness (issue 10): an OFF reader
// with faces, consistent face orientation, boundary / sharp / smooth vertices, the contour
// generator for an eye, and the two clouds measured on every mesh: A (the vertices) and B (a
// blue-noise resampling of the surface) with their per-point truth.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <istream>
#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"

namespace ptsil::quality {

using Triangle = std::array<PointId, 3>;

/// A triangle mesh as read from a file.
struct TriMesh {
  Points vertices;
  std::vector<Triangle> triangles;  // polygons fan-triangulated, degenerate ones skipped
  std::size_t polygons = 0;         // faces in the file
  std::size_t skipped_faces = 0;    // polygons with fewer than 3 distinct vertices, and fan
                                    // triangles with a repeated vertex
};

/// Reads an ASCII OFF file with its faces ([C][N]OFF headers, counts on the keyword line or the
/// next, '#' comments, colours after coordinates or indices ignored). A polygon with more than 3
/// vertices is fan-triangulated from its first vertex. Throws Error(kNotFound) when the file
/// cannot be opened and Error(kInvalidArgument) for anything malformed (bad header or counts,
/// a missing or non-numeric field, a non-finite coordinate, an index out of range, a truncated
/// file, data after the last face); the message is "<file>:<line>: <what>".
TriMesh ReadOffMesh(const std::string& path);
/// Same, from a stream; `name` is used in error messages.
TriMesh ReadOffMesh(std::istream& in, const std::string& name);

/// The undirected edges of a triangle mesh, each with the faces using it.
struct MeshEdges {
  std::vector<std::array<PointId, 2>> ends;  // per edge: its vertices, ends[e][0] < ends[e][1]
  std::vector<std::uint32_t> face_begin;     // per edge e: faces[face_begin[e] .. face_begin[e+1])
  std::vector<std::uint32_t> faces;          // face ids, increasing within an edge

  std::size_t size() const { return ends.size(); }
  std::size_t FaceCount(std::size_t e) const { return face_begin[e + 1] - face_begin[e]; }
};

/// The edges of `triangles`, sorted by (ends[0], ends[1]).
MeshEdges BuildEdges(const std::vector<Triangle>& triangles);

/// What OrientFaces did.
struct OrientReport {
  std::size_t components = 0;  // connected components of faces through manifold edges
  std::size_t flipped = 0;     // faces whose orientation was reversed
  std::size_t conflicts = 0;   // manifold edges still used twice in the same direction
                               // afterwards (a non-orientable component)
};

/// Orients the faces consistently within every connected component (faces joined by manifold
/// edges, edges with exactly two faces): a breadth-first search from each component's
/// lowest-numbered face, whose orientation is kept, reverses a face when it uses a shared edge in
/// the same direction as the face it is reached from. Which of the two orientations a component
/// gets is arbitrary (the truth below does not depend on it).
OrientReport OrientFaces(const MeshEdges& edges, std::vector<Triangle>* triangles);

/// Kinds of mesh edges and of vertices (bits).
enum MeshFeature : std::uint8_t {
  kBoundaryFeature = 1,     // edge used by exactly one face; vertex on such an edge
  kSharpFeature = 2,        // 2-face edge whose face normals differ by ≥ the sharp angle; vertex
  kNonManifoldFeature = 4,  // edge used by 3 or more faces; vertex on such an edge
};

/// Facts about a mesh, reported by the harness.
struct MeshFacts {
  std::size_t vertices = 0, polygons = 0, triangles = 0, skipped_faces = 0;
  std::size_t edges = 0, boundary_edges = 0, sharp_edges = 0, non_manifold_edges = 0;
  std::size_t components = 0, flipped_faces = 0, orientation_conflicts = 0;
  std::size_t zero_area_faces = 0;     // faces whose normal is undefined (counted back-facing)
  std::size_t duplicate_vertices = 0;  // vertices at the position of a lower-numbered one
  std::size_t isolated_vertices = 0;   // vertices without faces
  std::size_t boundary_vertices = 0, sharp_vertices = 0, smooth_vertices = 0;
  std::size_t boundary_loops = 0;       // connected components of the boundary edges
  std::size_t small_hole_vertices = 0;  // boundary vertices on loops at most kSmallHoleEdges mean
                                        // edge lengths across (a missing face or two)
};

/// A boundary loop at most this many mean edge lengths across (its largest vertex distance) is a
/// small hole: a missing face or two, which vertices alone show as one more face.
constexpr double kSmallHoleEdges = 3;

/// A mesh with consistently oriented faces and its edge and vertex classification.
struct MeshTruth {
  TriMesh mesh;  // faces oriented by OrientFaces
  MeshEdges edges;
  std::vector<std::uint8_t> edge_features;    // per edge: MeshFeature bits
  std::vector<std::uint8_t> vertex_features;  // per vertex: the bits of its edges
  std::vector<std::uint8_t> small_hole;       // per vertex: on a small hole's loop (above)
  std::vector<Eigen::Vector3d> face_normals;  // unit (consistent orientation); zero if zero area
  std::vector<Eigen::Vector3d> face_centroids;
  std::vector<Eigen::Vector3d> vertex_normals;   // unit area-weighted mean of the incident face
                                                 // normals; zero without faces
  std::vector<std::uint32_t> vertex_face_begin;  // per vertex v: its faces are
  std::vector<std::uint32_t> vertex_faces;       // vertex_faces[vertex_face_begin[v] .. [v+1])
  double bounding_radius = 0;  // largest distance of a vertex from the bounding-box centre
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  // the bounding-box centre
  MeshFacts facts;

  /// Smooth vertex: has faces and no MeshFeature bit.
  bool IsSmoothVertex(PointId v) const {
    return vertex_features[v] == 0 && vertex_face_begin[v + 1] > vertex_face_begin[v];
  }
};

/// Orients `mesh` and classifies its edges and vertices: an edge is sharp when its two faces'
/// normals (made consistent locally if the orientation left a conflict there) differ by at least
/// `sharp_angle_deg`.
MeshTruth AnalyzeMesh(TriMesh mesh, double sharp_angle_deg = 40);

/// Per face: whether it is front-facing for eye e, n_f·(e − centroid_f) > 0.
std::vector<std::uint8_t> FrontFaces(const MeshTruth& truth, const Eigen::Vector3d& eye);

/// `count` eyes uniformly at random (seeded) on the sphere of radius `distance` × the bounding
/// radius about the bounding-box centre.
std::vector<Eigen::Vector3d> RandomEyes(const MeshTruth& truth, int count = 16, double distance = 3,
                                        std::uint64_t seed = 1);

/// Samples on the surface of a mesh, each remembering its face.
struct SurfaceSamples {
  Points points;
  std::vector<std::uint32_t> faces;
};

/// Blue-noise samples: `oversampling` × target area-weighted uniform random samples (seeded),
/// reduced to `target` by weighted sample elimination (Yuksel 2015: weights (1 − d / 2r_max)^8
/// over neighbours closer than 2r_max, r_max = sqrt(A / (2√3 target)), with weight limiting).
/// Zero-area faces get no samples. Empty when the mesh has no area.
SurfaceSamples BlueNoiseSamples(const MeshTruth& truth, std::size_t target, std::uint64_t seed = 1,
                                double oversampling = 6);

/// Nearest-point queries on a fixed point set (a k-d tree; the points are copied).
class PointIndex {
 public:
  explicit PointIndex(const Points& points);
  ~PointIndex();
  PointIndex(const PointIndex&) = delete;
  PointIndex& operator=(const PointIndex&) = delete;

  /// The nearest point's id (the smallest id among equally near ones is not guaranteed).
  PointId Nearest(const Eigen::Vector3d& q) const;
  /// Ids of the points closer than `radius` to q, in no particular order.
  void Within(const Eigen::Vector3d& q, double radius, std::vector<PointId>* out) const;
  /// Ids of the (up to) k points nearest to q, nearest first.
  void Nearest(const Eigen::Vector3d& q, std::size_t k, std::vector<PointId>* out) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// An undirected graph on point ids, in CSR form, each list sorted and without the point itself.
struct PointGraph {
  std::vector<std::uint32_t> begin;  // size n + 1
  std::vector<PointId> adjacent;

  std::size_t size() const { return begin.empty() ? 0 : begin.size() - 1; }
};

/// The two clouds measured on a mesh.
enum class CloudKind {
  kVertices,   // cloud A: the mesh vertices in file order
  kResampled,  // cloud B: blue-noise samples of the surface
};

/// A point cloud made from a mesh, with its view-independent truth.
struct CloudTruth {
  CloudKind kind = CloudKind::kVertices;
  Points points;
  std::vector<std::uint32_t> sample_faces;  // cloud B: each sample's face
  std::vector<std::uint8_t> boundary;       // 1: a true boundary point
  std::vector<std::uint8_t> crease;         // 1: a true sharp point
  std::vector<std::uint8_t> smooth;         // 1: where the normal truth is defined
  std::vector<Eigen::Vector3d> normals;     // unit truth normal (meaningful where smooth)
  PointGraph one_ring;  // tolerance neighbourhoods: the mesh 1-ring (A), the symmetrised 8-NN
                        // graph (B)
  double spacing = 0;   // r: mean nearest-neighbour distance
  std::shared_ptr<const PointIndex> index;  // cloud B: nearest-sample queries
};

/// Cloud A: point id = vertex index; boundary and sharp vertices, smooth vertices with the
/// area-weighted vertex normal, the mesh 1-ring.
CloudTruth VerticesCloud(const MeshTruth& truth);

/// The size of cloud B for a mesh: max(V, 5000).
std::size_t ResampledSize(const MeshTruth& truth);

/// Cloud B: BlueNoiseSamples of `points` samples (ResampledSize in the harness). A sample is a
/// boundary (crease) point when it is the nearest sample to some point placed along a boundary
/// (sharp) edge at spacing ≤ r/4; smooth when farther than 2r from every boundary, sharp and
/// non-manifold edge; its normal is its face's.
CloudTruth ResampledCloud(const MeshTruth& truth, std::size_t points, std::uint64_t seed = 1);

/// Calls f(point) for points spaced at most `step` apart along segment ab, both ends included.
template <typename F>
void ForEachPointAlong(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double step, F&& f) {
  const double length = (b - a).norm();
  const std::size_t pieces =
      step > 0 ? std::max<std::size_t>(1, static_cast<std::size_t>(std::ceil(length / step))) : 1;
  for (std::size_t i = 0; i <= pieces; ++i) {
    f(a + (b - a) * (static_cast<double>(i) / static_cast<double>(pieces)));
  }
}

/// The points of `cloud` on the silhouette (contour generator) for eye e, as 0/1 flags. Cloud A:
/// vertices whose incident faces include a front- and a back-facing one. Cloud B: the samples
/// nearest to points placed at spacing ≤ r/4 along the contour edges (edges whose faces include a
/// front- and a back-facing one).
std::vector<std::uint8_t> TrueSilhouette(const MeshTruth& truth, const CloudTruth& cloud,
                                         const Eigen::Vector3d& eye);

}  // namespace ptsil::quality
