// The synthetic shapes against their analytic definitions: every sample on its patches, normals
// orthogonal to them, counts, spacing, determinism, and the boundary truth against an exact
// Voronoi computation; the samplings against what they promise (density ratio, anisotropy,
// noise), and uniform and blue-noise clouds against their values before the other samplings
// existed.

#include "ptsil/synthetic.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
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

SyntheticOptions Options(std::size_t n, Sampling sampling, std::uint64_t seed = 7,
                         double noise = 0) {
  SyntheticOptions o;
  o.n = n;
  o.sampling = sampling;
  o.seed = seed;
  o.noise = noise;
  return o;
}

const Sampling kAllSamplings[] = {Sampling::kUniform, Sampling::kBlueNoise,
                                  Sampling::kDensityGradient, Sampling::kAnisotropic};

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
  ASSERT_EQ(c.points.size(), n);  // exact for every sampling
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
  const SyntheticCloud a = MakeShape(name, Options(1500, sampling, 3));
  const SyntheticCloud b = MakeShape(name, Options(1500, sampling, 3));
  const SyntheticCloud other = MakeShape(name, Options(1500, sampling, 4));
  EXPECT_EQ(a.points, b.points);
  EXPECT_EQ(a.normals, b.normals);
  EXPECT_EQ(a.patches, b.patches);
  EXPECT_EQ(a.boundary, b.boundary);
  EXPECT_EQ(a.component, b.component);
  EXPECT_NE(a.points, other.points);
}

