// The synthetic shapes against their analytic definitions: every sample on its patches, normals
// orthogonal to them, counts, spacing, determinism, and the boundary truth against an exact
// Voronoi computation.

#include "ptsil/synthetic.h"

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <Eigen/Geometry>

#include "ptsil/error.h"

namespace ptsil {
namespace {

using Eigen::Vector3d;
constexpr double kPiD = 3.14159265358979323846;

// One smooth patch, written independently of the generator from the shapes' documented
// definitions: an implicit function (zero on the patch), its gradient, and the patch's extent.
struct PatchDef {
  std::function<double(const Vector3d&)> f;
  std::function<Vector3d(const Vector3d&)> grad;
  std::function<bool(const Vector3d&)> inside;  // with a small tolerance
};

constexpr double kEps = 1e-9;

PatchDef Plane(int axis, double value, std::function<bool(const Vector3d&)> inside) {
  return {[=](const Vector3d& p) { return p[axis] - value; },
          [=](const Vector3d&) {
            Vector3d g = Vector3d::Zero();
            g[axis] = 1;
            return g;
          },
          inside};
}

bool InBox(const Vector3d& p, const Vector3d& lo, const Vector3d& hi) {
  return (p.array() >= lo.array() - kEps).all() && (p.array() <= hi.array() + kEps).all();
}

PatchDef UnitSphere(std::function<bool(const Vector3d&)> inside) {
  return {[](const Vector3d& p) { return p.squaredNorm() - 1; },
          [](const Vector3d& p) { return Vector3d(2 * p); }, inside};
}

// Sheet 0 is [0,1]², sheet 1 is [0.1,0.9]² at height gap.
constexpr double kSheetInset = 0.1;
double TwoSheetsGap(std::size_t n) {
  const double area = 1 + (1 - 2 * kSheetInset) * (1 - 2 * kSheetInset);
  return 0.75 * std::sqrt(16.0 / (kPiD * (n / area)));
}
double FingersGap(std::size_t n) {
  const double area = 2 * kPiD * 0.25 * 1.5 + 4 * kPiD * 0.25 * 0.25;
  return 0.75 * std::sqrt(16.0 / (kPiD * (n / (3 * area))));
}

// The CSG solid as documented in synthetic.cc: box [-1,1]x[-1,1]x[0,0.8], groove along x
// (axis y = -0.4, z = 0.8, radius 0.3), frustum on top (axis (0.2, 0.45), radius 0.4 at z = 0.8
// to 0.2 at z = 1.2) closed by a disk.
std::vector<PatchDef> CsgPatches() {
  auto notch = [](const Vector3d& p) { return std::hypot(p.y() + 0.4, p.z() - 0.8) < 0.3 - kEps; };
  auto cone_r = [](const Vector3d& p) { return std::hypot(p.x() - 0.2, p.y() - 0.45); };
  std::vector<PatchDef> v;
  v.push_back(Plane(2, 0, [](const Vector3d& p) { return InBox(p, {-1, -1, 0}, {1, 1, 0}); }));
  for (double x : {-1.0, 1.0}) {
    v.push_back(Plane(0, x, [=](const Vector3d& p) {
      return InBox(p, {x, -1, 0}, {x, 1, 0.8}) && !notch(p);
    }));
  }
  for (double y : {-1.0, 1.0}) {
    v.push_back(Plane(1, y, [=](const Vector3d& p) { return InBox(p, {-1, y, 0}, {1, y, 0.8}); }));
  }
  v.push_back(Plane(2, 0.8, [](const Vector3d& p) {
    return InBox(p, {-1, -1, 0.8}, {1, -0.7, 0.8});
  }));
  v.push_back(Plane(2, 0.8, [=](const Vector3d& p) {
    return InBox(p, {-1, -0.1, 0.8}, {1, 1, 0.8}) && cone_r(p) >= 0.4 - kEps;
  }));
  v.push_back(
      {[](const Vector3d& p) { return std::pow(p.y() + 0.4, 2) + std::pow(p.z() - 0.8, 2) - 0.09; },
       [](const Vector3d& p) { return Vector3d(0, 2 * (p.y() + 0.4), 2 * (p.z() - 0.8)); },
       [](const Vector3d& p) {
         return InBox(p, {-1, -0.7, 0.5}, {1, -0.1, 0.8});
       }});
  v.push_back({[=](const Vector3d& p) { return cone_r(p) + 0.5 * (p.z() - 0.8) - 0.4; },
               [=](const Vector3d& p) {
                 const double r = cone_r(p);
                 return Vector3d((p.x() - 0.2) / r, (p.y() - 0.45) / r, 0.5);
               },
               [](const Vector3d& p) { return p.z() >= 0.8 - kEps && p.z() <= 1.2 + kEps; }});
  v.push_back(Plane(2, 1.2, [=](const Vector3d& p) { return cone_r(p) <= 0.2 + kEps; }));
  return v;
}

std::vector<PatchDef> PatchesOf(const std::string& name, std::size_t n) {
  if (name == "sphere") return {UnitSphere([](const Vector3d&) { return true; })};
  if (name == "hemisphere") {
    return {UnitSphere([](const Vector3d& p) { return p.z() >= -kEps; })};
  }
  if (name == "torus") {
    return {{[](const Vector3d& p) {
               return std::pow(std::hypot(p.x(), p.y()) - 1.0, 2) + p.z() * p.z() - 0.35 * 0.35;
             },
             [](const Vector3d& p) {
               const double rho = std::hypot(p.x(), p.y());
               const double s = 2 * (rho - 1.0) / rho;
               return Vector3d(s * p.x(), s * p.y(), 2 * p.z());
             },
             [](const Vector3d&) { return true; }}};
  }
  if (name == "disk") {
    return {Plane(2, 0, [](const Vector3d& p) { return std::hypot(p.x(), p.y()) <= 1 + kEps; })};
  }
  if (name == "saddle") {
    return {{[](const Vector3d& p) { return p.z() - p.x() * p.x() + p.y() * p.y(); },
             [](const Vector3d& p) { return Vector3d(-2 * p.x(), 2 * p.y(), 1); },
             [](const Vector3d& p) {
               return std::abs(p.x()) <= 1 + kEps && std::abs(p.y()) <= 1 + kEps;
             }}};
  }
  if (name == "cube") {
    std::vector<PatchDef> v;
    for (int axis = 0; axis < 3; ++axis) {
      for (double sign : {-1.0, 1.0}) {
        v.push_back(Plane(axis, sign, [](const Vector3d& p) {
          return InBox(p, Vector3d::Constant(-1), Vector3d::Constant(1));
        }));
      }
    }
    return v;
  }
  if (name == "csg" || name == "demo") return CsgPatches();
  if (name == "two_sheets") {
    const double gap = TwoSheetsGap(n);
    std::vector<PatchDef> v;
    for (double z : {0.0, gap}) {
      const double lo = z > 0 ? kSheetInset : 0, hi = 1 - lo;
      v.push_back(Plane(2, z, [=](const Vector3d& p) {
        return InBox(p, {lo, lo, z}, {hi, hi, z});
      }));
    }
    return v;
  }
  if (name == "fingers") {
    const double gap = FingersGap(n);
    std::vector<PatchDef> v;
    for (int f = 0; f < 3; ++f) {
      const double cx = (f - 1) * (0.5 + gap);
      auto axis_point = [=](const Vector3d& p) {
        return Vector3d(cx, 0, std::clamp(p.z(), -0.75, 0.75));
      };
      v.push_back({[=](const Vector3d& p) { return (p - axis_point(p)).norm() - 0.25; },
                   [=](const Vector3d& p) { return Vector3d(p - axis_point(p)); },
                   [](const Vector3d&) { return true; }});
    }
    return v;
  }
  ADD_FAILURE() << "no patch definitions for " << name;
  return {};
}

SyntheticOptions Options(std::size_t n, Sampling sampling, std::uint64_t seed = 7) {
  SyntheticOptions o;
  o.n = n;
  o.sampling = sampling;
  o.seed = seed;
  return o;
}

const char* SamplingName(Sampling s) { return s == Sampling::kUniform ? "uniform" : "blue"; }

// Brute-force nearest-neighbour distances.
std::vector<double> NearestDistances(const Points& p) {
  std::vector<double> d(p.size(), std::numeric_limits<double>::infinity());
  for (std::size_t i = 0; i < p.size(); ++i) {
    for (std::size_t j = i + 1; j < p.size(); ++j) {
      const double dij = (p[i] - p[j]).norm();
      d[i] = std::min(d[i], dij);
      d[j] = std::min(d[j], dij);
    }
  }
  return d;
}

int PopCount(std::uint32_t m) {
  int c = 0;
  for (; m; m &= m - 1) ++c;
  return c;
}

class AllShapes : public ::testing::TestWithParam<std::tuple<std::string, Sampling>> {};

TEST_P(AllShapes, SamplesLieOnTheirPatchesWithOrthogonalUnitNormals) {
  const auto& [name, sampling] = GetParam();
  const std::size_t n = 2000;
  const SyntheticCloud c = MakeShape(name, Options(n, sampling));
  EXPECT_EQ(c.name, name);
  ASSERT_EQ(c.points.size(), n);  // exact for both samplings
  ASSERT_EQ(c.normals.size(), n);
  ASSERT_EQ(c.patches.size(), n);
  ASSERT_EQ(c.boundary.size(), n);
  ASSERT_EQ(c.component.size(), n);
  const bool open = name == "disk" || name == "saddle" || name == "hemisphere" ||
                    name == "two_sheets" || name == "demo";
  const auto marked = std::count(c.boundary.begin(), c.boundary.end(), 1);
  if (open) {
    EXPECT_GT(marked, 0);
  } else {
    EXPECT_EQ(marked, 0);
  }
  const std::vector<PatchDef> patches = PatchesOf(name, n);
  int failures = 0;
  for (std::size_t i = 0; i < n && failures < 10; ++i) {
    const Vector3d& p = c.points[i];
    const std::uint32_t mask = c.patches[i];
    bool ok = mask != 0 && (mask >> patches.size()) == 0;
    int lowest = -1;
    for (std::size_t k = 0; ok && k < patches.size(); ++k) {
      if (!(mask & (1u << k))) continue;
      if (lowest < 0) lowest = static_cast<int>(k);
      ok = std::abs(patches[k].f(p)) < 1e-9 && patches[k].inside(p);
    }
    if (ok) {
      const Vector3d g = patches[lowest].grad(p).normalized();
      ok = std::abs(c.normals[i].norm() - 1) < 1e-12 && g.cross(c.normals[i]).norm() < 1e-9;
    }
    if (!ok) {
      ++failures;
      ADD_FAILURE() << name << " sample " << i << " at " << p.transpose() << " mask " << mask
                    << " normal " << c.normals[i].transpose();
    }
  }
}

TEST_P(AllShapes, SpacingIsTheMeanNearestNeighbourDistance) {
  const auto& [name, sampling] = GetParam();
  const SyntheticCloud c = MakeShape(name, Options(1500, sampling));
  const std::vector<double> d = NearestDistances(c.points);
  double mean = 0;
  for (double x : d) mean += x / d.size();
  EXPECT_NEAR(c.spacing, mean, 1e-9 * mean);
}

TEST_P(AllShapes, SameSeedSameCloudOtherSeedOtherCloud) {
  const auto& [name, sampling] = GetParam();
  const SyntheticCloud a = MakeShape(name, Options(1000, sampling, 3));
  const SyntheticCloud b = MakeShape(name, Options(1000, sampling, 3));
  const SyntheticCloud other = MakeShape(name, Options(1000, sampling, 4));
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(a.normals, b.normals);
  EXPECT_EQ(a.patches, b.patches);
  EXPECT_EQ(a.boundary, b.boundary);
  EXPECT_EQ(a.component, b.component);
  EXPECT_NE(a.points, other.points);
}

INSTANTIATE_TEST_SUITE_P(Synthetic, AllShapes,
                         ::testing::Combine(::testing::ValuesIn(ShapeNames()),
                                            ::testing::Values(Sampling::kUniform,
                                                              Sampling::kBlueNoise)),
                         [](const auto& info) {
                           return std::get<0>(info.param) + "_" +
                                  SamplingName(std::get<1>(info.param));
                         });

TEST(Synthetic, BlueNoiseKeepsAMinimumSpacingThatUniformDoesNot) {
  for (const char* name : {"sphere", "torus", "saddle", "cube", "csg", "fingers"}) {
    const SyntheticCloud blue = MakeShape(name, Options(2000, Sampling::kBlueNoise));
    const SyntheticCloud uniform = MakeShape(name, Options(2000, Sampling::kUniform));
    const std::vector<double> db = NearestDistances(blue.points);
    const std::vector<double> du = NearestDistances(uniform.points);
    const double min_blue = *std::min_element(db.begin(), db.end());
    const double min_uniform = *std::min_element(du.begin(), du.end());
    EXPECT_GE(min_blue, 0.75 * blue.spacing) << name;
    EXPECT_LT(min_uniform, 0.1 * uniform.spacing) << name;
    // Same density: the mean spacings agree within the packing difference.
    EXPECT_GT(blue.spacing, uniform.spacing) << name;
    EXPECT_LT(blue.spacing, 2.0 * uniform.spacing) << name;
  }
}

TEST(Synthetic, FeatureCurvesAndCornersAreSampled) {
  for (Sampling sampling : {Sampling::kUniform, Sampling::kBlueNoise}) {
    const std::size_t n = 6000;
    const SyntheticCloud cube = MakeCube(Options(n, sampling));
    int edge = 0, corner = 0;
    for (std::uint32_t m : cube.patches) {
      edge += PopCount(m) == 2;
      corner += PopCount(m) == 3;
    }
    EXPECT_EQ(corner, 8);
    // 12 edges of length 2 at the linear density 1 / sqrt(area / n), corners excluded.
    const double h = std::sqrt(24.0 / n);
    EXPECT_NEAR(edge, 12 * (2 / h - 1), 12) << SamplingName(sampling);

    const SyntheticCloud csg = MakeCsgSolid(Options(n, sampling));
    corner = edge = 0;
    for (std::uint32_t m : csg.patches) {
      edge += PopCount(m) == 2;
      corner += PopCount(m) == 3;
    }
    EXPECT_EQ(corner, 12);
    EXPECT_GT(edge, 100);
    // Every documented edge is sampled: each pair of adjacent patches shares samples.
    const std::vector<std::uint32_t> pairs = {
        1u << 0 | 1u << 1, 1u << 1 | 1u << 3, 1u << 1 | 1u << 5, 1u << 1 | 1u << 6,
        1u << 1 | 1u << 7, 1u << 2 | 1u << 7, 1u << 5 | 1u << 7, 1u << 6 | 1u << 7,
        1u << 6 | 1u << 8, 1u << 8 | 1u << 9, 1u << 4 | 1u << 6, 1u << 3 | 1u << 5};
    for (std::uint32_t pair : pairs) {
      EXPECT_GT(std::count(csg.patches.begin(), csg.patches.end(), pair), 3) << pair;
    }
  }
}

TEST(Synthetic, BlueNoiseKeepsSurfaceSamplesOffTheCurves) {
  const SyntheticCloud c = MakeCube(Options(4000, Sampling::kBlueNoise));
  double closest = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    if (PopCount(c.patches[i]) != 1) continue;
    // Distance to the cube's edges: the second largest |coordinate| gap to 1.
    Vector3d a = c.points[i].cwiseAbs();
    std::sort(a.data(), a.data() + 3);
    closest = std::min(closest, std::hypot(1 - a[1], 1 - a[2]));
  }
  EXPECT_GT(closest, 0.4 * c.spacing);
}

TEST(Synthetic, ComponentsSeparateSheetsAndFingers) {
  const SyntheticCloud sheets = MakeTwoSheets(Options(4000, Sampling::kBlueNoise));
  const double gap = TwoSheetsGap(4000);
  int per[2] = {0, 0};
  for (std::size_t i = 0; i < sheets.points.size(); ++i) {
    ASSERT_LT(sheets.component[i], 2);
    ++per[sheets.component[i]];
    EXPECT_EQ(sheets.points[i].z(), sheets.component[i] ? gap : 0.0);
  }
  // Samples split by area: 1 and 0.64.
  EXPECT_NEAR(per[1] / static_cast<double>(per[0]), 0.64, 0.05);
  // The gap is below the 16-NN radius (the sheets are closer than the kNN neighbourhoods) and
  // above the sample spacing.
  EXPECT_LT(gap, 2.3 * sheets.spacing);
  EXPECT_GT(gap, 1.2 * sheets.spacing);
  const SyntheticCloud fingers = MakeFingers(Options(4000, Sampling::kBlueNoise));
  for (std::size_t i = 0; i < fingers.points.size(); ++i) {
    ASSERT_LT(fingers.component[i], 3);
    EXPECT_EQ(fingers.patches[i], 1u << fingers.component[i]);
  }
}

// The exact set of disk samples whose (planar) Voronoi cell meets the unit circle, with the arc
// length of the meeting: each other sample j forbids the open arc where it is strictly closer.
std::vector<double> ExactBoundaryArcs(const Points& p) {
  std::vector<double> arc(p.size(), 0.0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    std::vector<std::pair<double, double>> forbidden;  // [a, b) within [0, 2π)
    bool empty = false;
    for (std::size_t j = 0; j < p.size() && !empty; ++j) {
      if (j == i) continue;
      // c on the circle is strictly closer to j when (pj - pi)·c > (|pj|² - |pi|²) / 2.
      const Eigen::Vector2d v(p[j].x() - p[i].x(), p[j].y() - p[i].y());
      const double d = 0.5 * (p[j].head<2>().squaredNorm() - p[i].head<2>().squaredNorm());
      const double a = v.norm();
      if (d >= a) continue;
      if (d < -a) {
        empty = true;
        break;
      }
      const double alpha = std::atan2(v.y(), v.x()), beta = std::acos(d / a);
      double lo = std::fmod(alpha - beta + 4 * kPiD, 2 * kPiD), hi = lo + 2 * beta;
      if (hi > 2 * kPiD) {
        forbidden.push_back({lo, 2 * kPiD});
        forbidden.push_back({0, hi - 2 * kPiD});
      } else {
        forbidden.push_back({lo, hi});
      }
    }
    if (empty) continue;
    std::sort(forbidden.begin(), forbidden.end());
    double covered_to = 0, free = 0;
    for (const auto& [lo, hi] : forbidden) {
      if (lo > covered_to) free += lo - covered_to;
      covered_to = std::max(covered_to, hi);
    }
    free += std::max(0.0, 2 * kPiD - covered_to);
    arc[i] = free;  // radius 1: angle = arc length
  }
  return arc;
}

TEST(Synthetic, DiskBoundaryTruthMatchesTheExactVoronoiCells) {
  for (Sampling sampling : {Sampling::kUniform, Sampling::kBlueNoise}) {
    const SyntheticCloud c = MakeDisk(Options(400, sampling, 11));
    const std::vector<double> arc = ExactBoundaryArcs(c.points);
    const double h = std::sqrt(kPiD / 400);
    int truth = 0;
    for (std::size_t i = 0; i < c.points.size(); ++i) {
      // Marked: some circle point has i as its nearest sample. Not marked: the cell meets the
      // circle in less than the dense sampling step h / 20.
      if (c.boundary[i]) {
        EXPECT_GT(arc[i], 0.0) << SamplingName(sampling) << " sample " << i;
        ++truth;
      } else {
        EXPECT_LT(arc[i], h / 20) << SamplingName(sampling) << " sample " << i;
      }
    }
    // The circle's own samples (about 2π / h) and a few surface neighbours.
    EXPECT_GE(truth, 2 * kPiD / h - 2);
    EXPECT_LE(truth, 3 * 2 * kPiD / h);
  }
}

TEST(Synthetic, DemoSolidHasAnOpenRim) {
  const SyntheticCloud c = MakeDemoSolid(Options(5000, Sampling::kBlueNoise));
  int boundary = 0;
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    if (!c.boundary[i]) continue;
    ++boundary;
    EXPECT_LT(c.points[i].z(), 2 * c.spacing) << i;  // the rim is the bottom rectangle z = 0
    EXPECT_EQ(c.patches[i] & 1u, 0u);                // no bottom face
  }
  // Rim length 8 at the linear density.
  EXPECT_GE(boundary, 8 / c.spacing * 0.8);
  const SyntheticCloud closed = MakeCsgSolid(Options(5000, Sampling::kBlueNoise));
  EXPECT_EQ(std::count(closed.boundary.begin(), closed.boundary.end(), 1), 0);
}

TEST(Synthetic, BadArgumentsAreNamed) {
  try {
    MakeShape("teapot", Options(1000, Sampling::kUniform));
    FAIL() << "no error for an unknown shape";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("teapot"), std::string::npos) << e.what();
  }
  try {
    MakeCube(Options(10, Sampling::kBlueNoise));
    FAIL() << "no error for n = 10";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("n = 10"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace ptsil
