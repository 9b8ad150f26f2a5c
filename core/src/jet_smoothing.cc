#include "ptsil/jet_smoothing.h"

#include <algorithm>
#include <cmath>
#include <string>

#include <Eigen/Cholesky>
#include <Eigen/Geometry>

#include "neighbour_set.h"
#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/osculating_jet.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

// Three rings of a mesh-like fan hold about 37 points; more add nothing to a six-term fit.
constexpr int kMaxFitPoints = 96;
static_assert(kMaxFitPoints + 1 <= NeighbourSet::kSlots / 2, "the set's load stays at one half");

// The offset along `z` that puts p on the quadric jet fitted to p and `s` (count ids) in a frame
// with z axis `z`, or 0 when the fit is not determined. A move beyond half the neighbourhood's
// mean distance is no noise but a fit gone wrong (a lopsided or folded neighbourhood): p stays.
double JetOffset(const Points& points, PointId p, const PointId* s, int count,
                 const Eigen::Vector3d& z) {
  const Eigen::Vector3d x =
      (std::abs(z.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY())
          .cross(z)
          .normalized();
  const Eigen::Vector3d y = z.cross(x);
  const Eigen::Vector3d& P = points[p];
  double scale = 0, mean = 0;
  for (int i = 0; i < count; ++i) {
    const double d = (points[s[i]] - P).norm();
    scale = std::max(scale, d);
    mean += d;
  }
  if (!(scale > 0)) return 0;
  mean /= count;
  // Normal equations of the least-squares fit, in coordinates scaled to [−1, 1] so that they are
  // equally conditioned at any size. Monomials: 1, u, v, u², uv, v²; p itself is the row (1, 0,
  // ..., 0) with height 0.
  Eigen::Matrix<double, 6, 6> m = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> rhs = Eigen::Matrix<double, 6, 1>::Zero();
  m(0, 0) = 1;
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d d = (points[s[i]] - P) / scale;
    const double u = d.dot(x), v = d.dot(y);
    Eigen::Matrix<double, 6, 1> row;
    row << 1, u, v, u * u, u * v, v * v;
    m.selfadjointView<Eigen::Lower>().rankUpdate(row);
    rhs += d.dot(z) * row;
  }
  const Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(m.selfadjointView<Eigen::Lower>());
  // Undetermined (the neighbours on a line, or too few directions): the pivots span over 10¹²,
  // JetNormals' bound on the squared Cholesky diagonal.
  const Eigen::Matrix<double, 6, 1> pivots = ldlt.vectorD().cwiseAbs();
  if (ldlt.info() != Eigen::Success || !(pivots.minCoeff() > 1e-12 * pivots.maxCoeff())) return 0;
  const double f = ldlt.solve(rhs)(0) * scale;
  if (!std::isfinite(f) || std::abs(f) > 0.5 * mean) return 0;
  return f;
}

// One projection round on the umbrellas of `points` (see JetSmooth).
Points Project(const Points& points, const Umbrellas& u, double omega, int rings, int threads) {
  const std::size_t n = points.size();
  Points out = points;
  const double cos_omega = std::cos(omega), tan_omega = std::tan(omega);
  ParallelFor(n, threads, 2048, [&](std::size_t begin, std::size_t end) {
    PointId seen[kMaxFitPoints + 1];
    PointId fit[kMaxFitPoints];
    // Membership of `seen` (at most kMaxFitPoints + 1 ids, within the set's load of one half).
    NeighbourSet members(begin, n);
    for (std::size_t i = begin; i < end; ++i) {
      const PointId p = static_cast<PointId>(i);
      if (u.umbrella_count[p] != 1 || u.normals[p].isZero()) continue;
      const Eigen::Vector3f zf = u.normals[p];
      // Breadth first through the rings of one-umbrella points; `seen` holds p and the points
      // reached so far, in the order reached.
      int num_seen = 0;
      auto insert = [&](PointId v) {
        if (members.Insert(p, v)) seen[num_seen++] = v;
      };
      insert(p);
      int ring_begin = 0;
      for (int r = 0; r < rings && num_seen < kMaxFitPoints + 1; ++r) {
        const int ring_end = num_seen;
        for (int k = ring_begin; k < ring_end && num_seen < kMaxFitPoints + 1; ++k) {
          const PointId q = seen[k];
          if (u.umbrella_count[q] != 1) continue;
          const std::size_t uq = u.first_umbrella[q];
          for (std::uint32_t j = u.ring_begin[uq];
               j < u.ring_begin[uq + 1] && num_seen < kMaxFitPoints + 1; ++j) {
            insert(u.ring[j]);
          }
        }
        ring_begin = ring_end;
      }
      // Same sheet: one umbrella whose normal lies within ω of p's, and (the ω filter of §4.1)
      // seen from p under an elevation of at most ω over p's tangent plane. Close parallel
      // sheets have the same normals; the elevation tells the other one apart.
      const Eigen::Vector3d zd = zf.cast<double>().normalized();
      int count = 0;
      for (int k = 1; k < num_seen; ++k) {
        const PointId v = seen[k];
        if (u.umbrella_count[v] != 1 || std::abs(u.normals[v].dot(zf)) < cos_omega) continue;
        const Eigen::Vector3d d = points[v] - points[p];
        const double up = std::abs(d.dot(zd));
        if (up > tan_omega * std::sqrt(std::max(0.0, d.squaredNorm() - up * up))) continue;
        fit[count++] = v;
      }
      if (count < kJetMinNeighbours) continue;
      out[p] = points[p] + JetOffset(points, p, fit, count, zd) * zd;
    }
  });
  return out;
}

}  // namespace

void ValidateJetSmoothing(const JetSmoothingOptions& o) {
  auto fail = [](const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); };
  if (o.iterations < 0 || o.iterations > kMaxJetSmoothing)
    fail("jet smoothing iterations must be in [0, " + std::to_string(kMaxJetSmoothing) + "], got " +
         std::to_string(o.iterations));
  if (o.rings < 1 || o.rings > 4)
    fail("jet smoothing rings must be in [1, 4], got " + std::to_string(o.rings));
  if (o.threads < 0) fail("threads must be >= 0");
}

Points JetSmooth(const Points& points, const UmbrellaOptions& umbrella,
                 const JetSmoothingOptions& options, const ProgressFn& progress) {
  ValidateJetSmoothing(options);
  UmbrellaOptions uo = umbrella;
  uo.threads = options.threads;
  ValidateOptions(uo);
  Points current = points;
  const int rounds = options.iterations;
  // Of a round, the kNN takes about a fifth, the umbrellas the rest (the projection is cheap).
  auto stage = [&](int round, double from, double to) -> ProgressFn {
    if (!progress) return {};
    return [&progress, round, from, to, rounds](double f) {
      return progress((round + from + f * (to - from)) / rounds);
    };
  };
  for (int round = 0; round < rounds; ++round) {
    KnnOptions ko;
    ko.k = uo.k;
    ko.threads = options.threads;
    const KnnGraph knn = ComputeKnn(current, ko, stage(round, 0, 0.2));
    const Umbrellas u = BuildUmbrellas(current, knn, uo, stage(round, 0.2, 1));
    current = Project(current, u, uo.omega, options.rings, options.threads);
  }
  return current;
}

}  // namespace ptsil
