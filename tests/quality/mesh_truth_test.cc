// Self-tests of the real-mesh harness (mesh_truth.h, mesh_quality.h) on meshes made here, whose
// truth is known independently: closed and open meshes, a cube's edges, a sphere's analytic
// silhouette, the SGS of a mesh's own one-rings, orientation repair, the OFF reader's errors, and
// the metrics.

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <random>
#include <set>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "../core/mesh_test_util.h"
#include "mesh_quality.h"
#include "mesh_truth.h"
#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"

namespace ptsil::quality {
namespace {

// Unit icosphere: the icosahedron subdivided `levels` times, outward-oriented.
TriMesh Icosphere(int levels) {
  const double g = (1 + std::sqrt(5.0)) / 2;
  TriMesh m;
  for (const auto& p : {Eigen::Vector3d(-1, g, 0),
                        {1, g, 0},
                        {-1, -g, 0},
                        {1, -g, 0},
                        {0, -1, g},
                        {0, 1, g},
                        {0, -1, -g},
                        {0, 1, -g},
                        {g, 0, -1},
                        {g, 0, 1},
                        {-g, 0, -1},
                        {-g, 0, 1}}) {
    m.vertices.push_back(p.normalized());
  }
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                 {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                 {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                 {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  for (int l = 0; l < levels; ++l) {
    std::map<std::pair<PointId, PointId>, PointId> mid;
    auto middle = [&](PointId a, PointId b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      m.vertices.push_back((m.vertices[a] + m.vertices[b]).normalized());
      return mid[key] = static_cast<PointId>(m.vertices.size() - 1);
    };
    std::vector<Triangle> next;
    for (const Triangle& t : m.triangles) {
      const PointId a = middle(t[0], t[1]), b = middle(t[1], t[2]), c = middle(t[2], t[0]);
      next.insert(next.end(), {{t[0], a, c}, {t[1], b, a}, {t[2], c, b}, {a, b, c}});
    }
    m.triangles = std::move(next);
  }
  return m;
}

// Surface of the cube [−m, m]³ (integer coordinates), an m × m grid of squares per face.
TriMesh CubeMesh(int m) {
  TriMesh mesh;
  std::map<std::array<int, 3>, PointId> ids;
  auto id = [&](std::array<int, 3> x) {
    auto [it, inserted] = ids.emplace(x, static_cast<PointId>(mesh.vertices.size()));
    if (inserted) mesh.vertices.emplace_back(x[0], x[1], x[2]);
    return it->second;
  };
  for (int axis = 0; axis < 3; ++axis) {
    for (int sign : {-1, 1}) {
      const int u = (axis + 1) % 3, v = (axis + 2) % 3;
      for (int i = 0; i < m; ++i) {
        for (int j = 0; j < m; ++j) {
          auto corner = [&](int di, int dj) {
            std::array<int, 3> x{};
            x[axis] = sign * m;
            x[u] = -m + 2 * (i + di);
            x[v] = -m + 2 * (j + dj);
            return id(x);
          };
          const PointId a = corner(0, 0), b = corner(1, 0), c = corner(1, 1), d = corner(0, 1);
          if (sign > 0) {
            mesh.triangles.insert(mesh.triangles.end(), {{a, b, c}, {a, c, d}});
          } else {
            mesh.triangles.insert(mesh.triangles.end(), {{a, c, b}, {a, d, c}});
          }
        }
      }
    }
  }
  return mesh;
}

TriMesh TorusTriMesh(int nu, int nv, bool half) {
  TriMesh m;
  testing::TorusMesh(nu, nv, half, &m.vertices, &m.triangles);
  return m;
}

TriMesh ParseOff(const std::string& text) {
  std::istringstream in(text);
  return ReadOffMesh(in, "test.off");
}

std::string OffError(const std::string& text) {
  try {
    ParseOff(text);
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    return e.what();
  }
  ADD_FAILURE() << "no error for:\n" << text;
  return "";
}

// Every 2-face edge is used in opposite directions by its faces.
bool ConsistentlyOriented(const MeshTruth& t) {
  for (std::size_t e = 0; e < t.edges.size(); ++e) {
    if (t.edges.FaceCount(e) != 2) continue;
    const PointId a = t.edges.ends[e][0], b = t.edges.ends[e][1];
    int forward = 0;
    for (std::uint32_t i = t.edges.face_begin[e]; i < t.edges.face_begin[e + 1]; ++i) {
      const Triangle& f = t.mesh.triangles[t.edges.faces[i]];
      for (int k = 0; k < 3; ++k) forward += f[k] == a && f[(k + 1) % 3] == b;
    }
    if (forward != 1) return false;
  }
  return true;
}

std::size_t Count(const std::vector<std::uint8_t>& flags) {
  return static_cast<std::size_t>(std::count(flags.begin(), flags.end(), std::uint8_t{1}));
}

TEST(OffReader, ReadsFacesFanTriangulatesAndSkipsDegenerateOnes) {
  const TriMesh m = ParseOff(
      "COFF # a comment\n"
      "5 3 0\n"
      "0 0 0 255 0 0 255\n"
      "1 0 0 255 0 0 255\n"
      "\n"
      "1 1 0 255 0 0 255\n"
      "0 1 0 255 0 0 255\n"
      "2 2 2 255 0 0 255\n"
      "4 0 1 2 3 10 20 30\n"
      "3 0 0 1\n"
      "3 1 4 2\r\n");
  ASSERT_EQ(m.vertices.size(), 5u);
  EXPECT_EQ(m.vertices[4], Eigen::Vector3d(2, 2, 2));
  EXPECT_EQ(m.polygons, 3u);
  EXPECT_EQ(m.skipped_faces, 1u);
  ASSERT_EQ(m.triangles.size(), 3u);
  EXPECT_EQ(m.triangles[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(m.triangles[1], (Triangle{0, 2, 3}));
  EXPECT_EQ(m.triangles[2], (Triangle{1, 4, 2}));
  EXPECT_EQ(ParseOff("OFF 3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").triangles.size(), 1u);
}

TEST(OffReader, RejectsMalformedFilesNamingTheLine) {
  EXPECT_NE(OffError("PLY\n").find("test.off:1: expected an OFF header"), std::string::npos);
  EXPECT_NE(
      OffError("OFF\n3 1 0\n0 0 0\n1 0 x\n0 1 0\n3 0 1 2\n").find("test.off:4: expected the z"),
      std::string::npos);
  EXPECT_NE(
      OffError("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n").find("test.off:6: vertex index 3"),
      std::string::npos);
  EXPECT_NE(
      OffError("OFF\n3 2 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").find("test.off:6: unexpected end"),
      std::string::npos);
  EXPECT_NE(OffError("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n")
                .find("test.off:6: expected vertex "
                      "index 2"),
            std::string::npos);
  EXPECT_NE(OffError("OFF\n-3 1 0\n").find("test.off:2: expected the vertex count"),
            std::string::npos);
  EXPECT_NE(OffError("OFF\n1 0 0\n0 0 nan\n").find("test.off:3: the z"), std::string::npos);
  EXPECT_NE(OffError("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n7\n")
                .find("test.off:7: unexpected "
                      "data"),
            std::string::npos);
  EXPECT_THROW(ReadOffMesh("/nonexistent/mesh.off"), Error);
}

TEST(MeshTruth, OrientationRepairMakesFlippedFacesConsistent) {
  TriMesh m = TorusTriMesh(24, 12, false);
  std::mt19937 rng(3);
  std::size_t flipped = 0;
  for (std::size_t f = 1; f < m.triangles.size(); ++f) {
    if (rng() % 3 == 0) {
      std::swap(m.triangles[f][1], m.triangles[f][2]);
      ++flipped;
    }
  }
  const MeshTruth t = AnalyzeMesh(m);
  EXPECT_TRUE(ConsistentlyOriented(t));
  EXPECT_EQ(t.facts.flipped_faces, flipped);  // face 0 keeps its orientation
  EXPECT_EQ(t.facts.components, 1u);
  EXPECT_EQ(t.facts.orientation_conflicts, 0u);
  EXPECT_EQ(t.facts.boundary_edges, 0u);
  EXPECT_NO_THROW(UmbrellasFromMesh(t.mesh.vertices, t.mesh.triangles));
}

TEST(MeshTruth, ComponentsAndNonManifoldEdgesAreCountedWithoutFailing) {
  // Three triangles on edge 0–1 (a non-manifold fin) plus a separate triangle.
  TriMesh m = ParseOff(
      "OFF\n7 4 0\n0 0 0\n1 0 0\n0 1 0\n0 -1 0\n0 0 1\n5 5 5\n6 5 5\n"
      "3 0 1 2\n3 1 0 3\n3 0 1 4\n3 4 5 6\n");
  const MeshTruth t = AnalyzeMesh(m);
  EXPECT_EQ(t.facts.non_manifold_edges, 1u);
  EXPECT_EQ(t.facts.components, 4u);  // no manifold edge joins any two faces
  EXPECT_FALSE(t.IsSmoothVertex(0));
  EXPECT_FALSE(t.IsSmoothVertex(1));
  EXPECT_TRUE(t.vertex_features[0] & kNonManifoldFeature);
  const CloudTruth b = ResampledCloud(t, 500);
  EXPECT_EQ(b.points.size(), 500u);
  EXPECT_EQ(AnalyzeMesh(TriMesh{}).facts.vertices, 0u);
}

TEST(MeshTruth, ClosedMeshHasNoBoundaryAndOpenTorusHasItsTwoRims) {
  const MeshTruth sphere = AnalyzeMesh(Icosphere(3));
  EXPECT_EQ(sphere.facts.boundary_vertices, 0u);
  EXPECT_EQ(sphere.facts.sharp_vertices, 0u);
  EXPECT_EQ(sphere.facts.smooth_vertices, sphere.mesh.vertices.size());
  EXPECT_EQ(Count(VerticesCloud(sphere).boundary), 0u);
  const CloudTruth b = ResampledCloud(sphere, 3000);
  EXPECT_EQ(Count(b.boundary), 0u);
  EXPECT_EQ(Count(b.crease), 0u);
  EXPECT_EQ(Count(b.smooth), b.points.size());

  const int nu = 40, nv = 16;
  const MeshTruth half = AnalyzeMesh(TorusTriMesh(nu, nv, true));
  const CloudTruth a = VerticesCloud(half);
  std::size_t rim = 0;
  for (PointId x = 0; x < a.points.size(); ++x) {
    const int j = static_cast<int>(x) % nv;
    EXPECT_EQ(a.boundary[x] != 0, j == 0 || j == nv / 2) << x;
    rim += a.boundary[x];
  }
  EXPECT_EQ(rim, 2u * nu);
}

// A missing face is a small hole (its loop is one edge length across); the open torus's two rims
// of 40 vertices are not.
TEST(MeshTruth, BoundaryLoopsAndSmallHolesAreCounted) {
  TriMesh sphere = Icosphere(3);
  const Triangle removed = sphere.triangles.back();
  sphere.triangles.pop_back();
  const MeshTruth holed = AnalyzeMesh(sphere);
  EXPECT_EQ(holed.facts.boundary_vertices, 3u);
  EXPECT_EQ(holed.facts.boundary_loops, 1u);
  EXPECT_EQ(holed.facts.small_hole_vertices, 3u);
  for (PointId x = 0; x < holed.mesh.vertices.size(); ++x) {
    const bool on_hole = x == removed[0] || x == removed[1] || x == removed[2];
    EXPECT_EQ(holed.small_hole[x] != 0, on_hole) << x;
  }
  const MeshTruth closed = AnalyzeMesh(Icosphere(3));
  EXPECT_EQ(closed.facts.boundary_loops, 0u);
  EXPECT_EQ(closed.facts.small_hole_vertices, 0u);
  const MeshTruth half = AnalyzeMesh(TorusTriMesh(40, 16, true));
  EXPECT_EQ(half.facts.boundary_loops, 2u);
  EXPECT_EQ(half.facts.small_hole_vertices, 0u);
}

TEST(MeshTruth, CubeSharpPointsAreExactlyOnItsEdges) {
  const int m = 8;
  const MeshTruth cube = AnalyzeMesh(CubeMesh(m));
  EXPECT_EQ(cube.facts.boundary_edges, 0u);
  const CloudTruth a = VerticesCloud(cube);
  for (PointId x = 0; x < a.points.size(); ++x) {
    const Eigen::Vector3d& p = a.points[x];
    const int on_faces = (std::abs(p.x()) == m) + (std::abs(p.y()) == m) + (std::abs(p.z()) == m);
    EXPECT_EQ(a.crease[x] != 0, on_faces >= 2) << p.transpose();
    EXPECT_EQ(a.smooth[x] != 0, on_faces == 1) << p.transpose();
  }
  EXPECT_EQ(Count(a.crease), 12u * (m - 1) + 8);

  // Cloud B: crease samples lie near an edge, every edge is covered, smooth samples are far.
  const CloudTruth b = ResampledCloud(cube, 6000);
  auto edge_distance = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d d = (p.cwiseAbs().array() - m).abs().matrix();  // to each face plane
    std::array<double, 3> s = {d.x(), d.y(), d.z()};
    std::sort(s.begin(), s.end());
    return std::hypot(s[0], s[1]);  // to the nearest edge line (the point is on the surface)
  };
  const double r = b.spacing;
  for (std::size_t i = 0; i < b.points.size(); ++i) {
    const double to_edge = edge_distance(b.points[i]);
    if (b.crease[i]) {
      EXPECT_LT(to_edge, 1.5 * r);
    }
    EXPECT_EQ(b.smooth[i] != 0, to_edge > 2 * r) << b.points[i].transpose();
    EXPECT_NEAR(b.normals[i].cwiseAbs().maxCoeff(), 1.0, 1e-12);
  }
  Points creases;
  for (std::size_t i = 0; i < b.points.size(); ++i) {
    if (b.crease[i]) creases.push_back(b.points[i]);
  }
  ASSERT_FALSE(creases.empty());
  const PointIndex crease_index(creases);
  for (double s = -m; s <= m; s += 0.1) {
    for (const Eigen::Vector3d& q : {Eigen::Vector3d(s, m, m), {m, s, -m}, {-m, -m, s}}) {
      EXPECT_LT((creases[crease_index.Nearest(q)] - q).norm(), 1.5 * r) << q.transpose();
    }
  }
}

TEST(MeshTruth, SphereSilhouetteIsTheAnalyticCircle) {
  const MeshTruth sphere = AnalyzeMesh(Icosphere(4));
  double h = 0;
  for (const auto& [a, b] : sphere.edges.ends) {
    h = std::max(h, (sphere.mesh.vertices[a] - sphere.mesh.vertices[b]).norm());
  }
  const CloudTruth a = VerticesCloud(sphere), b = ResampledCloud(sphere, 8000);
  for (const Eigen::Vector3d& dir :
       {Eigen::Vector3d(0, 0, 1), Eigen::Vector3d(1 / 3.0, 2 / 3.0, -2 / 3.0)}) {
    for (double d : {1.5, 3.0, 10.0}) {
      const Eigen::Vector3d eye = d * dir;
      // Unit sphere seen from `eye`: the contour is the circle x·dir = 1/d, radius sqrt(1−1/d²).
      const Eigen::Vector3d u = dir.unitOrthogonal(), w = dir.cross(u);
      Points circle;
      for (int k = 0; k < 360; ++k) {
        const double t = 2 * kPi * k / 360;
        circle.push_back(dir / d +
                         std::sqrt(1 - 1 / (d * d)) * (std::cos(t) * u + std::sin(t) * w));
      }
      auto to_circle = [&](const Eigen::Vector3d& p) {
        const double along = p.dot(dir) - 1 / d;
        const double across = (p - p.dot(dir) * dir).norm() - std::sqrt(1 - 1 / (d * d));
        return std::hypot(along, across);
      };
      for (const CloudTruth* c : {&a, &b}) {
        const std::vector<std::uint8_t> s = TrueSilhouette(sphere, *c, eye);
        const double tolerance = c == &a ? h : h + c->spacing;
        Points marked;
        for (std::size_t i = 0; i < s.size(); ++i) {
          if (!s[i]) continue;
          marked.push_back(c->points[i]);
          EXPECT_LT(to_circle(c->points[i]), tolerance) << "cloud " << (c == &a ? "A" : "B");
        }
        ASSERT_FALSE(marked.empty());
        const PointIndex index(marked);
        for (const Eigen::Vector3d& q : circle) {
          EXPECT_LT((marked[index.Nearest(q)] - q).norm(), tolerance);
        }
      }
    }
  }
}

TEST(MeshQuality, SgsOfTheMeshOwnOneRingsMatchesTheContourGeneratorExactly) {
  for (bool half : {false, true}) {
    TriMesh m = TorusTriMesh(48, 20, half);
    for (std::size_t f = 0; f < m.triangles.size(); f += 7) {
      std::swap(m.triangles[f][0], m.triangles[f][1]);
    }
    const MeshTruth t = AnalyzeMesh(m);
    const CloudTruth a = VerticesCloud(t);
    const Umbrellas own = UmbrellasFromMesh(t.mesh.vertices, t.mesh.triangles);
    std::vector<Eigen::Vector3d> eyes = RandomEyes(t, 12, 3.0, 7);
    for (const Eigen::Vector3d& e : RandomEyes(t, 12, 1.2, 8)) eyes.push_back(e);
    std::vector<std::vector<std::uint8_t>> truth;
    for (const Eigen::Vector3d& e : eyes) truth.push_back(TrueSilhouette(t, a, e));
    const SetCounts c = ScoreSgs(a, own, truth, eyes);
    EXPECT_GT(c.truth, 100u);
    EXPECT_EQ(c.hits, c.truth) << "half " << half;
    EXPECT_EQ(c.hits, c.predicted) << "half " << half;
    EXPECT_DOUBLE_EQ(ExactPrf(c).f1, 1.0);
    EXPECT_DOUBLE_EQ(TolerantPrf(c).f1, 1.0);
  }
}

TEST(MeshQuality, SteadySilhouettesAreAFoldsEdgeAndNoneOnASphere) {
  const MeshTruth sphere = AnalyzeMesh(Icosphere(3));
  const CloudTruth s = VerticesCloud(sphere);
  std::vector<std::vector<std::uint8_t>> truth;
  for (const Eigen::Vector3d& e : RandomEyes(sphere)) truth.push_back(TrueSilhouette(sphere, s, e));
  ASSERT_EQ(truth.size(), 16u);
  const std::vector<std::uint8_t> none = SteadySilhouettes(truth);
  EXPECT_EQ(std::count(none.begin(), none.end(), 1), 0);

  // A triangle folded back onto its neighbour across the edge 0–1: from any eye off their plane
  // one faces it and the other does not, so 0 and 1 are silhouettes from everywhere; 2 and 3 have
  // one face each and never are.
  TriMesh fold;
  fold.vertices = {{0, 0, 0}, {1, 0, 0}, {0.5, 1, 0}, {0.5, 0.9, 0.001}};
  fold.triangles = {{0, 1, 2}, {1, 0, 3}};
  const MeshTruth f = AnalyzeMesh(fold);
  const CloudTruth a = VerticesCloud(f);
  const std::vector<Eigen::Vector3d> eyes = RandomEyes(f);
  truth.clear();
  for (const Eigen::Vector3d& e : eyes) truth.push_back(TrueSilhouette(f, a, e));
  const std::vector<std::uint8_t> steady = SteadySilhouettes(truth);
  EXPECT_EQ(steady, (std::vector<std::uint8_t>{1, 1, 0, 0}));
  // Left out of both sets, they leave nothing to find.
  const Umbrellas own = UmbrellasFromMesh(f.mesh.vertices, f.mesh.triangles);
  SetCounts without;
  EXPECT_EQ(ScoreSgs(a, own, truth, eyes, 1, &steady, &without).truth, 2 * eyes.size());
  EXPECT_EQ(without.truth, 0u);
  EXPECT_EQ(without.predicted, 0u);
  // Fewer than 8 eyes decide nothing.
  truth.resize(7);
  const std::vector<std::uint8_t> few = SteadySilhouettes(truth);
  EXPECT_EQ(std::count(few.begin(), few.end(), 1), 0);
}

TEST(MeshQuality, CompareRingsAgainstTheMeshOneRings) {
  const MeshTruth t = AnalyzeMesh(TorusTriMesh(40, 16, false));
  const CloudTruth a = VerticesCloud(t);
  // With k = 4, some of the 6 mesh neighbours of every vertex lie outside Q_k.
  constexpr int kK = 4;
  KnnOptions ko;
  ko.k = kK;
  const KnnGraph knn = ComputeKnn(a.points, ko);
  UmbrellaOptions uo;
  uo.k = kK;
  const std::size_t n = a.points.size();
  // The mesh's own umbrellas hold exactly the mesh 1-rings.
  const RingAgreement own =
      CompareRings(a, knn, UmbrellasFromMesh(t.mesh.vertices, t.mesh.triangles), uo);
  EXPECT_EQ(own.mesh, a.one_ring.adjacent.size());
  EXPECT_EQ(own.held, own.mesh);
  EXPECT_EQ(own.ring, own.mesh);
  EXPECT_EQ(own.equal, n);
  EXPECT_EQ(own.not_in_knn + own.filtered, 0u);
  // No umbrellas at all: every mesh neighbour is lost, those outside Q_k (counted here by brute
  // force) as not in kNN, the others (no normal to filter against) by the construction.
  Umbrellas none;
  none.first_umbrella.assign(n, 0);
  none.umbrella_count.assign(n, 0);
  none.flags.assign(n, 0);
  none.normals.assign(n, Eigen::Vector3f::Zero());
  none.ring_begin = {0};
  std::size_t outside = 0;
  for (PointId p = 0; p < n; ++p) {
    std::vector<std::pair<double, PointId>> by_distance;
    for (PointId q = 0; q < n; ++q)
      if (q != p) by_distance.push_back({(a.points[q] - a.points[p]).squaredNorm(), q});
    std::sort(by_distance.begin(), by_distance.end());
    for (std::uint32_t i = a.one_ring.begin[p]; i < a.one_ring.begin[p + 1]; ++i) {
      const PointId q = a.one_ring.adjacent[i];
      bool near = false;
      for (int j = 0; j < kK; ++j) near |= by_distance[j].second == q;
      outside += !near;
    }
  }
  const RingAgreement lost = CompareRings(a, knn, none, uo);
  EXPECT_EQ(lost.mesh, own.mesh);
  EXPECT_EQ(lost.held + lost.ring + lost.equal + lost.filtered, 0u);
  EXPECT_EQ(lost.not_in_knn, outside);
  EXPECT_GE(outside, 2 * n);
}

TEST(MeshQuality, CompareSetsCountsExactAndOneRingMatches) {
  // Path graph 0–1–2–3–4–5.
  PointGraph g;
  g.begin = {0, 1, 3, 5, 7, 9, 10};
  g.adjacent = {1, 0, 2, 1, 3, 2, 4, 3, 5, 4};
  const std::vector<std::uint8_t> truth = {1, 0, 0, 1, 0, 0};
  const SetCounts c = CompareSets(g, truth, {1, 3, 5});
  EXPECT_EQ(c.predicted, 3u);
  EXPECT_EQ(c.truth, 2u);
  EXPECT_EQ(c.hits, 1u);     // 3
  EXPECT_EQ(c.correct, 2u);  // 1 (next to 0) and 3
  EXPECT_EQ(c.found, 2u);    // 0 (next to 1) and 3
  EXPECT_DOUBLE_EQ(ExactPrf(c).precision, 1.0 / 3);
  EXPECT_DOUBLE_EQ(ExactPrf(c).recall, 0.5);
  EXPECT_DOUBLE_EQ(ExactPrf(c).f1, 0.4);
  EXPECT_DOUBLE_EQ(TolerantPrf(c).f1, 2 * (2.0 / 3) * 1 / (2.0 / 3 + 1));
  EXPECT_DOUBLE_EQ(ExactPrf(SetCounts{}).f1, 1.0);  // nothing true, nothing predicted
}

TEST(MeshQuality, RocAucIsExactWithTiesCountedHalf) {
  EXPECT_DOUBLE_EQ(RocAuc({1, 2, 3, 4}, {0, 0, 1, 1}), 1.0);
  EXPECT_DOUBLE_EQ(RocAuc({4, 3, 2, 1}, {0, 0, 1, 1}), 0.0);
  EXPECT_DOUBLE_EQ(RocAuc({2, 2, 2, 2}, {0, 1, 0, 1}), 0.5);
  EXPECT_DOUBLE_EQ(RocAuc({0.1f, 0.5f, 0.5f, 0.9f}, {0, 1, 0, 1}), 3.5 / 4);
  EXPECT_DOUBLE_EQ(RocAuc({NAN, 0, 1}, {0, 1, 1}), 1.0);
  EXPECT_TRUE(std::isnan(RocAuc({1, 2}, {0, 0})));
  EXPECT_TRUE(std::isnan(RocAuc({1, 2}, {1, 1})));
}

TEST(MeshTruth, BlueNoiseSamplesLieOnTheirFacesAndAreEvenlySpaced) {
  const MeshTruth t = AnalyzeMesh(TorusTriMesh(30, 12, false));
  const SurfaceSamples s = BlueNoiseSamples(t, 4000, 5);
  ASSERT_EQ(s.points.size(), 4000u);
  double area = 0;
  for (const Triangle& f : t.mesh.triangles) {
    const Points& v = t.mesh.vertices;
    area += (v[f[1]] - v[f[0]]).cross(v[f[2]] - v[f[0]]).norm() / 2;
  }
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    const Triangle& f = t.mesh.triangles[s.faces[i]];
    const Points& v = t.mesh.vertices;
    const Eigen::Vector3d e1 = v[f[1]] - v[f[0]], e2 = v[f[2]] - v[f[0]], x = s.points[i] - v[f[0]];
    EXPECT_NEAR(x.dot(t.face_normals[s.faces[i]]), 0, 1e-9 * e1.norm());
    Eigen::Matrix<double, 3, 2> basis;
    basis << e1, e2;
    const Eigen::Vector2d bary = basis.colPivHouseholderQr().solve(x);
    EXPECT_GE(bary.minCoeff(), -1e-9);
    EXPECT_LE(bary.sum(), 1 + 1e-9);
  }
  // Poisson-disk-like: the closest pair is far from the uniform-random one, about 0.6–0.9 × the
  // hexagonal-packing spacing.
  const double hex = std::sqrt(2 * area / (std::sqrt(3.0) * 4000));
  const PointIndex index(s.points);
  double closest = 1e300;
  std::vector<PointId> near;
  for (const Eigen::Vector3d& p : s.points) {
    index.Nearest(p, 2, &near);
    closest = std::min(closest, (s.points[near[1]] - p).norm());
  }
  EXPECT_GT(closest, 0.35 * hex);
  const SurfaceSamples again = BlueNoiseSamples(t, 4000, 5);
  EXPECT_EQ(again.points, s.points);
}

TEST(MeshTruth, RandomEyesLieOnTheSphereOfThreeBoundingRadii) {
  const MeshTruth t = AnalyzeMesh(CubeMesh(4));
  EXPECT_DOUBLE_EQ(t.bounding_radius, std::sqrt(48.0));
  const std::vector<Eigen::Vector3d> eyes = RandomEyes(t);
  ASSERT_EQ(eyes.size(), 16u);
  for (const Eigen::Vector3d& e : eyes) EXPECT_NEAR(e.norm(), 3 * std::sqrt(48.0), 1e-9);
  EXPECT_EQ(RandomEyes(t), eyes);
}

TEST(MeshQuality, MeasureMeshRunsBothCloudsOfAnOffFile) {
  const TriMesh sphere = Icosphere(3);
  const std::string path = ::testing::TempDir() + "/ptsil_icosphere.off";
  {
    std::ofstream out(path);
    out << "OFF\n" << sphere.vertices.size() << " " << sphere.triangles.size() << " 0\n";
    out.precision(17);
    for (const Eigen::Vector3d& v : sphere.vertices)
      out << v.x() << " " << v.y() << " " << v.z() << "\n";
    for (const Triangle& f : sphere.triangles)
      out << "3 " << f[0] << " " << f[1] << " " << f[2] << "\n";
  }
  HarnessOptions options;
  options.eyes = 4;
  const MeshQuality q = MeasureMesh(path, {CloudKind::kVertices, CloudKind::kResampled}, options);
  std::remove(path.c_str());
  EXPECT_EQ(q.name, "ptsil_icosphere");
  EXPECT_EQ(q.facts.vertices, sphere.vertices.size());
  ASSERT_EQ(q.clouds.size(), 2u);
  EXPECT_EQ(q.clouds[0].points, sphere.vertices.size());
  EXPECT_EQ(q.clouds[1].points, 5000u);
  for (const CloudQuality& c : q.clouds) {
    EXPECT_EQ(c.true_boundary, 0u);
    EXPECT_EQ(c.smooth, c.points);
    EXPECT_GT(c.sgs.truth, 0u);
    EXPECT_EQ(c.sgs.truth, c.naive.truth);
    EXPECT_EQ(c.sgs.truth, c.threshold.truth);
    EXPECT_GE(c.threshold_t, 0.01);
    EXPECT_LE(c.threshold_t, 0.5);
    EXPECT_TRUE(std::isnan(c.auc_sgs));
    EXPECT_EQ(c.stats.points, c.points);
  }
}

}  // namespace
}  // namespace ptsil::quality
