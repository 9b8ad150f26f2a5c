#include "ptsil/sgs.h"

#include <Eigen/Geometry>
#include <array>
#include <cmath>
#include <random>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "mesh_test_util.h"
#include "ptsil/error.h"
#include "ptsil/naive_umbrella.h"

namespace ptsil {
namespace {

using testing::IntOrient;
using testing::Tri;

int NaiveOrient(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                const Eigen::Vector3d& e) {
  const double d = (e - p).dot((a - p).cross(b - p));
  return d > 0 ? 1 : d < 0 ? -1 : 0;
}

TEST(OrientSign, MatchesIntegerArithmeticOnNearCoplanarInputs) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<long long> big(-(1LL << 36), 1LL << 36);
  std::uniform_int_distribution<long long> span(-(1LL << 25), 1LL << 25);
  std::uniform_int_distribution<int> small(-3, 3);
  int naive_wrong = 0, zeros = 0;
  for (int trial = 0; trial < 20000; ++trial) {
    // p, a, b large; e exactly on their plane (integer combination) then nudged by a few units.
    const Eigen::Vector3d p(big(rng), big(rng), big(rng));
    const Eigen::Vector3d a = p + Eigen::Vector3d(span(rng), span(rng), span(rng));
    const Eigen::Vector3d b = p + Eigen::Vector3d(span(rng), span(rng), span(rng));
    const int s = small(rng), t = small(rng);
    Eigen::Vector3d e = p + s * (a - p) + t * (b - p);
    e.x() += small(rng) / 3;  // −1, 0 or 1
    const int truth = IntOrient(p, a, b, e);
    EXPECT_EQ(OrientSign(p, a, b, e), truth);
    EXPECT_EQ(OrientSignExact(p, a, b, e), truth);
    EXPECT_EQ(OrientSign(p, b, a, e), -truth);
    naive_wrong += NaiveOrient(p, a, b, e) != truth;
    zeros += truth == 0;
  }
  EXPECT_GT(zeros, 1000);       // many exactly coplanar cases
  EXPECT_GT(naive_wrong, 100);  // the inputs defeat plain double evaluation
}

TEST(OrientSign, ExactOnDyadicScaledInputs) {
  std::mt19937_64 rng(11);
  std::uniform_int_distribution<long long> coord(-(1LL << 30), 1LL << 30);
  for (int trial = 0; trial < 5000; ++trial) {
    Eigen::Vector3d v[4];
    for (auto& x : v) x = Eigen::Vector3d(coord(rng), coord(rng), coord(rng));
    v[3] = v[0] + (v[1] - v[0]) * 2 - (v[2] - v[0]);  // coplanar
    if (trial % 2) v[3].z() += 1;
    const int truth = IntOrient(v[0], v[1], v[2], v[3]);
    const double scale = std::ldexp(1.0, -40);  // exact scaling keeps the sign
    EXPECT_EQ(OrientSign(v[0] * scale, v[1] * scale, v[2] * scale, v[3] * scale), truth);
  }
}

// A torus grid mesh with integer coordinates and bumps (non-convex, with saddle regions).
struct Mesh {
  Points points;
  std::vector<Tri> triangles;
};

Mesh TorusMesh(int nu, int nv, bool open = false) {
  Mesh m;
  const int rows = open ? nv / 2 : nv;  // the open variant keeps half the tube
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < rows + (open ? 1 : 0); ++j) {
      const double u = 2 * kPi * i / nu, v = 2 * kPi * j / nv;
      const double r = 0.4 * (1 + 0.2 * std::sin(3 * u) * std::cos(2 * v));
      const Eigen::Vector3d x((1 + r * std::cos(v)) * std::cos(u),
                              (1 + r * std::cos(v)) * std::sin(u), r * std::sin(v));
      m.points.push_back((x * 10000).array().round().matrix());
    }
  }
  const int cols = rows + (open ? 1 : 0);
  auto id = [&](int i, int j) { return static_cast<PointId>(((i + nu) % nu) * cols + j % cols); };
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < rows; ++j) {
      const int j1 = open ? j + 1 : (j + 1) % nv;
      m.triangles.push_back({id(i, j), id(i + 1, j), id(i + 1, j1)});
      m.triangles.push_back({id(i, j), id(i + 1, j1), id(i, j1)});
    }
  }
  return m;
}

