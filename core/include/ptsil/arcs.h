#pragma once

// Local silhouette arcs and boundary arcs between umbrella-reconstructed points (paper §5).

#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/silhouette.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Sorted, unique neighbours q such that the radial edge p–q is a silhouette edge for `eye`: the
/// faces of p's umbrellas touching it (one on each side; an edge two partial umbrellas share has
/// one in each) differ in facing; a boundary edge (IsBoundaryEdge in sgs.h) is one under
/// kAlwaysOn, one with a front-facing face under kFrontFacing, never by itself under kNone. Facing
/// is the exact predicate of sgs.h. Replaces the contents of *out.
void SilhouetteEdges(const Points& points, const Umbrellas& umbrellas, PointId p,
                     const Eigen::Vector3d& eye, BoundaryMode mode, std::vector<PointId>* out);

/// Consensus silhouette arcs (§5): pq is drawn iff it is a silhouette edge in the umbrellas of
/// both p and q. `silhouette` is the sorted SGS silhouette for `eye` under `mode` (an endpoint of
/// a silhouette edge is always on it). Sorted, first < second.
std::vector<Arc> ConsensusArcs(const Points& points, const Umbrellas& umbrellas,
                               const std::vector<PointId>& silhouette, const Eigen::Vector3d& eye,
                               BoundaryMode mode);

/// The consensus arcs with at least one endpoint in the sorted set `at`; sorted.
std::vector<Arc> ConsensusArcsAt(const Points& points, const Umbrellas& umbrellas,
                                 const std::vector<PointId>& at,
                                 const std::vector<PointId>& silhouette, const Eigen::Vector3d& eye,
                                 BoundaryMode mode);

/// Boundary arcs: pq such that p–q is a boundary edge of an umbrella of p and q–p one of an
/// umbrella of q (both ends agree). View-independent; sorted, first < second.
std::vector<Arc> BoundaryArcs(const Umbrellas& umbrellas);

/// Umbrella edges pq present in an umbrella of p and one of q with both ends in the sorted set
/// `members` (the arcs drawn for a non-SGS silhouette such as normal thresholding); sorted.
std::vector<Arc> MutualEdgeArcs(const Umbrellas& umbrellas, const std::vector<PointId>& members);

}  // namespace ptsil
