// JetSmooth on shapes whose surface is known analytically: the unit sphere, the cube [−1, 1]³
// and the flat disk; noise added along the analytic normals (synthetic.h).

#include "ptsil/jet_smoothing.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "ptsil/error.h"
#include "ptsil/synthetic.h"

namespace ptsil {
namespace {

SyntheticCloud Shape(const std::string& name, double noise, std::size_t n = 4000) {
  SyntheticOptions o;
  o.n = n;
  o.seed = 3;
  o.noise = noise;
  return MakeShape(name, o);
}

JetSmoothingOptions Options(int threads = 2) {
  JetSmoothingOptions o;
  o.threads = threads;
  return o;
}

// Root mean square of the distance to the unit sphere.
double SphereRms(const Points& points) {
  double s = 0;
  for (const Eigen::Vector3d& p : points) s += std::pow(p.norm() - 1, 2);
  return std::sqrt(s / points.size());
}

// Largest distance to the surface of the cube [−1, 1]³ of points near it (|‖p‖∞ − 1|).
double CubeMaxError(const Points& points) {
  double e = 0;
  for (const Eigen::Vector3d& p : points) e = std::max(e, std::abs(p.cwiseAbs().maxCoeff() - 1));
  return e;
}

TEST(JetSmoothing, MovesNoisySamplesOntoTheSphere) {
  const SyntheticCloud c = Shape("sphere", 0.1);
  const double before = SphereRms(c.points);
  // The noise is 0.1 × spacing along the normal, so the error starts at about that.
  EXPECT_NEAR(before / c.spacing, 0.1, 0.01);
  const Points smoothed = JetSmooth(c.points, UmbrellaOptions{}, Options());
  ASSERT_EQ(smoothed.size(), c.points.size());
  const double after = SphereRms(smoothed);
  // A quadric over three rings (some 37 points) averages the noise down by about √37 ≈ 6 per
  // round while following the curvature (the sphere's bias below 10⁻³ spacing).
  EXPECT_LT(after, 0.3 * before) << "rms " << after / c.spacing << " spacing";
  // Samples move along the normal only: the tangential position (direction) barely changes.
  double drift = 0;
  for (std::size_t i = 0; i < smoothed.size(); ++i)
    drift = std::max(drift, (smoothed[i].normalized() - c.points[i].normalized()).norm());
  EXPECT_LT(drift, 0.2 * c.spacing);
}

TEST(JetSmoothing, LeavesAPlaneWhereItIs) {
  const SyntheticCloud c = Shape("disk", 0);
  const Points smoothed = JetSmooth(c.points, UmbrellaOptions{}, Options());
  double moved = 0;
  for (std::size_t i = 0; i < smoothed.size(); ++i)
    moved = std::max(moved, (smoothed[i] - c.points[i]).norm());
  EXPECT_LT(moved, 1e-9 * c.spacing);  // rounding only: the quadric of a plane is the plane
}

TEST(JetSmoothing, KeepsTheCubesEdgesAndFacesWithoutNoise) {
  const SyntheticCloud c = Shape("cube", 0);
  const Points smoothed = JetSmooth(c.points, UmbrellaOptions{}, Options());
  // Faces are planes and their fits take no sample from across an edge (normals beyond ω), edge
  // and corner samples with several umbrellas stay: nothing leaves the surface.
  EXPECT_LT(CubeMaxError(smoothed), 1e-9);
}

TEST(JetSmoothing, DenoisesTheCubeWithoutRoundingItsEdges) {
  const SyntheticCloud c = Shape("cube", 0.1);
  const double before = CubeMaxError(c.points);
  const Points smoothed = JetSmooth(c.points, UmbrellaOptions{}, Options());
  double face_before = 0, face_after = 0;
  std::size_t faces = 0;
  for (std::size_t i = 0; i < smoothed.size(); ++i) {
    if (__builtin_popcount(c.patches[i]) != 1) continue;
    ++faces;
    face_before += std::pow(c.points[i].cwiseAbs().maxCoeff() - 1, 2);
    face_after += std::pow(smoothed[i].cwiseAbs().maxCoeff() - 1, 2);
  }
  ASSERT_GT(faces, 0u);
  EXPECT_LT(std::sqrt(face_after / faces), 0.3 * std::sqrt(face_before / faces));
  // Nothing is pulled off the surface by more than the noise was.
  EXPECT_LE(CubeMaxError(smoothed), before);
}

TEST(JetSmoothing, SameResultOnOneAndTwoThreads) {
  const SyntheticCloud c = Shape("torus", 0.1, 3000);
  EXPECT_EQ(JetSmooth(c.points, UmbrellaOptions{}, Options(1)),
            JetSmooth(c.points, UmbrellaOptions{}, Options(2)));
}

TEST(JetSmoothing, ZeroIterationsKeepThePoints) {
  const SyntheticCloud c = Shape("sphere", 0.1, 500);
  JetSmoothingOptions o = Options();
  o.iterations = 0;
  EXPECT_EQ(JetSmooth(c.points, UmbrellaOptions{}, o), c.points);
}

TEST(JetSmoothing, RejectsOutOfRangeOptionsNamingTheField) {
  const SyntheticCloud c = Shape("sphere", 0, 500);
  JetSmoothingOptions o;
  o.iterations = -1;
  try {
    JetSmooth(c.points, UmbrellaOptions{}, o);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument);
    EXPECT_NE(std::string(e.what()).find("iterations"), std::string::npos) << e.what();
  }
  o = JetSmoothingOptions{};
  o.rings = 0;
  EXPECT_THROW(JetSmooth(c.points, UmbrellaOptions{}, o), Error);
  UmbrellaOptions bad;
  bad.k = 1;
  EXPECT_THROW(JetSmooth(c.points, bad, JetSmoothingOptions{}), Error);
}

}  // namespace
}  // namespace ptsil
