#include "ptsil/umbrella.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <string>
#include <utility>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/onering.h"
#include "ptsil/sgs.h"
#include "ptsil/synthetic.h"

namespace ptsil {
namespace {

// Points on the unit sphere from a Fibonacci spiral: evenly spread, deterministic.
Points FibonacciSphere(int n) {
  Points pts;
  const double golden = kPi * (3 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, r = std::sqrt(1 - z * z);
    pts.emplace_back(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  return pts;
}

// A cube surface [-1, 1]^3 sampled on a regular grid of m x m cells per face, edges included.
Points GridCube(int m) {
  Points pts;
  for (int i = 0; i <= m; ++i)
    for (int j = 0; j <= m; ++j)
      for (int k = 0; k <= m; ++k) {
        if (i != 0 && i != m && j != 0 && j != m && k != 0 && k != m) continue;
        pts.emplace_back(-1 + 2.0 * i / m, -1 + 2.0 * j / m, -1 + 2.0 * k / m);
      }
  return pts;
}

Umbrellas Build(const Points& pts, int threads = 0) {
  KnnOptions ko;
  ko.threads = threads;
  UmbrellaOptions uo;
  uo.threads = threads;
  return BuildUmbrellas(pts, ComputeKnn(pts, ko), uo);
}

// Faces of all of p's umbrellas, as consistently oriented normals.
std::vector<Eigen::Vector3d> FaceNormals(const Points& pts, const Umbrellas& u, PointId p) {
  std::vector<Eigen::Vector3d> normals;
  for (std::size_t a = 0; a < u.umbrella_count[p]; ++a) {
    ForEachFace(u, u.first_umbrella[p] + a, [&](PointId o, PointId x, PointId y) {
      normals.push_back((pts[x] - pts[o]).cross(pts[y] - pts[o]).normalized());
    });
  }
  return normals;
}

TEST(UmbrellaTest, SphereHasOneCompleteUmbrellaPerPointAndAccurateNormals) {
  const Points pts = FibonacciSphere(3000);
  const Umbrellas u = Build(pts);
  ASSERT_EQ(u.num_points(), pts.size());
  for (PointId p = 0; p < pts.size(); ++p) {
    ASSERT_EQ(u.umbrella_count[p], 1) << p;
    EXPECT_TRUE(u.IsComplete(u.first_umbrella[p])) << p;
    EXPECT_EQ(u.flags[p] & (kBoundary | kMultiUmbrella), 0) << p;
    EXPECT_GT(std::abs(u.normals[p].cast<double>().dot(pts[p])), std::cos(3 * kPi / 180)) << p;
    // A Delaunay one-ring of an even sampling has 5 to 7 vertices, mostly 6.
    EXPECT_GE(u.RingSize(u.first_umbrella[p]), 4u);
    EXPECT_LE(u.RingSize(u.first_umbrella[p]), 9u);
  }
  const UmbrellaStats s = ComputeStats(u);
  EXPECT_EQ(s.umbrellas, pts.size());
  EXPECT_EQ(s.boundary, 0u);
}

TEST(UmbrellaTest, GridCubeEdgesGetTwoUmbrellasCornersThreeAllOriented) {
  const int m = 16;
  const Points pts = GridCube(m);
  const Umbrellas u = Build(pts);
  int edge = 0, edge_two = 0, corner = 0, corner_three = 0;
  for (PointId p = 0; p < pts.size(); ++p) {
    const Eigen::Vector3d& P = pts[p];
    const int on = (std::abs(std::abs(P.x()) - 1) < 1e-12) +
                   (std::abs(std::abs(P.y()) - 1) < 1e-12) +
                   (std::abs(std::abs(P.z()) - 1) < 1e-12);
    if (on == 2) {
      ++edge;
      edge_two += u.umbrella_count[p] == 2;
    }
    if (on == 3) {
      ++corner;
      corner_three += u.umbrella_count[p] == 3;
    }
    if (on == 1) {
      EXPECT_EQ(u.umbrella_count[p], 1) << p;
    }
    // No face spans a sharp edge: its normal is an axis. And a point's faces are oriented
    // consistently: all outward or all inward.
    int outward = 0, inward = 0;
    for (const Eigen::Vector3d& n : FaceNormals(pts, u, p)) {
      EXPECT_GT(n.cwiseAbs().maxCoeff(), 1 - 1e-9) << p;
      // The outward normal of the face containing this triangle is the axis it points along.
      const Eigen::Vector3d c = pts[p];
      Eigen::Index axis;
      n.cwiseAbs().maxCoeff(&axis);
      if (n[axis] * c[axis] > 0) {
        ++outward;
      } else {
        ++inward;
      }
    }
    EXPECT_TRUE(outward == 0 || inward == 0) << p << " " << outward << " " << inward;
  }
  EXPECT_EQ(edge, 12 * (m - 1));
  EXPECT_EQ(corner, 8);
  EXPECT_EQ(edge_two, edge);
  EXPECT_EQ(corner_three, corner);
}

TEST(UmbrellaTest, SameResultForAnyThreadCount) {
  // A random sphere, and a creased solid where held fans are added (held_faces.h; counted below
  // at the points with a complete first umbrella and more).
  std::mt19937 rng(1);
  std::normal_distribution<double> g;
  Points sphere;
  for (int i = 0; i < 20000; ++i)
    sphere.push_back(Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized());
  SyntheticOptions o;
  o.n = 4000;
  o.sampling = Sampling::kAnisotropic;
  o.seed = 1;
  const Points csg = MakeShape("csg", o).points;
  for (const Points* pts : {static_cast<const Points*>(&sphere), &csg}) {
    const Umbrellas a = Build(*pts, 1), b = Build(*pts, 2);
    EXPECT_EQ(a.first_umbrella, b.first_umbrella);
    EXPECT_EQ(a.umbrella_count, b.umbrella_count);
    EXPECT_EQ(a.flags, b.flags);
    EXPECT_EQ(a.ring_begin, b.ring_begin);
    EXPECT_EQ(a.owner, b.owner);
    EXPECT_EQ(a.ring, b.ring);
    EXPECT_EQ(a.open, b.open);
    ASSERT_EQ(a.normals.size(), b.normals.size());
    for (std::size_t i = 0; i < a.normals.size(); ++i) EXPECT_EQ(a.normals[i], b.normals[i]);
    if (pts == &csg) {
      std::size_t with_fans = 0;
      for (PointId p = 0; p < pts->size(); ++p)
        with_fans += a.umbrella_count[p] > 1 && a.IsComplete(a.first_umbrella[p]);
      EXPECT_GT(with_fans, 0u);
    }
  }
}

TEST(UmbrellaTest, DuplicatesAndTinyCloudsNeitherCrashNorMakeNaNs) {
  Points pts = FibonacciSphere(500);
  for (PointId i = 0; i < 500; i += 3) pts.push_back(pts[i]);  // exact duplicates
  for (int i = 0; i < 20; ++i) pts.push_back(pts[7]);          // a pile of coincident points
  const Umbrellas u = Build(pts);
  for (PointId p = 0; p < pts.size(); ++p) {
    EXPECT_TRUE(u.normals[p].allFinite()) << p;
    for (std::size_t a = 0; a < u.umbrella_count[p]; ++a) {
      const std::size_t id = u.first_umbrella[p] + a;
      for (std::uint32_t j = u.ring_begin[id]; j < u.ring_begin[id + 1]; ++j) {
        EXPECT_LT(u.ring[j], pts.size());
        EXPECT_NE(u.ring[j], p);
        EXPECT_GT((pts[u.ring[j]] - pts[p]).norm(), 0) << "a coincident point in a ring";
      }
    }
  }
  const Points five = FibonacciSphere(5);
  for (int n : {0, 1, 2, 3, 4}) {
    const Points tiny(five.begin(), five.begin() + n);
    const Umbrellas t = Build(tiny);
    EXPECT_EQ(t.num_points(), static_cast<std::size_t>(n));
  }
  Points same(30, Eigen::Vector3d(1, 2, 3));
  const Umbrellas s = Build(same);
  EXPECT_EQ(ComputeStats(s).umbrellas, 0u);
}

TEST(UmbrellaTest, BadOptionsAndCancellation) {
  const Points pts = FibonacciSphere(2000);
  const KnnGraph knn = ComputeKnn(pts);
  UmbrellaOptions bad;
  bad.k = 2;
  EXPECT_THROW(BuildUmbrellas(pts, knn, bad), Error);
  bad = UmbrellaOptions();
  bad.omega = -1;
  try {
    BuildUmbrellas(pts, knn, bad);
    ADD_FAILURE() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("omega"), std::string::npos);
  }
  bad = UmbrellaOptions();
  bad.k = 32;  // more than the graph has
  EXPECT_THROW(BuildUmbrellas(pts, knn, bad), Error);
  double last = 0;
  bool monotone = true;
  const Umbrellas u = BuildUmbrellas(pts, knn, {}, [&](double f) {
    monotone &= f >= last && f <= 1;
    last = f;
    return true;
  });
  EXPECT_TRUE(monotone);
  EXPECT_DOUBLE_EQ(last, 1.0);
  try {
    BuildUmbrellas(pts, knn, {}, [](double f) { return f < 0.3; });
    ADD_FAILURE() << "not cancelled";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kCancelled);
  }
}

// Closed surfaces sampled uniformly at random have no boundary: r_tG is tiny wherever two samples
// happen to be close, which used to open a third of all rings (the γ test against r_tG alone).
TEST(UmbrellaTest, UniformRandomClosedSurfacesHaveAlmostNoBoundary) {
  for (const std::string shape : {"sphere", "torus"}) {
    SyntheticOptions o;
    o.n = 20000;
    o.sampling = Sampling::kUniform;
    const SyntheticCloud c = MakeShape(shape, o);
    const Umbrellas u = Build(c.points);
    const UmbrellaStats s = ComputeStats(u);
    EXPECT_LE(s.boundary, c.points.size() / 100) << shape;  // ≤ 1 %
    EXPECT_LE(s.without_umbrella, c.points.size() / 1000) << shape;
    std::size_t one_complete = 0;
    for (std::size_t p = 0; p < u.num_points(); ++p)
      one_complete += u.umbrella_count[p] == 1 && u.IsComplete(u.first_umbrella[p]);
    EXPECT_GE(one_complete, c.points.size() * 99 / 100) << shape;
  }
}

// The vertices of a coarse latitude-longitude mesh of an elongated ellipsoid (semi-axes 1, 1, c;
// 10 rows of 40 vertices, poles included): rows are 4·c/π times farther apart along the
// meridians than vertices along a row, as on mesh vertices of coarse models.
Points LatitudeLongitudeEllipsoid(double c) {
  const int rows = 10, columns = 40;
  Points pts;
  for (int i = 1; i < rows; ++i) {
    for (int j = 0; j < columns; ++j) {
      const double theta = kPi * i / rows, phi = 2 * kPi * j / columns;
      pts.emplace_back(std::sin(theta) * std::cos(phi), std::sin(theta) * std::sin(phi),
                       c * std::cos(theta));
    }
  }
  pts.emplace_back(0, 0, c);
  pts.emplace_back(0, 0, -c);
  return pts;
}

// Closed: no boundary. The ω filter and triangle removal leave wedges open at a fifth of these
// points, and their neighbours are as badly off, so only the fill from the points that hold p
// (pass 4) closes them.
TEST(UmbrellaTest, CoarseAnisotropicMeshVerticesOfAClosedSurfaceHaveNoBoundary) {
  for (const double c : {2.0, 3.0}) {
    const Points pts = LatitudeLongitudeEllipsoid(c);
    const Umbrellas u = Build(pts);
    const UmbrellaStats s = ComputeStats(u);
    EXPECT_LE(s.boundary, pts.size() / 100) << "c = " << c;  // ≤ 1 %, the bound
    std::size_t one_complete = 0;
    for (std::size_t p = 0; p < u.num_points(); ++p)
      one_complete += u.umbrella_count[p] == 1 && u.IsComplete(u.first_umbrella[p]);
    EXPECT_GE(one_complete, pts.size() * 99 / 100) << "c = " << c;
  }
}

// A point whose Voronoi cell meets the boundary carries it (§3): on a uniform-random disk the
// samples just inside the rim, behind two rim samples with an obtuse face, are flagged too; extra
// flags stay within the 7 % of the true boundary points.
TEST(UmbrellaTest, BoundaryFlagsFollowTheRimAndItsVoronoiNeighbours) {
  SyntheticOptions o;
  o.n = 8000;
  o.sampling = Sampling::kUniform;
  const SyntheticCloud c = MakeShape("disk", o);
  const Umbrellas u = Build(c.points);
  std::size_t truth = 0, found = 0, extra = 0, behind_rim = 0;
  for (std::size_t p = 0; p < c.points.size(); ++p) {
    const bool flagged = u.flags[p] & kBoundary;
    const double r = c.points[p].head<2>().norm();
    truth += c.boundary[p];
    found += c.boundary[p] && flagged;
    extra += flagged && !c.boundary[p];
    behind_rim += flagged && r < 1 - 1e-9 && !HasBoundaryEdge(u, static_cast<PointId>(p));
  }
  EXPECT_GE(found, truth * 85 / 100);
  EXPECT_LE(extra, truth * 7 / 100);
  EXPECT_GT(behind_rim, 0u);  // flagged through the Voronoi rule, without a boundary edge
}

// Where uniform-random sampling leaves a wide gap between two rim samples a and b, a sample p
// just inside sees them under an angle over π/2: the face (p, a, b) has its circumcentre beyond
// the rim, off the disk, and p's Voronoi cell reaches the circle, so p is a boundary point
// (IsRimFace, umbrella.cc). The truth is the circle itself: a sample is on the boundary when its
// Voronoi cell meets it (SyntheticCloud::boundary); at most 3 % of those may be missed (issue 10,
// blue noise's threshold). Without rim faces seeds 1 and 3 miss 4.4 % each.
TEST(UmbrellaTest, PointsInsideAnUnevenRimAreBoundaryPoints) {
  for (const std::uint64_t seed : {1, 2, 3}) {
    SyntheticOptions o;
    o.n = 8000;
    o.sampling = Sampling::kUniform;
    o.seed = seed;
    const SyntheticCloud c = MakeShape("disk", o);
    const Umbrellas u = Build(c.points);
    std::size_t truth = 0, found = 0;
    for (PointId p = 0; p < c.points.size(); ++p) {
      truth += c.boundary[p];
      found += c.boundary[p] && (u.flags[p] & kBoundary);
    }
    EXPECT_GE(found, truth * 97 / 100) << "seed " << seed;
  }
}

// Uniform-random samples, `per_face` per triangle on average, of the faceted torus of TorusMesh
// (R = 1, r = 0.4, nu × nv quads split in two): its facets meet at creases 360° / nv and 360° / nu
// apart, and no sample lies on a crease.
Points FacetedTorusSamples(int nu, int nv, int per_face, std::uint32_t seed) {
  Points vertices;
  std::vector<std::array<PointId, 3>> triangles;
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const double a = 2 * kPi * i / nu, b = 2 * kPi * j / nv;
      vertices.emplace_back((1 + 0.4 * std::cos(b)) * std::cos(a),
                            (1 + 0.4 * std::cos(b)) * std::sin(a), 0.4 * std::sin(b));
    }
  }
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const PointId a = i * nv + j, b = ((i + 1) % nu) * nv + j,
                    c = ((i + 1) % nu) * nv + (j + 1) % nv, d = i * nv + (j + 1) % nv;
      triangles.push_back({a, b, c});
      triangles.push_back({a, c, d});
    }
  }
  std::vector<double> cumulative;
  double total = 0;
  for (const auto& t : triangles) {
    total += 0.5 * (vertices[t[1]] - vertices[t[0]]).cross(vertices[t[2]] - vertices[t[0]]).norm();
    cumulative.push_back(total);
  }
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> unit(0, 1);
  Points pts;
  for (std::size_t i = 0; i < per_face * triangles.size(); ++i) {
    const std::size_t k =
        std::lower_bound(cumulative.begin(), cumulative.end(), unit(rng) * total) -
        cumulative.begin();
    const auto& t = triangles[std::min(k, triangles.size() - 1)];
    double a = unit(rng), b = unit(rng);
    if (a + b > 1) a = 1 - a, b = 1 - b;
    pts.push_back(vertices[t[0]] + a * (vertices[t[1]] - vertices[t[0]]) +
                  b * (vertices[t[2]] - vertices[t[0]]));
  }
  return pts;
}

