#pragma once

#include <Eigen/Core>

#include "ptsil/cloud.h"

namespace ptsil {

/// The canonical Gabriel triangle t_G(p) = [p, q, u] of §4.1: q is p's nearest neighbour and u
/// the neighbour that maximises the (necessarily acute) angle ∠puq (Mederos et al.). Its plane is
/// p's first normal estimate; its circumradius r_tG scales the marginal and boundary tests.
struct GabrielTriangle {
  bool valid = false;  // false when Q_k(p) has no two non-coincident, non-collinear points
  PointId q = 0;       // nearest non-coincident neighbour
  PointId u = 0;       // the third vertex
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // unit normal of [p, q, u]
  double circumradius = 0;                           // r_tG
};

/// Two points closer than this fraction of the neighbourhood's extent are treated as coincident:
/// they carry no direction, so they never take part in triangles.
constexpr double kCoincidentFraction = 1e-9;

/// Computes t_G(p) from p's k nearest neighbours `nbrs` (sorted by distance).
GabrielTriangle CanonicalGabrielTriangle(const Points& points, PointId p, const PointId* nbrs,
                                         int k);

/// A fallback for the plane p's umbrella is first built on (§4.1), as a unit normal, used when
/// t_G(p) fails the trust test. On mesh vertices and anisotropic scans t_G is often a sliver: u
/// sits next to q (∠puq is then close to its bound of 90°), and the plane of [p, q, u] follows the
/// curvature of the sample row through p and q rather than the surface (89° median normal error
/// on rows of samples around a cylinder). The normals of t_G and of every well-shaped triangle
/// [p, q_i, q_j] on p's `candidates` nearest neighbours (angle at p within [30°, 150°]) compete,
/// and the one with the most neighbours of Q_k(p) within `angle` of its plane wins; t_G wins ties.
/// Returns t_G's normal when `tg` is invalid or nothing beats it.
Eigen::Vector3d ReferencePlane(const Points& points, PointId p, const PointId* nbrs, int k,
                               const GabrielTriangle& tg, double angle, int candidates = 6);

/// The trust test of §4.4: t_G(p) is trustworthy iff at least half of the (non-coincident) points
/// of Q_k(p) make an angle smaller than ω with its plane.
bool IsTrustworthy(const Points& points, PointId p, const PointId* nbrs, int k,
                   const Eigen::Vector3d& normal, double omega);

}  // namespace ptsil
