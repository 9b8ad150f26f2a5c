#pragma once

#include <cstddef>

#include "ptsil/cloud.h"
#include "ptsil/knn.h"

namespace ptsil {

/// Two sheets closer than the sampling (the two sides of a thin blade or plate, stacked
/// surfaces) put samples of both among the k nearest neighbours Q_k(p), within ω of p's plane, so
/// the ω filter (§4.1) keeps them and p's umbrella zigzags between the sheets: a fold that the
/// eye sees edge-on from almost anywhere, a false silhouette. The paper assumes sampling dense
/// enough for this not to happen; CAD parts and scans break it.
///
/// SeparateLayers finds the points whose Q_k ∪ {p} splits, at the widest gap of their offsets
/// along the common least-squares normal, into p's layer and another with at least 3 samples
/// besides p each, such that (1) at least 3 samples of the other layer lie nearer p, in the
/// plane, than half of p's own layer (one layer lies under the other: on a curved single sheet
/// the offsets split as well, but into the samples near p and a ring farther out), (2) both
/// layers are sheets, not rows (their second principal spread at least a quarter of the first),
/// (3) their planes meet at less than `omega`, and (4) they lie farther apart than twice the
/// larger distance of a sample from its own layer's plane, and than 1 % of the mean neighbour
/// distance. A neighbour of such a point that fails the test alone is layered too when the
/// point's two planes explain its whole neighbourhood (every sample within a quarter of their
/// separation of one of them, 3 and 4 samples on them). A layered point's row of `knn` becomes
/// the k nearest samples nearer p's plane than the other's, among its 3k nearest (ComputeKnnOf),
/// in distance order; it stays as it is where fewer than k are, or where they leave an angle over
/// π/2 about p open (p's layer ends beside it: at the rim of a blade the other side's samples
/// continue p's surface round the rim). `distances`, when present, follow. Every fourth point in
/// spatial order is tested, then the neighbours of each point found layered, until no more are:
/// layers are regions, and testing every point took 0.28 s (8 % of the umbrella time) on a
/// uniform 10^6 torus, which has none; the screening takes 0.09 s. Which points are screened
/// matters: testing every point also finds more rows (man A 112 against 60) and more false ones
/// (a uniform 3·10^5 torus 8 against 1), each seeding inheritance. Deterministic, whatever the
/// thread count. Returns how many rows were replaced. Throws Error(kInvalidArgument) for k > 64
/// or a graph of another cloud.
std::size_t SeparateLayers(const Points& points, KnnGraph* knn, double omega, int threads = 0);

}  // namespace ptsil