// Samples beside a crease, none on it (as a scan samples a coarse faceted part): the ω filter
// keeps the other side out of their umbrellas and they lie too far from its plane for a second
// umbrella there (§4.4), which left them open towards the crease, flagged as boundary (1.8, 2.4
// and 4.0 % of these points). Pass 4 closes a single such umbrella across the crease
// (CloseCreaseGap: 0.6, 0.5, 2.0 %) and joins two that face each other across it
// (JoinAcrossCrease: 0.5, 0, 0.5 %). On the 10 × 5 and 6 × 6 tori, sampled 5 and 20 per face, the
// witnesses across a crease are often completed by pass 4 itself: with the witnesses read from
// pass 1 and one round of pass 4 they had 2.80 and 1.74 %, with the witnesses as they stand but
// one round 2.00 and 0.97 %, with both rounds 0.80 and 0.69 %. On the 16 × 6 torus sampled 5
// per face, points beside its creases (22.5° and 60°) got two partial umbrellas that split one
// patch (1.15 % flagged) until MergeSplitPatch (0.42 %).
TEST(UmbrellaTest, CreasesOfAFacetedClosedSurfaceSampledOffThemAreNoBoundary) {
  struct Case {
    int nu, nv, per_face;
    std::uint32_t seed;
  };
  for (const Case& c : {Case{12, 6, 10, 5}, Case{16, 6, 10, 5}, Case{8, 8, 10, 5},
                        Case{10, 5, 5, 5}, Case{6, 6, 20, 6}, Case{16, 6, 5, 5}}) {
    const Points pts = FacetedTorusSamples(c.nu, c.nv, c.per_face, c.seed);
    const UmbrellaStats s = ComputeStats(Build(pts));
    EXPECT_LE(s.boundary, pts.size() / 100)  // ≤ 1 %, the bound
        << c.nu << " x " << c.nv << ", " << c.per_face << " per face, seed " << c.seed;
  }
}