// Mesh truth: vertex silhouette flags for eye e and a boundary mode, from the triangle list.
std::vector<bool> MeshTruth(const Mesh& m, const Eigen::Vector3d& e, BoundaryMode mode) {
  std::vector<bool> out(m.points.size(), false);
  for (PointId v : testing::MeshSilhouette(m.points, m.triangles, e, mode)) out[v] = true;
  return out;
}

std::vector<Eigen::Vector3d> IntegerEyes(std::mt19937_64& rng, const Mesh& m, int count) {
  std::vector<Eigen::Vector3d> eyes;
  std::uniform_int_distribution<long long> near(-20000, 20000), far(-(1LL << 33), 1LL << 33);
  std::uniform_int_distribution<std::size_t> pick(0, m.points.size() - 1);
  for (int i = 0; i < count; ++i) {
    switch (i % 4) {
      case 0:
        eyes.emplace_back(near(rng), near(rng), near(rng));
        break;  // inside the box too
      case 1:
        eyes.emplace_back(far(rng), far(rng), far(rng));
        break;  // very far
      case 2:
        eyes.push_back(m.points[pick(rng)]);
        break;    // on every face plane
      default: {  // on the plane of a face: p + 2(a − p) + (b − p) is exact in integers
        const Tri& t = m.triangles[pick(rng) % m.triangles.size()];
        eyes.push_back(m.points[t[0]] + 2 * (m.points[t[1]] - m.points[t[0]]) +
                       (m.points[t[2]] - m.points[t[0]]));
      }
    }
  }
  return eyes;
}

TEST(SgsSilhouette, MatchesMeshTruthOnClosedTorus) {
  const Mesh m = TorusMesh(48, 24);
  const Umbrellas u = UmbrellasFromMesh(m.points, m.triangles);
  std::mt19937_64 rng(3);
  for (const Eigen::Vector3d& e : IntegerEyes(rng, m, 200)) {
    const std::vector<bool> truth = MeshTruth(m, e, BoundaryMode::kNone);
    std::size_t count = 0;
    for (PointId p = 0; p < m.points.size(); ++p) {
      ASSERT_EQ(IsSgsSilhouette(m.points, u, p, e, BoundaryMode::kNone), truth[p]) << p;
      // Closed: the boundary mode does not matter.
      ASSERT_EQ(IsSgsSilhouette(m.points, u, p, e, BoundaryMode::kAlwaysOn), truth[p]) << p;
      count += truth[p];
    }
    EXPECT_LT(count, m.points.size());
  }
}

TEST(SgsSilhouette, BoundaryModesMatchMeshTruthOnOpenSurface) {
  const Mesh m = TorusMesh(40, 20, /*open=*/true);
  const Umbrellas u = UmbrellasFromMesh(m.points, m.triangles);
  std::mt19937_64 rng(5);
  for (BoundaryMode mode :
       {BoundaryMode::kNone, BoundaryMode::kFrontFacing, BoundaryMode::kAlwaysOn}) {
    for (const Eigen::Vector3d& e : IntegerEyes(rng, m, 80)) {
      const std::vector<bool> truth = MeshTruth(m, e, mode);
      for (PointId p = 0; p < m.points.size(); ++p) {
        ASSERT_EQ(IsSgsSilhouette(m.points, u, p, e, mode), truth[p])
            << "point " << p << " mode " << static_cast<int>(mode);
      }
    }
  }
}

