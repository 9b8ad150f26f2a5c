#pragma once

// Held faces: at sharp features, the faces of the neighbours' umbrellas that have p as a vertex
// and follow a bend that p's own ring does not (a stage of the umbrella construction).

#include <vector>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// A fan of held faces about `point`: faces (point, ring[j], ring[j + 1]), counter-clockwise
/// about the point's umbrella normal; open after its last vertex unless `closed`.
struct HeldFan {
  PointId point = 0;
  std::vector<PointId> ring;
  bool closed = false;
};

/// §3 defines the SGS of p as the planes tangent to the surface over p's Voronoi cell. Where the
/// surface bends sharply at p, the ω filter keeps p's ring on one side of the bend (the samples
/// beyond it stand more than ω off p's plane) while the neighbours there, whose rings are built on
/// their own planes, hold p in faces that follow the bend. For each point with a single umbrella
/// (complete, or partial: at a point not flagged its open slot is no boundary), no kBoundary flag
/// (when `umbrellas.flags` is set: a fan's open ends would be boundary edges there) and a feature
/// weight (FeatureWeights, features.h) of at least ω (as a fraction of π/2, the weight's unit): the
/// faces (q, p, x) of other points' umbrellas whose plane stands between ω and 2ω on p's umbrella
/// (the angle between their normals) and that p's ring does not span, as faces (p, x, q) oriented
/// like p's (beyond 2ω the orientation relative to p's plane is no longer clear: two sheets, a
/// knife edge), chained through their shared edges into fans; the two fans with the most faces.
/// Smooth points, and points whose umbrellas follow a crease already, get none. Sorted by point;
/// deterministic for any thread count (0 = all cores).
std::vector<HeldFan> FindHeldFans(const Points& points, const Umbrellas& umbrellas, double omega,
                                  int threads);

}  // namespace ptsil