// A staircase whose risers are one sample spacing high, sampled on a jittered grid (spacing h):
// every riser is a strip between two crease rows with no sample inside, so no sample has a
// complete umbrella on a riser's plane to lend it in pass 2 (§4.4). The crease samples at a
// riser's foot were left with one partial umbrella on the tread, open towards the riser: 143 of
// the 1890 samples away from the sheet's rim (7.6 %) were flagged boundary. Pass 2 now takes the
// plane of a neighbour's flat partial fan, here a crease sample's fan on the riser, when the
// umbrella built on it closes the point (ClosesOnPartialPlane): none is flagged.
TEST(UmbrellaTest, ARiserOneSpacingHighIsNoBoundary) {
  const double h = 0.02, tread = 0.3;
  const int steps = 3;
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> jitter(-0.15 * h, 0.15 * h);
  Points pts;
  for (int row = 0; row * h <= 1 + 1e-9; ++row) {
    const double y = row * h;
    for (int s = 0; s < steps; ++s) {
      const double x0 = s * tread, z = s * h;
      for (int i = 0; x0 + i * h < x0 + tread - 1e-9; ++i)
        pts.emplace_back(x0 + i * h + jitter(rng), y + jitter(rng), z);
      pts.emplace_back(x0 + tread, y + jitter(rng), z);  // the riser's foot, a crease sample
    }
  }
  const Umbrellas u = Build(pts);
  std::size_t inside = 0, flagged = 0;
  for (PointId p = 0; p < pts.size(); ++p) {
    const Eigen::Vector3d& x = pts[p];
    if (x.y() < 2.5 * h || x.y() > 1 - 2.5 * h || x.x() < 2.5 * h ||
        x.x() > steps * tread - 2.5 * h)
      continue;  // the sheet's rim, a true boundary
    ++inside;
    flagged += (u.flags[p] & kBoundary) != 0;
  }
  ASSERT_GT(inside, 1500u);
  EXPECT_LE(flagged, inside / 100) << flagged << " of " << inside;
}

