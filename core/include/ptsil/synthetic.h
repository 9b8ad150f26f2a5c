#pragma once

// Synthetic point clouds sampled from analytic shapes, with their ground truth: used by the
// quality suite, the benchmarks and the server's built-in demo dataset. Deterministic for a seed.

#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"

namespace ptsil {

enum class Sampling {
  kUniform,          // independent uniform-random samples (by area)
  kBlueNoise,        // Poisson-disk-like samples with a minimum spacing (sample elimination)
  kDensityGradient,  // blue noise whose density grows 4x along the longest side of the shape's
                     // bounding box (x on ties): density ∝ 1 + 3 s, s in [0, 1] along that side
  kAnisotropic,      // mesh-vertex-like rows: 4x denser along each row than across rows
};

/// The sampling's name as the benchmarks' --sampling flag spells it: "uniform", "blue",
/// "gradient", "aniso".
const char* SamplingShortName(Sampling sampling);

/// The sampling whose SamplingShortName is `name`; throws Error(kInvalidArgument) naming it and
/// the known names otherwise.
Sampling ParseSampling(const std::string& name);

/// A sampled shape and what is known about it analytically.
///
/// Feature curves (sharp edges, corners) and boundary curves are sampled explicitly, at the same
/// linear density as the surface (spacing h = sqrt(area / n), corners included), as in clouds made
/// from mesh vertices like the paper's Table 1 inputs: evenly spaced for kBlueNoise, with the
/// surface samples kept 0.75 x the hexagonal spacing away from them; uniform random along the
/// curve for kUniform. The other samplings space curve samples evenly at the local spacing:
/// h / sqrt(relative density) for kDensityGradient, the along-row spacing h / 2 for kAnisotropic.
/// `patches` says which smooth patches each sample lies on (one bit per patch: an edge sample has
/// two bits, a corner three). Samples are ordered corners, curve samples, then surface samples.
///
/// kAnisotropic surface samples lie on rows: evenly spaced along a row at about a = h / 2 (the
/// spacing that makes the count exact, up to 10 % more where curves take many samples or the
/// parametrisation shears), rows 4 x that spacing apart, a random offset along each row, every
/// sample jittered by at most 0.05 a in the tangent plane, none within 0.75 a of a curve sample:
/// sphere and hemisphere rings of latitude (one sample at a pole), torus rings about z, capsule
/// rings about their axes, the CSG solids' groove in rows along x and cone in rings about its
/// axis; planar faces and the saddle in rows along x (along y on faces x = const).
///
/// `boundary` is computed by sampling every boundary curve densely (20 samples per curve spacing)
/// and marking the cloud sample nearest (3-D Euclidean) to each dense sample: the samples whose
/// Voronoi cell meets the curve, up to arcs shorter than a twentieth of the spacing. Every truth
/// field (normals, patches, boundary, component, spacing) is that of the samples before noise.
struct SyntheticCloud {
  std::string name;
  Points points;
  std::vector<Eigen::Vector3d> normals;  // analytic unit normal; for samples on several patches,
                                         // the normal of the lowest-numbered patch
  std::vector<std::uint32_t> patches;    // bit i set: the sample lies on smooth patch i
  std::vector<std::uint8_t> boundary;    // 1: the sample's Voronoi cell meets a boundary curve
  std::vector<std::uint8_t> component;   // which sheet / connected part (two sheets, fingers);
                                         // 0 for every other shape
  double spacing = 0;                    // mean distance to the nearest neighbour (before
                                         // noise), for scale
};

/// Generation parameters. Generators throw Error(kInvalidArgument) naming the shape and the
/// problem when n is outside [100, 10^8] or too small for the shape's curves (they would take over
/// half the samples), when noise is outside [0, 1] or NaN, or for an unknown sampling. Blue noise
/// costs about 2 s of CPU per 10^5 samples, the density gradient about 1.5 x that, anisotropic
/// about 0.5 s, uniform about 0.2 s.
struct SyntheticOptions {
  std::size_t n = 10000;  // number of samples (exact for every sampling)
  Sampling sampling = Sampling::kBlueNoise;
  std::uint64_t seed = 1;
  double noise = 0;  // after sampling, each sample moves along its analytic normal by a Gaussian
                     // of standard deviation noise x spacing (the mean nearest-neighbour
                     // distance before noise); 0: none. In [0, 1].
};

SyntheticCloud MakeSphere(const SyntheticOptions& o);  // unit sphere
SyntheticCloud MakeTorus(const SyntheticOptions& o);   // R = 1, r = 0.35, about z
SyntheticCloud MakeDisk(const SyntheticOptions& o);    // unit disk in z = 0, boundary circle
SyntheticCloud MakeSaddle(const SyntheticOptions& o);  // z = x² − y² over [−1, 1]², boundary
SyntheticCloud MakeHemisphere(const SyntheticOptions& o);  // z ≥ 0 half of the unit sphere
/// [−1, 1]³ surface; patch 2·axis + (sign > 0): −x, +x, −y, +y, −z, +z; 12 edges, 8 corners.
SyntheticCloud MakeCube(const SyntheticOptions& o);
/// Fandisk-like: box [−1, 1]² × [0, 0.8] minus a cylindrical groove along x (axis y = −0.4,
/// z = 0.8, radius 0.3) plus a conical frustum on top (axis through (0.2, 0.45), radius 0.4 at
/// z = 0.8 to 0.2 at z = 1.2, closed by a disk). Patches: 0 bottom, 1 x = −1, 2 x = 1, 3 y = −1,
/// 4 y = 1, 5 top y < −0.7, 6 top y > −0.1, 7 groove, 8 cone, 9 cone top; 12 corners.
SyntheticCloud MakeCsgSolid(const SyntheticOptions& o);
/// Unit squares [0, 1]² at z = 0 (patch and component 0) and z = g (1), g = half the 16-NN
/// radius of one sheet, sqrt(16 / (π n / 2)) / 2; both rims are boundary curves.
SyntheticCloud MakeTwoSheets(const SyntheticOptions& o);
/// Three capsules (radius 0.25, cylinder length 1.5, hemispherical caps; smooth and closed), axes
/// along z through x = −d, 0, d; the gap d − 0.5 between neighbours is half the 16-NN radius.
/// Patch and component i for capsule i.
SyntheticCloud MakeFingers(const SyntheticOptions& o);
/// The server's built-in demo: the CSG solid without its bottom face, so the bottom rim is an
/// open boundary (patch 0 is absent); sharp edges, a cylinder and a cone.
SyntheticCloud MakeDemoSolid(const SyntheticOptions& o);

/// The names MakeShape knows, in a fixed order.
const std::vector<std::string>& ShapeNames();

/// The builder for `name` ("sphere", "torus", "disk", "saddle", "hemisphere", "cube", "csg",
/// "two_sheets", "fingers", "demo"); throws Error(kInvalidArgument) for an unknown name.
SyntheticCloud MakeShape(const std::string& name, const SyntheticOptions& o);

}  // namespace ptsil