INSTANTIATE_TEST_SUITE_P(Synthetic, AllShapes,
                         ::testing::Combine(::testing::ValuesIn(ShapeNames()),
                                            ::testing::ValuesIn(kAllSamplings)),
                         [](const auto& info) {
                           return std::get<0>(info.param) + "_" +
                                  SamplingShortName(std::get<1>(info.param));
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

// The cube's relative density under kDensityGradient at x: (1 + 3 s) / 2.5, s = (x + 1) / 2
// (2.5 is the mean of 1 + 3 s over the cube's surface).
double CubeGradient(double x) { return (1 + 3 * (x + 1) / 2) / 2.5; }

// The number of samples on the open segment a-b at the linear density sqrt(w(p)) / h.
double SegmentSamples(const Vector3d& a, const Vector3d& b, double h, bool gradient) {
  const int steps = 1000;
  double length = 0;
  for (int k = 0; k < steps; ++k) {
    const Vector3d p = a + (k + 0.5) / steps * (b - a);
    length += (b - a).norm() / steps * (gradient ? std::sqrt(CubeGradient(p.x())) : 1.0);
  }
  return length / h - 1;
}

TEST(Synthetic, FeatureCurvesAndCornersAreSampled) {
  for (Sampling sampling : kAllSamplings) {
    const std::size_t n = 6000;
    const SyntheticCloud cube = MakeCube(Options(n, sampling));
    int edge = 0, corner = 0;
    for (std::uint32_t m : cube.patches) {
      edge += PopCount(m) == 2;
      corner += PopCount(m) == 3;
    }
    EXPECT_EQ(corner, 8);
    // 12 edges of length 2 at the linear density 1 / sqrt(area / n), corners excluded; twice that
    // along the rows of kAnisotropic, sqrt(relative density) times that for kDensityGradient.
    const double h = std::sqrt(24.0 / n) / (sampling == Sampling::kAnisotropic ? 2 : 1);
    double expected = 0;
    for (int axis = 0; axis < 3; ++axis) {
      for (double b : {-1.0, 1.0}) {
        for (double c : {-1.0, 1.0}) {
          Vector3d from, to;
          from[axis] = -1;
          to[axis] = 1;
          from[(axis + 1) % 3] = to[(axis + 1) % 3] = b;
          from[(axis + 2) % 3] = to[(axis + 2) % 3] = c;
          expected += SegmentSamples(from, to, h, sampling == Sampling::kDensityGradient);
        }
      }
    }
    EXPECT_NEAR(edge, expected, 12) << SamplingShortName(sampling);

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
    // (The shortest, the 0.3-long edge between x = -1 and the top strip, lies at the sparse end
    // of kDensityGradient, where the spacing is 1.6 h.)
    const int fewest = sampling == Sampling::kDensityGradient ? 2 : 3;
    for (std::uint32_t pair : pairs) {
      EXPECT_GT(std::count(csg.patches.begin(), csg.patches.end(), pair), fewest)
          << pair << " " << SamplingShortName(sampling);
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
  for (Sampling sampling : kAllSamplings) {
    const SyntheticCloud c = MakeDisk(Options(400, sampling, 11));
    const std::vector<double> arc = ExactBoundaryArcs(c.points);
    // The circle's spacing: h, half of it along the rows of kAnisotropic.
    const double h = std::sqrt(kPiD / 400) / (sampling == Sampling::kAnisotropic ? 2 : 1);
    // The dense sampling step: a twentieth of the circle's spacing, which kDensityGradient
    // stretches up to sqrt(2.5) h at the sparse end (relative density 1 / 2.5).
    const double step = h / 20 * (sampling == Sampling::kDensityGradient ? std::sqrt(2.5) : 1.0);
    int truth = 0;
    for (std::size_t i = 0; i < c.points.size(); ++i) {
      // Marked: some circle point has i as its nearest sample. Not marked: the cell meets the
      // circle in less than the dense sampling step.
      if (c.boundary[i]) {
        EXPECT_GT(arc[i], 0.0) << SamplingShortName(sampling) << " sample " << i;
        ++truth;
      } else {
        EXPECT_LT(arc[i], step) << SamplingShortName(sampling) << " sample " << i;
      }
    }
    // The circle's own samples (about 2π / h) and a few surface neighbours.
    // (Under kDensityGradient the circle's mean linear density is a little lower: the mean of
    // sqrt(density) along it, about 0.98 of the disk's.)
    const double fewer = sampling == Sampling::kDensityGradient ? 0.95 : 1.0;
    EXPECT_GE(truth, fewer * 2 * kPiD / h - 2);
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

TEST(Synthetic, BadNoiseAndSamplingAreNamed) {
  for (double noise : {-0.1, 1.5, std::numeric_limits<double>::quiet_NaN(),
                       std::numeric_limits<double>::infinity()}) {
    try {
      MakeTorus(Options(1000, Sampling::kBlueNoise, 7, noise));
      FAIL() << "no error for noise = " << noise;
    } catch (const Error& e) {
      EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
      EXPECT_NE(std::string(e.what()).find("torus"), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("noise"), std::string::npos) << e.what();
    }
  }
  try {
    MakeCube(Options(1000, static_cast<Sampling>(42)));
    FAIL() << "no error for an unknown sampling";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("cube"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("sampling"), std::string::npos) << e.what();
  }
}

TEST(Synthetic, SamplingNamesRoundTrip) {
  for (Sampling s : kAllSamplings) EXPECT_EQ(ParseSampling(SamplingShortName(s)), s);
  EXPECT_STREQ(SamplingShortName(Sampling::kDensityGradient), "gradient");
  EXPECT_STREQ(SamplingShortName(Sampling::kAnisotropic), "aniso");
  try {
    ParseSampling("poisson");
    FAIL() << "no error for an unknown sampling name";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("poisson"), std::string::npos) << e.what();
  }
}

TEST(Synthetic, EverySamplingGivesExactlyN) {
  for (const std::string& name : ShapeNames()) {
    for (Sampling s : {Sampling::kDensityGradient, Sampling::kAnisotropic}) {
      for (std::size_t n : {1777, 3001, 7777}) {
        EXPECT_EQ(MakeShape(name, Options(n, s, 5)).points.size(), n)
            << name << " " << SamplingShortName(s);
      }
      EXPECT_EQ(MakeShape(name, Options(2500, s, 5, 0.1)).points.size(), 2500u) << name;
    }
  }
}

// FNV-1a over the bytes (least significant first) of 64-bit words.
class Fnv {
 public:
  void Word(std::uint64_t v) {
    for (int k = 0; k < 8; ++k) hash_ = (hash_ ^ std::uint8_t(v >> (8 * k))) * 1099511628211ull;
  }
  void Double(double d) {
    std::uint64_t v;
    std::memcpy(&v, &d, sizeof v);
    Word(v);
  }
  void Byte(std::uint8_t b) { hash_ = (hash_ ^ b) * 1099511628211ull; }
  std::uint64_t hash() const { return hash_; }

 private:
  std::uint64_t hash_ = 14695981039346656037ull;
};

std::uint64_t HashFirst100(const SyntheticCloud& c) {
  Fnv f;
  for (std::size_t i = 0; i < 100; ++i) {
    for (int a = 0; a < 3; ++a) f.Double(c.points[i][a]);
  }
  return f.hash();
}

std::uint64_t HashWhole(const SyntheticCloud& c) {
  Fnv f;
  for (std::size_t i = 0; i < c.points.size(); ++i) {
    for (int a = 0; a < 3; ++a) f.Double(c.points[i][a]);
    for (int a = 0; a < 3; ++a) f.Double(c.normals[i][a]);
    f.Word(c.patches[i]);
    f.Byte(c.boundary[i]);
    f.Byte(c.component[i]);
  }
  f.Double(c.spacing);
  return f.hash();
}

// The figures the README and earlier measurements quote were taken on these uniform and
// blue-noise clouds, so they must stay bit for bit: the hashes below (n = 1000, seed 7) were
// computed by the generator before the density-gradient and anisotropic samplings and the noise
// option were added.
TEST(Synthetic, UniformAndBlueNoiseCloudsAreUnchanged) {
  struct Recorded {
    const char* shape;
    Sampling sampling;
    std::uint64_t first100;  // the first 100 points
    std::uint64_t whole;     // every point, normal, patch mask, flag, component and the spacing
  };
  const Recorded recorded[] = {
      {"sphere", Sampling::kUniform, 0xbcf84db9c8ce0d8aull, 0x9d3bf464345cd529ull},
      {"sphere", Sampling::kBlueNoise, 0x38239093963a8172ull, 0x6827b2b9732969a6ull},
      {"torus", Sampling::kUniform, 0xebe3171a760394fbull, 0x9b15de2f4d037fd7ull},
      {"torus", Sampling::kBlueNoise, 0xe79944fb86c6fb28ull, 0xde63917e5b926339ull},
      {"disk", Sampling::kUniform, 0xe775eb9629cf1377ull, 0xde18989cdfa8aae6ull},
      {"disk", Sampling::kBlueNoise, 0x75c2f941386464c4ull, 0x74a3d36e5e8ca57bull},
      {"saddle", Sampling::kUniform, 0x96948a53e27271aeull, 0x66738210b57274efull},
      {"saddle", Sampling::kBlueNoise, 0xfd7fb031e4f16576ull, 0xce9797f5c6894be9ull},
      {"hemisphere", Sampling::kUniform, 0x04ade43df1e231ddull, 0x5171ea6174415cfbull},
      {"hemisphere", Sampling::kBlueNoise, 0x048b41e5fbdbdb70ull, 0xd0f8e1f011116a09ull},
      {"cube", Sampling::kUniform, 0x00f244b0a8a686c4ull, 0xedef440c1fd5ed6bull},
      {"cube", Sampling::kBlueNoise, 0xf49aa3d23c5f0c67ull, 0x0be9922cafa9a1a6ull},
      {"csg", Sampling::kUniform, 0xb9c2c1a79d1d2a74ull, 0x90df6159f703881full},
      {"csg", Sampling::kBlueNoise, 0x4493da3c52ce52ddull, 0x098f12ce7262246cull},
      {"two_sheets", Sampling::kUniform, 0x3157a0e10c8ff9edull, 0x395c7a1e9a4a02d6ull},
      {"two_sheets", Sampling::kBlueNoise, 0x089dfa08099dec8cull, 0xe71d12f5204712b0ull},
      {"fingers", Sampling::kUniform, 0xcf0f0598a6aaf013ull, 0x0445ce6b4433fd3aull},
      {"fingers", Sampling::kBlueNoise, 0x3212f23ab7b29a35ull, 0x1482885e65bc93d7ull},
      {"demo", Sampling::kUniform, 0x9fc4bf1ac11a7c1bull, 0x8c35c15df720893full},
      {"demo", Sampling::kBlueNoise, 0xc4919b684ae8633aull, 0x8ac15bc010b6ef6full},
  };
  for (const Recorded& r : recorded) {
    const SyntheticCloud c = MakeShape(r.shape, Options(1000, r.sampling));
    EXPECT_EQ(HashFirst100(c), r.first100) << r.shape << " " << SamplingShortName(r.sampling);
    EXPECT_EQ(HashWhole(c), r.whole) << r.shape << " " << SamplingShortName(r.sampling);
  }
}

// Brute-force distance from p[i] to its nearest other sample.
double NearestDistance(const Points& p, std::size_t i) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t j = 0; j < p.size(); ++j) {
    if (j != i) best = std::min(best, (p[j] - p[i]).squaredNorm());
  }
  return std::sqrt(best);
}

TEST(Synthetic, DensityGradientIsFourToOneAlongTheLongestSide) {
  // Shapes whose longest side is x (or ties with it) and that are symmetric under x -> -x, so
  // that the windows s < 0.05 and s > 0.95 at the two ends have the same area.
  struct Case {
    const char* name;
    double half;  // x in [-half, half]
  };
  for (const Case& k : {Case{"sphere", 1}, Case{"torus", 1.35}, Case{"disk", 1}, Case{"cube", 1}}) {
    const SyntheticCloud c = MakeShape(k.name, Options(20000, Sampling::kDensityGradient));
    std::vector<std::size_t> sparse, dense;
    for (std::size_t i = 0; i < c.points.size(); ++i) {
      const double s = (c.points[i].x() + k.half) / (2 * k.half);
      if (s < 0.05) sparse.push_back(i);
      if (s > 0.95) dense.push_back(i);
    }
    ASSERT_GT(sparse.size(), 100u) << k.name;
    // Density 1 + 3 s: 1.075 against 3.925 on average over the windows (less where the window
    // holds a face at s = 0 or 1 and its edges, whose linear density grows only as the square
    // root).
    const double ratio = double(dense.size()) / double(sparse.size());
    EXPECT_GE(ratio, 3.0) << k.name;
    EXPECT_LE(ratio, 5.0) << k.name;
    // Blue noise locally: the spacing halves from the sparse end to the dense one, and no sample
    // comes much closer to another than the local spacing.
    double mean[2] = {0, 0}, least[2] = {1e300, 1e300};
    for (int end = 0; end < 2; ++end) {
      const std::vector<std::size_t>& window = end ? dense : sparse;
      for (std::size_t i : window) {
        const double d = NearestDistance(c.points, i);
        mean[end] += d / double(window.size());
        least[end] = std::min(least[end], d);
      }
      EXPECT_GT(least[end], 0.6 * mean[end]) << k.name << (end ? " dense" : " sparse");
    }
    EXPECT_GT(mean[0] / mean[1], 1.6) << k.name;
    EXPECT_LT(mean[0] / mean[1], 2.4) << k.name;
  }
}

// The documented row direction of kAnisotropic at p: rings about z on the sphere and the torus,
// x on the disk and on the cube's faces (y on the faces x = ±1).
Vector3d RowDirection(const std::string& shape, const Vector3d& p) {
  if (shape == "sphere" || shape == "torus") return Vector3d(-p.y(), p.x(), 0).normalized();
  if (shape == "cube" && std::abs(std::abs(p.x()) - 1) < 1e-12) return Vector3d::UnitY();
  return Vector3d::UnitX();
}

TEST(Synthetic, AnisotropicRowsAreFourTimesDenserAlongThanAcross) {
  const double cone = std::cos(30 * kPiD / 180);
  for (const char* name : {"sphere", "torus", "disk", "cube"}) {
    const SyntheticCloud c = MakeShape(name, Options(6000, Sampling::kAnisotropic));
    double along_sum = 0, across_sum = 0;
    std::size_t measured = 0;
    for (std::size_t i = 0; i < c.points.size(); ++i) {
      const Vector3d& p = c.points[i];
      if (PopCount(c.patches[i]) != 1) continue;
      if (std::string(name) == "sphere" && std::hypot(p.x(), p.y()) < 0.3) continue;  // poles
      const Vector3d along = RowDirection(name, p), across = c.normals[i].cross(along);
      double best_along = 1e300, best_across = 1e300;
      for (std::size_t j = 0; j < c.points.size(); ++j) {
        if (j == i) continue;
        const Vector3d d = c.points[j] - p;
        const double length = d.norm();
        if (std::abs(d.dot(along)) >= cone * length) best_along = std::min(best_along, length);
        if (std::abs(d.dot(across)) >= cone * length) best_across = std::min(best_across, length);
      }
      along_sum += best_along;
      across_sum += best_across;
      ++measured;
    }
    ASSERT_GT(measured, 1000u) << name;
    const double ratio = across_sum / along_sum;
    EXPECT_GE(ratio, 3.0) << name;
    EXPECT_LE(ratio, 5.0) << name;
  }
}

TEST(Synthetic, NoiseMovesSamplesAlongTheirNormals) {
  for (Sampling sampling : kAllSamplings) {
    const std::size_t n = 20000;
    const SyntheticCloud clean = MakeSphere(Options(n, sampling));
    const SyntheticCloud noisy = MakeSphere(Options(n, sampling, 7, 0.1));
    ASSERT_EQ(noisy.points.size(), n);
    // The truth is that of the samples before noise.
    EXPECT_EQ(noisy.normals, clean.normals);
    EXPECT_EQ(noisy.patches, clean.patches);
    EXPECT_EQ(noisy.boundary, clean.boundary);
    EXPECT_EQ(noisy.component, clean.component);
    EXPECT_EQ(noisy.spacing, clean.spacing);
    double sum = 0, sum2 = 0, tangential = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const double d = noisy.points[i].norm() - 1;  // signed distance to the unit sphere
      sum += d;
      sum2 += d * d;
      const Vector3d moved = noisy.points[i] - clean.points[i];
      tangential = std::max(tangential, moved.cross(clean.normals[i]).norm());
    }
    const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
    const double h = clean.spacing;
    EXPECT_NEAR(sd, 0.1 * h, 0.1 * 0.1 * h) << SamplingShortName(sampling);
    EXPECT_LE(std::abs(mean), 0.01 * h) << SamplingShortName(sampling);
    EXPECT_LT(tangential, 1e-12) << SamplingShortName(sampling);
  }
  // On a shape with edges too, along the normal recorded for each sample.
  const SyntheticCloud clean = MakeCube(Options(4000, Sampling::kBlueNoise));
  const SyntheticCloud noisy = MakeCube(Options(4000, Sampling::kBlueNoise, 7, 0.2));
  double sum2 = 0;
  for (std::size_t i = 0; i < clean.points.size(); ++i) {
    const Vector3d moved = noisy.points[i] - clean.points[i];
    EXPECT_LT(moved.cross(clean.normals[i]).norm(), 1e-12) << i;
    sum2 += moved.squaredNorm();
  }
  EXPECT_NEAR(std::sqrt(sum2 / 4000), 0.2 * clean.spacing, 0.1 * 0.2 * clean.spacing);
  // Deterministic for a seed.
  EXPECT_EQ(MakeCube(Options(4000, Sampling::kBlueNoise, 7, 0.2)).points, noisy.points);
  EXPECT_NE(MakeCube(Options(4000, Sampling::kBlueNoise, 8, 0.2)).points, noisy.points);
}

}  // namespace
}  // namespace ptsil