// Two umbrellas of one point on the same vertices are the same triangles twice: after Orient one
// is reversed, so the point shows a front- and a back-facing face from nearly every eye, and the
// pair hides whatever boundary the point has. Pass 2 built such pairs where a lender's plane
// gave back a face p already had, or only p's own vertices (17 points on the uniform-random cube
// and CSG solid at n = 4000, seeds 1 and 2); it no longer does (FoldsBack).
TEST(UmbrellaTest, NoPointHasTwoUmbrellasOnTheSameVertices) {
  for (const char* shape : {"cube", "csg"}) {
    for (std::uint64_t seed : {1, 2}) {
      SyntheticOptions o;
      o.n = 4000;
      o.sampling = Sampling::kUniform;
      o.seed = seed;
      const SyntheticCloud c = MakeShape(shape, o);
      const Umbrellas u = Build(c.points);
      std::size_t twice = 0;
      for (PointId p = 0; p < c.points.size(); ++p) {
        const std::size_t first = u.first_umbrella[p], count = u.umbrella_count[p];
        for (std::size_t a = first; a < first + count; ++a) {
          for (std::size_t b = a + 1; b < first + count; ++b) {
            std::vector<PointId> va(u.ring.begin() + u.ring_begin[a],
                                    u.ring.begin() + u.ring_begin[a + 1]);
            std::vector<PointId> vb(u.ring.begin() + u.ring_begin[b],
                                    u.ring.begin() + u.ring_begin[b + 1]);
            std::sort(va.begin(), va.end());
            std::sort(vb.begin(), vb.end());
            twice += va == vb;
          }
        }
      }
      EXPECT_EQ(twice, 0u) << shape << ", seed " << seed;
    }
  }
}

// The cube and the CSG solid in uniform, blue-noise and anisotropic sampling (n = 4000), for
// the brute-force checks of passes 5 and 6.
template <typename Check>
void ForEachCreasedCloud(Check&& check) {
  for (const char* shape : {"cube", "csg"}) {
    for (Sampling sampling : {Sampling::kUniform, Sampling::kBlueNoise, Sampling::kAnisotropic}) {
      SyntheticOptions o;
      o.n = 4000;
      o.sampling = sampling;
      o.seed = 2;
      const SyntheticCloud c = MakeShape(shape, o);
      check(c.points, std::string(shape) + ", sampling " + SamplingShortName(sampling));
    }
  }
}