TEST(BoundaryFaces, AreTheMeshFacesOnBoundaryEdgesAndDecideFrontFacing) {
  Points points;
  std::vector<Tri> triangles;
  testing::CylinderMesh(24, 3, false, &points, &triangles);
  const Umbrellas u = UmbrellasFromMesh(points, triangles);
  std::set<std::pair<PointId, PointId>> directed;
  for (const Tri& t : triangles) {
    for (int c = 0; c < 3; ++c) directed.insert({t[c], t[(c + 1) % 3]});
  }
  std::vector<BoundaryFace> faces;
  std::mt19937_64 rng(8);
  std::uniform_int_distribution<long long> coord(-30000, 30000);
  for (PointId p = 0; p < points.size(); ++p) {
    // Truth: the mesh triangles at p with an edge at p that has no opposite edge.
    std::set<std::set<PointId>> expected;
    for (const Tri& t : triangles) {
      for (int c = 0; c < 3; ++c) {
        const PointId a = t[c], b = t[(c + 1) % 3];
        if ((a == p || b == p) && !directed.count({b, a})) expected.insert({t[0], t[1], t[2]});
      }
    }
    BoundaryFaces(u, p, &faces);
    EXPECT_EQ(faces.empty(), !HasBoundaryEdge(u, p)) << p;
    std::set<std::set<PointId>> found;
    for (const BoundaryFace& f : faces) {
      found.insert({p, f.a, f.b});
      EXPECT_TRUE(f.decides);  // one umbrella per vertex: the edge is open in the face's own
    }
    EXPECT_EQ(found, expected) << p;
    // kFrontFacing is kNone or a front-facing deciding face.
    for (int k = 0; k < 20; ++k) {
      const Eigen::Vector3d e(coord(rng), coord(rng), coord(rng));
      bool front = false;
      for (const BoundaryFace& f : faces)
        front |= f.decides && FrontFacing(points[p], points[f.a], points[f.b], e);
      EXPECT_EQ(IsSgsSilhouette(points, u, p, e, BoundaryMode::kFrontFacing),
                IsSgsSilhouette(points, u, p, e, BoundaryMode::kNone) || front)
          << p;
    }
  }
}

TEST(SgsSilhouette, EyeOnAPointMakesItsFacesBackFacing) {
  const Mesh m = TorusMesh(24, 12);
  const Umbrellas u = UmbrellasFromMesh(m.points, m.triangles);
  for (PointId p = 0; p < m.points.size(); p += 7) {
    EXPECT_FALSE(IsSgsSilhouette(m.points, u, p, m.points[p], BoundaryMode::kNone));
  }
}

TEST(SgsSilhouette, PointsWithoutUmbrellasAreNeverSilhouettesAndAreCounted) {
  Mesh m = TorusMesh(24, 12);
  m.points.push_back(Eigen::Vector3d(0, 0, 0));  // an isolated point
  m.points.push_back(Eigen::Vector3d(1, 2, 3));
  const Umbrellas u = UmbrellasFromMesh(m.points, m.triangles);
  EXPECT_EQ(CountWithoutUmbrella(u), 2u);
  const std::vector<PointId> s =
      BruteForceSilhouette(m.points, u, Eigen::Vector3d(30000, 100, 2000), BoundaryMode::kAlwaysOn);
  EXPECT_FALSE(s.empty());
  EXPECT_LT(s.back(), m.points.size() - 2);
}

TEST(BruteForceSilhouette, SameForAnyThreadCountAndSorted) {
  const Mesh m = TorusMesh(120, 60);
  const Umbrellas u = UmbrellasFromMesh(m.points, m.triangles);
  const Eigen::Vector3d e(25000, -3000, 7000);
  const auto one = BruteForceSilhouette(m.points, u, e, BoundaryMode::kNone, 1);
  const auto two = BruteForceSilhouette(m.points, u, e, BoundaryMode::kNone, 2);
  EXPECT_EQ(one, two);
  EXPECT_TRUE(std::is_sorted(one.begin(), one.end()));
  const std::vector<bool> truth = MeshTruth(m, e, BoundaryMode::kNone);
  std::vector<PointId> expected;
  for (PointId p = 0; p < truth.size(); ++p) {
    if (truth[p]) expected.push_back(p);
  }
  EXPECT_EQ(one, expected);
}

TEST(ValidateUmbrellas, NamesTheProblem) {
  const Mesh m = TorusMesh(12, 6);
  Umbrellas u = UmbrellasFromMesh(m.points, m.triangles);
  EXPECT_NO_THROW(ValidateUmbrellas(u, m.points.size()));
  try {
    ValidateUmbrellas(u, m.points.size() + 1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("points"), std::string::npos);
  }
  Umbrellas bad = u;
  bad.ring[5] = 100000;
  try {
    ValidateUmbrellas(bad, m.points.size());
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ring slot 5"), std::string::npos) << e.what();
  }
  bad = u;
  bad.owner[3] = 4;
  EXPECT_THROW(ValidateUmbrellas(bad, m.points.size()), Error);
  bad = u;
  bad.ring_begin.pop_back();
  EXPECT_THROW(ValidateUmbrellas(bad, m.points.size()), Error);
}

}  // namespace
}  // namespace ptsil
