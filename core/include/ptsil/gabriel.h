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

/// The trust test of §4.4: t_G(p) is trustworthy iff at least half of the (non-coincident) points
/// of Q_k(p) make an angle smaller than ω with its plane.
bool IsTrustworthy(const Points& points, PointId p, const PointId* nbrs, int k,
                   const Eigen::Vector3d& normal, double omega);

}  // namespace ptsil