// Umbrella a's normal: its face normals weighted by their angle at the owner (zero if none).
Eigen::Vector3d AngleWeightedNormal(const Points& pts, const Umbrellas& u, std::size_t a) {
  const PointId p = u.owner[a];
  const std::uint32_t b = u.ring_begin[a], m = u.ring_begin[a + 1] - b;
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();
  for (std::uint32_t j = 0; j < m; ++j) {
    if (u.open[b + j]) continue;
    const Eigen::Vector3d x = pts[u.ring[b + j]] - pts[p],
                          y = pts[u.ring[b + (j + 1) % m]] - pts[p];
    const Eigen::Vector3d c = x.cross(y);
    if (c.norm() > 0) normal += std::atan2(c.norm(), x.dot(y)) * c.normalized();
  }
  return normal.isZero() ? normal : Eigen::Vector3d(normal.normalized());
}

// Whether the face (p, p + a, p + b) would be a fin against the unit normal n at the paper's
// default ω = π/6: an angle at p below 30° and a normal more than 60° from n.
bool MakesFin(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& n) {
  const Eigen::Vector3d f = a.cross(b);
  const double angle = std::atan2(f.norm(), a.dot(b));
  return f.norm() > 0 && angle < kPi / 6 && std::acos(std::abs(f.normalized().dot(n))) > kPi / 3;
}

// Faces (p, a, b) of the umbrellas whose rim edge a–b a sample q of Q_k(p) sees under an angle
// over π/2, where q's umbrellas hold p, no umbrella of p holds q, q lies in the face's sector
// about the umbrella's angle-weighted normal, and inserting q would make no fin: brute force over
// every face, neighbour and umbrella.
std::size_t FacesHidingAReciprocalSample(const Points& pts, const KnnGraph& knn,
                                         const Umbrellas& u) {
  std::vector<std::vector<PointId>> holders(pts.size()), rings(pts.size());
  for (std::size_t a = 0; a < u.num_umbrellas(); ++a) {
    for (std::uint32_t j = u.ring_begin[a]; j < u.ring_begin[a + 1]; ++j) {
      holders[u.ring[j]].push_back(u.owner[a]);
      rings[u.owner[a]].push_back(u.ring[j]);
    }
  }
  auto has = [](const std::vector<PointId>& v, PointId x) {
    return std::find(v.begin(), v.end(), x) != v.end();
  };
  std::size_t faces = 0;
  for (PointId p = 0; p < pts.size(); ++p) {
    for (std::size_t a = u.first_umbrella[p]; a < u.first_umbrella[p] + u.umbrella_count[p]; ++a) {
      const std::uint32_t b = u.ring_begin[a], m = u.ring_begin[a + 1] - b;
      auto vertex = [&](std::uint32_t j) { return pts[u.ring[b + j % m]] - pts[p]; };
      const Eigen::Vector3d normal = AngleWeightedNormal(pts, u, a);
      if (normal.isZero()) continue;
      const TangentFrame frame(normal);
      for (std::uint32_t j = 0; j < m; ++j) {
        if (u.open[b + j]) continue;
        const double from = frame.Angle(vertex(j));
        double span = frame.Angle(vertex(j + 1)) - from;
        if (span <= 0) span += 2 * kPi;
        for (int i = 0; i < knn.k; ++i) {
          const PointId q = knn.Row(p)[i];
          const Eigen::Vector3d d = pts[q] - pts[p];
          if (d.isZero() || has(rings[p], q) || !has(holders[p], q)) continue;
          const Eigen::Vector3d qa = vertex(j) - d, qb = vertex(j + 1) - d;
          if (!(qa.dot(qb) < -1e-9 * qa.norm() * qb.norm())) continue;
          if (MakesFin(vertex(j), d, normal) || MakesFin(d, vertex(j + 1), normal)) continue;
          double at = frame.Angle(d) - from;
          if (at <= 0) at += 2 * kPi;
          if (at < span) {
            ++faces;
            break;
          }
        }
      }
    }
  }
  return faces;
}

TEST(UmbrellaTest, NoFaceRimHidesASampleThatHoldsThePoint) {
  // Without pass 5: 116, 4 and 35 such faces on the cube, 134, 12 and 53 on the CSG solid.
  ForEachCreasedCloud([](const Points& pts, const std::string& name) {
    const KnnGraph knn = ComputeKnn(pts, KnnOptions{});
    const Umbrellas u = BuildUmbrellas(pts, knn, UmbrellaOptions{});
    EXPECT_EQ(FacesHidingAReciprocalSample(pts, knn, u), 0u) << name;
  });
}

// The pieces of the boundary: flagged points with a boundary edge (IsBoundaryEdge, which holds
// only at flagged points; those that the Voronoi rule flags have none) joined through those edges
// to flagged ends; brute force over the final umbrellas.
std::vector<std::vector<PointId>> BoundaryPieces(const Umbrellas& u) {
  const std::size_t n = u.num_points();
  std::vector<std::vector<PointId>> links(n);
  for (std::size_t a = 0; a < u.num_umbrellas(); ++a) {
    const PointId p = u.owner[a];
    for (std::size_t j = 0; j < u.RingSize(a); ++j) {
      const PointId v = u.ring[u.ring_begin[a] + j];
      if (IsBoundaryEdge(u, a, j) && (u.flags[v] & kBoundary)) {
        links[p].push_back(v);
        links[v].push_back(p);
      }
    }
  }
  std::vector<std::vector<PointId>> pieces;
  std::vector<bool> seen(n, false);
  for (PointId s = 0; s < n; ++s) {
    if (!(u.flags[s] & kBoundary) || seen[s] || !HasBoundaryEdge(u, s)) continue;
    std::vector<PointId> piece, stack = {s};
    seen[s] = true;
    while (!stack.empty()) {
      const PointId p = stack.back();
      stack.pop_back();
      piece.push_back(p);
      for (const PointId v : links[p]) {
        if (!seen[v]) {
          seen[v] = true;
          stack.push_back(v);
        }
      }
    }
    pieces.push_back(piece);
  }
  return pieces;
}

