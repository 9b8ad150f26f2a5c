#pragma once

// Baseline umbrellas (the comparison of issue 3): a PCA tangent plane per point, the k nearest
// neighbours projected onto it, and the point's one-ring in their 2-D Delaunay triangulation.
// Also umbrellas read off a triangle mesh. PCA normals themselves are in baselines.h.

#include <array>
#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/knn.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Naive umbrellas: for every point, its first k neighbours (k = knn.k when k ≤ 0) projected onto
/// its PCA plane (ComputePca), and the point's one-ring in the 2-D Delaunay triangulation of the
/// projections (edge pq kept iff some circle through p and q is empty; cocircular ties keep both
/// diagonals, which only subdivides the fan). A point on the convex hull of its projected
/// neighbourhood gets a partial umbrella whose open slots are the angular gaps ≥ π. Neighbours
/// coinciding with p (or with a nearer neighbour) in the plane are skipped. Exactly one umbrella
/// per point with at least two usable neighbours, none otherwise; normals are the PCA normals;
/// flags has kBoundary for partial umbrellas. Rings are counter-clockwise about the PCA normal.
/// Deterministic for any thread count.
Umbrellas BuildNaiveUmbrellas(const Points& points, const KnnGraph& knn, int k = 0,
                              int threads = 0);

/// One umbrella per vertex from a consistently oriented manifold triangle mesh: the vertex's
/// one-ring in the faces' orientation, with an open slot where the ring is broken by a mesh
/// boundary (the ring rotated so that the last slot is open). Vertices without faces get none.
/// Throws Error(kInvalidArgument) for an index out of range, a degenerate face (repeated vertex)
/// or a vertex whose faces do not form a single fan (non-manifold or inconsistently oriented).
/// Normals are the unit area-weighted face normals of each vertex's umbrella.
Umbrellas UmbrellasFromMesh(const Points& points,
                            const std::vector<std::array<PointId, 3>>& triangles);

}  // namespace ptsil
