#pragma once

// Point normals from the umbrellas: an osculating jet (a least-squares quadric height field, as
// in Cazals and Pouget's jet fitting) over the points the umbrellas connect to p on its own patch.
// A ring normal sees each sample's noise undamped (a noise of 0.1 × spacing tilts it by about
// 3°); the jet averages that noise over the two-ring while staying exact on quadrics, and the
// umbrellas keep it off creases and other sheets, where a PCA fit over Q_k(p) mixes surfaces.

#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Fewest neighbours (besides p) a jet is fitted to; with fewer, p keeps its ring normal.
constexpr int kJetMinNeighbours = 9;

/// The normal of every point with exactly one umbrella: the jet z = a u² + b uv + c v² + d u + e v
/// + f fitted by least squares, in a frame whose z axis is p's ring normal, to p, its ring's
/// vertices and their rings' vertices (one umbrella each), each taken only when its own ring
/// normal lies within `omega` of p's; its normal at p is (−d, −e, 1). Where the points allow it,
/// a cubic jet is fitted too and used instead when it explains the quadric's residual beyond
/// noise (an F test): noise-free lopsided two-rings bias the quadric's slope. Points with several
/// umbrellas (a crease has no single normal), with fewer than kJetMinNeighbours such neighbours, a
/// singular fit, or a jet normal beyond `omega` from the ring normal keep their ring normal.
/// `ring_normals` are unit or zero, per point. Writes the normals, oriented like the ring normals,
/// to `normals`, resized to the points (a vector of that size is reused, which spares the first
/// touch of fresh memory; it must not be `ring_normals`). Deterministic for any thread count.
void JetNormals(const Points& points, const Umbrellas& umbrellas,
                const std::vector<Eigen::Vector3f>& ring_normals, double omega, int threads,
                std::vector<Eigen::Vector3f>* normals);

}  // namespace ptsil