// Whether every open slot of the point's umbrellas holds one of its neighbours in `knn` (not in
// that ring), by angle about the umbrella's angle-weighted normal.
bool EverySlotHoldsASample(const Points& pts, const KnnGraph& knn, const Umbrellas& u, PointId p) {
  for (std::size_t a = u.first_umbrella[p]; a < u.first_umbrella[p] + u.umbrella_count[p]; ++a) {
    const std::uint32_t b = u.ring_begin[a], m = u.ring_begin[a + 1] - b;
    const Eigen::Vector3d normal = AngleWeightedNormal(pts, u, a);
    if (normal.isZero()) continue;
    const TangentFrame frame(normal);
    for (std::uint32_t j = 0; j < m; ++j) {
      if (!u.open[b + j]) continue;
      const double from = frame.Angle(pts[u.ring[b + j]] - pts[p]);
      double span = frame.Angle(pts[u.ring[b + (j + 1) % m]] - pts[p]) - from;
      if (span <= 0) span += 2 * kPi;
      bool held = false;
      for (int i = 0; i < knn.k && !held; ++i) {
        const PointId q = knn.Row(p)[i];
        if (std::find(u.ring.begin() + b, u.ring.begin() + b + m, q) != u.ring.begin() + b + m)
          continue;
        double at = frame.Angle(pts[q] - pts[p]) - from;
        if (at <= 0) at += 2 * kPi;
        held = at < span;
      }
      if (!held) return false;
    }
  }
  return true;
}

// A boundary shorter than the sampling resolves is no boundary: no piece of it fits among the k
// nearest neighbours of one of its points while every open slot of its points holds a sample of
// their 2k nearest (the cloud goes on beyond it). Brute force (the 2k nearest from a graph of its
// own) over closed and open uniform-random surfaces and a creased one.
TEST(UmbrellaTest, NoBoundaryPieceFitsInOneNeighbourhoodWithTheCloudBeyondIt) {
  for (const char* shape : {"sphere", "torus", "disk", "hemisphere", "cube"}) {
    for (const std::uint64_t seed : {1, 2, 3}) {
      SyntheticOptions o;
      o.n = 2000;
      o.sampling = Sampling::kUniform;
      o.seed = seed;
      const SyntheticCloud c = MakeShape(shape, o);
      const KnnGraph knn = ComputeKnn(c.points, KnnOptions{});
      KnnOptions wide_options;
      wide_options.k = 2 * knn.k;
      const KnnGraph wide = ComputeKnn(c.points, wide_options);
      const Umbrellas u = BuildUmbrellas(c.points, knn, UmbrellaOptions{});
      for (const std::vector<PointId>& piece : BoundaryPieces(u)) {
        if (piece.size() > static_cast<std::size_t>(knn.k) + 1) continue;
        const bool fits = std::any_of(piece.begin(), piece.end(), [&](PointId x) {
          const PointId* row = knn.Row(x);
          return std::all_of(piece.begin(), piece.end(), [&](PointId y) {
            return y == x || std::find(row, row + knn.k, y) != row + knn.k;
          });
        });
        const bool beyond = std::all_of(piece.begin(), piece.end(), [&](PointId x) {
          return EverySlotHoldsASample(c.points, wide, u, x);
        });
        EXPECT_FALSE(fits && beyond) << shape << " seed " << seed << ": a piece of " << piece.size()
                                     << " at point " << piece[0];
      }
    }
  }
}

// Closed surfaces: no boundary at all. Uniform-random spheres and tori, n = 1000 to 8000, seeds 1
// to 6: without the rule 12 of these 48 clouds have 2 to 6 spurious boundary points, all in such
// tiny pieces (4 of them with an open slot that holds no sample of the k nearest, only of the 2k
// nearest).
TEST(UmbrellaTest, TinyBoundaryPiecesOfClosedSurfacesAreNoBoundary) {
  for (const char* shape : {"sphere", "torus"}) {
    for (const std::size_t n : {1000, 2000, 4000, 8000}) {
      for (std::uint64_t seed = 1; seed <= 6; ++seed) {
        SyntheticOptions o;
        o.n = n;
        o.sampling = Sampling::kUniform;
        o.seed = seed;
        const Umbrellas u = Build(MakeShape(shape, o).points);
        EXPECT_EQ(ComputeStats(u).boundary, 0u) << shape << " n " << n << " seed " << seed;
      }
    }
  }
}

// The vertices of a cylinder of radius 1 tessellated as CAD exporters do: `columns` vertices
// around each circle, `rows` circles 0.4 apart up the side (open at the bottom), a fillet of
// radius 0.05 at the top rim in four segments (four more circles only 0.02 apart across it, five
// times finer than around), and a cap fanned from its centre, its only inner vertex.
Points FilletedCylinder(int columns, int rows) {
  constexpr double kPitch = 0.4, kFillet = 0.05;
  Points pts;
  for (int i = 0; i < rows + 4; ++i) {
    const double phi = i < rows ? 0 : (i - rows + 1) * kPi / 8;
    const double radius = 1 - kFillet + kFillet * std::cos(phi);
    const double z = kPitch * std::min(i, rows - 1) + kFillet * std::sin(phi);
    for (int c = 0; c < columns; ++c) {
      const double a = 2 * kPi * c / columns;
      pts.emplace_back(radius * std::cos(a), radius * std::sin(a), z);
    }
  }
  pts.emplace_back(0, 0, kPitch * (rows - 1) + kFillet);
  return pts;
}

