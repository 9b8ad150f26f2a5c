#pragma once

// Silhouette-generating sets of umbrella-reconstructed points (paper §3): the exact facing
// predicate, the per-point SGS test and the brute-force reference classifier.
//
// Boundary edges (§3). A partial umbrella has boundary edges whose silhouette status must be
// chosen explicitly, per view (BoundaryMode). ptsil's default is BoundaryMode::kNone: boundary
// edges are ignored and the silhouette is the contour generator, the points whose umbrella faces
// are both front- and back-facing; boundaries stay a curve class of their own (flags, boundary
// arcs), drawn whatever the view. kAlwaysOn puts every point with a boundary edge on the
// silhouette (an implied back-facing face: open boundaries drawn as contours); kFrontFacing only
// those with a boundary edge whose face is front-facing, in the umbrella's own orientation: the
// face (p, q_j, q_{j+1}) is front-facing iff (e − p)·((q_j − p)×(q_{j+1} − p)) > 0. The umbrellas
// are unoriented (each point's faces are oriented consistently with each other, not with the
// neighbours' faces), so kFrontFacing can light up an arbitrary part of a boundary curve. The
// Hough index answers kNone; the engine (silhouette.h) adds the boundary points per view.

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/silhouette.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Exact sign of the triple product (e − p)·((a − p)×(b − p)) of double inputs: +1, 0 or −1.
/// A floating-point filter (Shewchuk's orient3d error bound) decides almost every call; the rest
/// are evaluated exactly with floating-point expansions. Exact unless a product of three
/// coordinates underflows (coordinates below ~1e-100 in magnitude, other than zero).
int OrientSign(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
               const Eigen::Vector3d& e);

/// The same sign computed with expansion arithmetic only (no filter); for tests and reference.
int OrientSignExact(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                    const Eigen::Vector3d& e);

/// Whether face (p, a, b) is front-facing for eye e: OrientSign(p, a, b, e) > 0. A face whose
/// plane contains e (or a degenerate face) counts as back-facing.
inline bool FrontFacing(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                        const Eigen::Vector3d& b, const Eigen::Vector3d& e) {
  return OrientSign(p, a, b, e) > 0;
}

/// Whether the radial edge p–ring[j] of umbrella u is open in that umbrella (slot j or slot j−1
/// is open: the edge has at most one face in u).
bool IsOpenEdge(const Umbrellas& umbrellas, std::size_t u, std::size_t j);

/// Whether the radial edge p–ring[j] of umbrella u (p its owner) is a boundary edge of the point:
/// open in u and not open in another umbrella of p, and p a boundary point (kBoundary; any p when
/// the umbrellas carry no flags). An edge two partial umbrellas of p share (at a sharp feature,
/// §4.4) has a face on each side and is not a boundary; nor is an open edge of a point whose
/// boundary no neighbour confirms or that the tiny-piece rule dropped (umbrella.h).
bool IsBoundaryEdge(const Umbrellas& umbrellas, std::size_t u, std::size_t j);

/// Whether point p has a boundary edge (IsBoundaryEdge) in any of its umbrellas.
bool HasBoundaryEdge(const Umbrellas& umbrellas, PointId p);

/// A face (p, a, b) of one of p's umbrellas that touches a boundary edge of p (p–a or p–b).
struct BoundaryFace {
  PointId a, b;
  bool decides;  // the boundary edge is open in this face's own umbrella: under kFrontFacing,
                 // p is on the silhouette when this face is front-facing (IsSgsSilhouette)
};

/// Replaces *out with the faces of p's umbrellas touching a boundary edge of p, in umbrella and
/// slot order; empty when p has no boundary edge. Under kFrontFacing, whether p's boundary puts it
/// on the silhouette and which boundary edges are silhouette edges (SilhouetteEdges in arcs.h)
/// depend on the facing of these faces only.
void BoundaryFaces(const Umbrellas& umbrellas, PointId p, std::vector<BoundaryFace>* out);

/// The SGS test for point p and eye e (§3): p is on the silhouette iff, over the faces of all its
/// umbrellas, one is front-facing and one back-facing; or, per `mode`, it has a boundary edge
/// (kAlwaysOn) or a boundary edge whose face is front-facing (kFrontFacing); see IsBoundaryEdge. A
/// point without umbrellas is never on the silhouette.
bool IsSgsSilhouette(const Points& points, const Umbrellas& umbrellas, PointId p,
                     const Eigen::Vector3d& eye, BoundaryMode mode);

/// Sorted ids of every point passing IsSgsSilhouette for `eye`, testing all points (the
/// reference classifier) on `threads` threads (0 = all cores).
std::vector<PointId> BruteForceSilhouette(const Points& points, const Umbrellas& umbrellas,
                                          const Eigen::Vector3d& eye, BoundaryMode mode,
                                          int threads = 1);

/// Number of points without any umbrella (never silhouettes; reported by the service).
std::size_t CountWithoutUmbrella(const Umbrellas& umbrellas);

/// Throws Error(kInvalidArgument) naming the first inconsistency between `umbrellas` and a cloud
/// of `num_points` points (array sizes, ring ranges, ids out of range, umbrella owners).
void ValidateUmbrellas(const Umbrellas& umbrellas, std::size_t num_points);

}  // namespace ptsil
