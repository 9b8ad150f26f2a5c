#include "ptsil/gabriel.h"

#include <cmath>

#include <Eigen/Geometry>

namespace ptsil {
namespace {

// Squared length below which a neighbour is coincident with p, relative to the farthest one.
double CoincidentSquared(const Points& points, PointId p, const PointId* nbrs, int k) {
  if (k == 0) return 0;
  const double far2 = (points[nbrs[k - 1]] - points[p]).squaredNorm();
  return far2 * kCoincidentFraction * kCoincidentFraction;
}

}  // namespace

GabrielTriangle CanonicalGabrielTriangle(const Points& points, PointId p, const PointId* nbrs,
                                         int k) {
  GabrielTriangle t;
  const Eigen::Vector3d& P = points[p];
  const double eps2 = CoincidentSquared(points, p, nbrs, k);
  int qi = -1;
  for (int i = 0; i < k; ++i) {
    if ((points[nbrs[i]] - P).squaredNorm() > eps2) {
      qi = i;
      break;
    }
  }
  if (qi < 0) return t;
  const Eigen::Vector3d& Q = points[nbrs[qi]];
  const Eigen::Vector3d pq = Q - P;
  // Maximise the angle at u, i.e. minimise its cosine.
  double best_cos = 2;
  for (int i = qi + 1; i < k; ++i) {
    const Eigen::Vector3d& U = points[nbrs[i]];
    const Eigen::Vector3d a = P - U, b = Q - U;
    const double a2 = a.squaredNorm(), b2 = b.squaredNorm();
    if (a2 <= eps2 || b2 <= eps2) continue;
    const double norms = std::sqrt(a2 * b2);
    // Reject (near-)collinear triples: they define no plane.
    if (a.cross(b).squaredNorm() <= 1e-24 * a2 * b2) continue;
    const double c = a.dot(b) / norms;
    if (c < best_cos) {
      best_cos = c;
      t.u = nbrs[i];
    }
  }
  if (best_cos > 1) return t;
  const Eigen::Vector3d n = pq.cross(points[t.u] - P);
  const double sin_u = std::sqrt(std::max(0.0, 1 - best_cos * best_cos));
  if (!(sin_u > 0) || !(n.norm() > 0)) return t;
  t.valid = true;
  t.q = nbrs[qi];
  t.normal = n.normalized();
  t.circumradius = pq.norm() / (2 * sin_u);
  return t;
}

bool IsTrustworthy(const Points& points, PointId p, const PointId* nbrs, int k,
                   const Eigen::Vector3d& normal, double omega) {
  const Eigen::Vector3d& P = points[p];
  const double eps2 = CoincidentSquared(points, p, nbrs, k);
  const double sin_omega = std::sin(omega);
  int counted = 0, within = 0;
  for (int i = 0; i < k; ++i) {
    const Eigen::Vector3d d = points[nbrs[i]] - P;
    const double len2 = d.squaredNorm();
    if (len2 <= eps2) continue;
    ++counted;
    if (std::abs(normal.dot(d)) < sin_omega * std::sqrt(len2)) ++within;
  }
  return counted > 0 && 2 * within >= counted;
}

}  // namespace ptsil