// Faces (p, a, b) that are fins (an angle at p below ω = 30°, a normal more than 60° from the
// umbrella's angle-weighted normal) in umbrellas of more than three vertices, where a or b is on
// no boundary of the umbrella: brute force over every face.
std::size_t RemovableFins(const Points& pts, const Umbrellas& u) {
  std::size_t fins = 0;
  for (std::size_t a = 0; a < u.num_umbrellas(); ++a) {
    const PointId p = u.owner[a];
    const std::uint32_t b = u.ring_begin[a], m = u.ring_begin[a + 1] - b;
    if (m <= 3) continue;
    auto vertex = [&](std::uint32_t j) { return pts[u.ring[b + j % m]] - pts[p]; };
    auto on_boundary = [&](std::uint32_t j) {
      return u.open[b + j % m] || u.open[b + (j + m - 1) % m];
    };
    const Eigen::Vector3d normal = AngleWeightedNormal(pts, u, a);
    if (normal.isZero()) continue;
    for (std::uint32_t j = 0; j < m; ++j) {
      if (u.open[b + j] || (on_boundary(j) && on_boundary(j + 1))) continue;
      fins += MakesFin(vertex(j), vertex(j + 1), normal);
    }
  }
  return fins;
}

TEST(UmbrellaTest, NoFinStandsOnAnUmbrella) {
  // Without pass 6: 82, 0 and 16 fins on the cube, 132, 2 and 9 on the CSG solid (uniform, blue
  // noise, anisotropic), 494 on the filleted cylinder.
  ForEachCreasedCloud([](const Points& pts, const std::string& name) {
    EXPECT_EQ(RemovableFins(pts, Build(pts)), 0u) << name;
  });
  const Points cylinder = FilletedCylinder(64, 8);
  EXPECT_EQ(RemovableFins(cylinder, Build(cylinder)), 0u) << "filleted cylinder";
}

// A low step tessellated as CAD exporters do, its flat faces with no inner vertex: the bottom
// face z = 0 (y < 0), a wall y = 0 of height h facing −y, the top face z = h (y > 0). Vertices
// 0.04 apart along the step's two creases (the top one shifted by `shift` along x), `far` apart
// along the faces' far edges at y = ∓w (offset by half a pitch). Rows: 0 bottom far edge, 1
// bottom crease, 2 top crease, 3 top far edge.
struct Step {
  Points points;
  std::vector<int> row;
};
Step LowStep(double w, double h, double far, double shift = 0) {
  Step s;
  auto line = [&](double y, double z, double pitch, double offset, int row) {
    for (double x = offset; x <= 1 + 1e-9; x += pitch) {
      s.points.emplace_back(x, y, z);
      s.row.push_back(row);
    }
  };
  line(-w, 0, far, far / 2, 0);
  line(0, 0, 0.04, 0, 1);
  line(0, h, 0.04, shift, 2);
  line(w, h, far, far / 2, 3);
  return s;
}

// Contour recall and precision at the two crease rows of `s` (away from the ends, which are
// corners), over 64 random eyes at distance 3: the faces are planar, so the truth is their facing.
struct StepScore {
  int tp = 0, fp = 0, fn = 0;
};
StepScore ScoreStepCreases(const Step& s, double h) {
  const Umbrellas u = Build(s.points);
  std::mt19937 rng(3);
  std::normal_distribution<double> normal;
  StepScore score;
  for (int e = 0; e < 64; ++e) {
    const Eigen::Vector3d eye =
        Eigen::Vector3d(0.5, 0, 0) +
        3 * Eigen::Vector3d(normal(rng), normal(rng), normal(rng)).normalized();
    // Facing of the planar faces from the eye: bottom and top face +z, the wall −y.
    const bool bottom = eye.z() > 0;
    const bool wall = eye.y() < 0;
    const bool top = eye.z() > h;
    for (PointId p = 0; p < s.points.size(); ++p) {
      const double x = s.points[p].x();
      if ((s.row[p] != 1 && s.row[p] != 2) || x < 0.2 || x > 0.8) continue;  // ends: corners
      const bool truth = s.row[p] == 1 ? bottom != wall : wall != top;
      const bool ours = IsSgsSilhouette(s.points, u, p, eye, BoundaryMode::kNone);
      score.tp += truth && ours;
      score.fp += !truth && ours;
      score.fn += truth && !ours;
    }
  }
  return score;
}

// A right-angle crease along the y axis sampled like the vertices of a CAD part: crease samples 1
// apart; on face z = 0 (x > 0) rows across the crease, samples 0.9 apart along x, rows 4 apart;
// on face x = 0 (z > 0) rows along the crease 4 apart, samples 2 apart. A crease sample's nearest
// neighbours (its crease and row neighbours, 0.9 and 1 away) make its Gabriel radius about 0.67,
// while its umbrella on x = 0 has faces reaching 4 along z, over the γ bound at that scale; at the
// scale of that face's own samples (their Gabriel radius is about 2) they are no boundary.
Points SparseCreaseFace() {
  Points pts;
  for (int j = -12; j <= 12; ++j) pts.emplace_back(0, j, 0);
  for (int k = -3; k <= 3; ++k)
    for (int i = 1; i <= 12; ++i) pts.emplace_back(0.9 * i, 4 * k, 0);
  for (int r = 1; r <= 3; ++r)
    for (int j = -6; j <= 6; ++j) pts.emplace_back(0, 2 * j, 4 * r);
  return pts;
}

