#include "ptsil/gabriel.h"

#include <algorithm>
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

Eigen::Vector3d ReferencePlane(const Points& points, PointId p, const PointId* nbrs, int k,
                               const GabrielTriangle& tg, double angle, int candidates) {
  if (!tg.valid) return tg.normal;
  const Eigen::Vector3d& P = points[p];
  const double eps2 = CoincidentSquared(points, p, nbrs, k);
  const double sin_angle = std::sin(angle);
  Eigen::Vector3d d[64];
  double len[64];
  int m = 0;
  for (int i = 0; i < k && m < 64; ++i) {
    d[m] = points[nbrs[i]] - P;
    if (d[m].squaredNorm() <= eps2) continue;
    len[m] = d[m].norm();
    ++m;
  }
  auto support = [&](const Eigen::Vector3d& n) {
    int count = 0;
    for (int i = 0; i < m; ++i) count += std::abs(n.dot(d[i])) < sin_angle * len[i];
    return count;
  };
  Eigen::Vector3d best = tg.normal;
  int best_support = support(best);
  const int c = std::min(m, candidates);
  for (int i = 0; i < c; ++i) {
    for (int j = i + 1; j < c; ++j) {
      const Eigen::Vector3d n = d[i].cross(d[j]);
      const double n_len = n.norm();
      if (!(n_len >= 0.5 * len[i] * len[j])) continue;  // sin(angle at p) < 1/2: too flat
      const Eigen::Vector3d unit = n / n_len;
      const int s = support(unit);
      if (s > best_support) {
        best_support = s;
        best = unit;
      }
    }
  }
  return best;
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
