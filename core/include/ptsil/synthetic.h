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
  kUniform,    // independent uniform-random samples (by area)
  kBlueNoise,  // Poisson-disk-like samples with a minimum spacing (sample elimination)
};

/// A sampled shape and what is known about it analytically.
///
/// Feature curves (sharp edges, corners) and boundary curves are sampled explicitly, at the same
/// linear density as the surface, as in clouds made from mesh vertices; `patches` says which
/// smooth patches each sample lies on (one bit per patch: an edge sample has two bits, a corner
/// three).
struct SyntheticCloud {
  std::string name;
  Points points;
  std::vector<Eigen::Vector3d> normals;  // analytic unit normal; for samples on several patches,
                                         // the normal of the lowest-numbered patch
  std::vector<std::uint32_t> patches;    // bit i set: the sample lies on smooth patch i
  std::vector<std::uint8_t> boundary;    // 1: the sample's Voronoi cell meets a boundary curve
  std::vector<std::uint8_t> component;   // which sheet / connected part (two sheets, fingers)
  double spacing = 0;                    // mean distance to the nearest neighbour, for scale
};

struct SyntheticOptions {
  std::size_t n = 10000;  // approximate number of samples (exact for kUniform)
  Sampling sampling = Sampling::kBlueNoise;
  std::uint64_t seed = 1;
};

SyntheticCloud MakeSphere(const SyntheticOptions& o);  // unit sphere
SyntheticCloud MakeTorus(const SyntheticOptions& o);   // R = 1, r = 0.35, about z
SyntheticCloud MakeDisk(const SyntheticOptions& o);    // unit disk in z = 0, boundary circle
SyntheticCloud MakeSaddle(const SyntheticOptions& o);  // z = x² − y² over [−1, 1]², boundary
SyntheticCloud MakeHemisphere(const SyntheticOptions& o);  // z ≥ 0 half of the unit sphere
SyntheticCloud MakeCube(const SyntheticOptions& o);        // [−1, 1]³ surface, 6 patches
SyntheticCloud MakeCsgSolid(const SyntheticOptions& o);    // fandisk-like: planes, cylinder, cone
SyntheticCloud MakeTwoSheets(const SyntheticOptions& o);   // two parallel squares closer than the
                                                           // kNN radius (components 0 and 1)
SyntheticCloud MakeFingers(const SyntheticOptions& o);     // side-by-side closed cylinders
/// The server's built-in demo: a solid with sharp edges, curved parts and an open boundary.
SyntheticCloud MakeDemoSolid(const SyntheticOptions& o);

/// The names MakeShape knows, in a fixed order.
const std::vector<std::string>& ShapeNames();

/// The builder for `name` ("sphere", "torus", "disk", "saddle", "hemisphere", "cube", "csg",
/// "two_sheets", "fingers", "demo"); throws Error(kInvalidArgument) for an unknown name.
SyntheticCloud MakeShape(const std::string& name, const SyntheticOptions& o);

}  // namespace ptsil