TEST(UmbrellaTest, ACreaseSampleWhoseOtherFaceIsSampledSparselyGetsBothUmbrellas) {
  const Points pts = SparseCreaseFace();
  const Umbrellas u = Build(pts);
  // The crease samples away from the cloud's ends (the first 25 points): two umbrellas, one on
  // each face, and no boundary (at p's own scale alone, 6 of the 13 get one).
  int checked = 0;
  for (PointId p = 0; p < 25; ++p) {
    if (std::abs(pts[p].y()) > 6) continue;
    ++checked;
    EXPECT_EQ(u.umbrella_count[p], 2) << "crease sample y = " << pts[p].y();
    EXPECT_FALSE(u.flags[p] & kBoundary) << "crease sample y = " << pts[p].y();
    bool on_z0 = false, on_x0 = false;
    for (const Eigen::Vector3d& n : FaceNormals(pts, u, p)) {
      on_z0 = on_z0 || std::abs(n.z()) > 0.99;
      on_x0 = on_x0 || std::abs(n.x()) > 0.99;
    }
    EXPECT_TRUE(on_z0 && on_x0) << "crease sample y = " << pts[p].y();
  }
  EXPECT_EQ(checked, 13);
}

TEST(UmbrellaTest, BothFacesOfALowStepMeetAtItsCreases) {
  // A crease vertex sees its flat face only as a few far samples in its umbrella's open slot; no
  // neighbour has that face's plane. Its umbrellas must hold both faces, so that it is on the
  // contour generator exactly when they face differently. Without the open slot's plane (pass
  // 2): recall 0 on all but the second step, where the wall's samples reach the far edges.
  const struct {
    double w, h, far;
  } steps[] = {{0.1, 0.025, 0.05}, {0.1, 0.04, 0.06}, {0.08, 0.02, 0.04}, {0.15, 0.03, 0.06}};
  for (const auto& c : steps) {
    const StepScore s = ScoreStepCreases(LowStep(c.w, c.h, c.far), c.h);
    const std::string name = "w " + std::to_string(c.w) + ", h " + std::to_string(c.h);
    ASSERT_GT(s.tp + s.fn, 0) << name;
    EXPECT_GE(s.tp, 0.95 * (s.tp + s.fn)) << name;
    EXPECT_GE(s.tp, 0.95 * (s.tp + s.fp)) << name;
  }
}

TEST(UmbrellaTest, BothFacesOfATallStepMeetAtItsCreases) {
  // The wall is taller than the k nearest neighbours reach along the crease rows (8 pitches of
  // 0.04 either way), so a crease vertex sees nothing in its open slot among them, and the other
  // crease only among its 4k nearest (pass 2's reach). Without the reach: recall 0 on all four
  // steps; with it but the wall fitted to every far sample, whose plane then takes in the face
  // beyond the far crease: 10, 31, 2 and 6 of the 32 tested crease vertices kept one umbrella.
  const struct {
    double w, h, far, shift;
  } steps[] = {
      {0.1, 0.4, 0.05, 0}, {0.1, 0.4, 0.05, 0.02}, {0.08, 0.5, 0.04, 0}, {0.15, 0.35, 0.06, 0.01}};
  for (const auto& c : steps) {
    const StepScore s = ScoreStepCreases(LowStep(c.w, c.h, c.far, c.shift), c.h);
    const std::string name = "w " + std::to_string(c.w) + ", h " + std::to_string(c.h) +
                             ", shift " + std::to_string(c.shift);
    ASSERT_GT(s.tp + s.fn, 0) << name;
    EXPECT_GE(s.tp, 0.95 * (s.tp + s.fn)) << name;
    EXPECT_GE(s.tp, 0.95 * (s.tp + s.fp)) << name;
  }
}

// The side of a unit cylinder tessellated in rows, as CAD exporters and scanners lay vertices
// out: `rows` circles `gap` apart along z, the even ones with `dense` vertices, the odd ones with
// `sparse`, every fourth turned by half a step. Along a circle the vertices are far closer than
// across, so a vertex's 16 nearest neighbours lie on its own circle, or nearly so.
Points CylinderRows(int dense, int sparse, double gap, int rows) {
  Points pts;
  for (int r = 0; r < rows; ++r) {
    const int m = r % 2 ? sparse : dense;
    for (int c = 0; c < m; ++c) {
      const double a = 2 * kPi * (c + 0.5 * (r % 4 == 3)) / m;
      pts.emplace_back(std::cos(a), std::sin(a), gap * r);
    }
  }
  return pts;
}

TEST(UmbrellaTest, RowsOfVerticesCloseIntoOneSheet) {
  // Every vertex two circles or more from the ends has one complete umbrella, no boundary and
  // the radial normal. Without Q_2k on elongated neighbourhoods (pass 1b): 0 of 1024, 164 of
  // 640 and 116 of 864 such vertices had a complete umbrella, the others were boundaries with
  // normals up to 90° off.
  const struct {
    int dense, sparse;
    double gap;
  } layouts[] = {{128, 128, 0.45}, {128, 32, 0.4}, {192, 24, 0.4}};
  constexpr int kRows = 12;
  for (const auto& c : layouts) {
    const Points pts = CylinderRows(c.dense, c.sparse, c.gap, kRows);
    const Umbrellas u = Build(pts);
    const std::string name = std::to_string(c.dense) + "/" + std::to_string(c.sparse);
    int inner = 0, complete = 0, boundary = 0;
    double worst = 0;
    for (PointId p = 0; p < pts.size(); ++p) {
      const int row = static_cast<int>(std::lround(pts[p].z() / c.gap));
      if (row < 2 || row >= kRows - 2) continue;
      ++inner;
      complete += u.umbrella_count[p] == 1 && u.IsComplete(u.first_umbrella[p]);
      boundary += (u.flags[p] & kBoundary) != 0;
      const Eigen::Vector3d radial(pts[p].x(), pts[p].y(), 0);
      const double cos = std::abs(u.normals[p].cast<double>().dot(radial.normalized()));
      worst = std::max(worst, std::acos(std::min(1.0, cos)) * 180 / kPi);
    }
    EXPECT_EQ(complete, inner) << name;
    EXPECT_EQ(boundary, 0) << name;
    EXPECT_LT(worst, 2.0) << name;
  }
}

}  // namespace
}  // namespace ptsil
