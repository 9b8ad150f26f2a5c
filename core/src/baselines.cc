#include "ptsil/baselines.h"

#include <string>

#include <Eigen/Eigenvalues>

#include "ptsil/error.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

constexpr std::size_t kPcaBlock = 4096;

}  // namespace

PcaResult ComputePca(const Points& points, const KnnGraph& knn, const PcaOptions& options) {
  const std::size_t n = points.size();
  if (knn.size() != n || knn.distances.size() != knn.neighbors.size()) {
    throw Error(ErrorCode::kInvalidArgument, "pca: the kNN graph has " +
                                                 std::to_string(knn.size()) + " rows for " +
                                                 std::to_string(n) + " points");
  }
  if (options.k < 0 || options.k > knn.k) {
    throw Error(ErrorCode::kInvalidArgument, "pca: k must be in [0, " + std::to_string(knn.k) +
                                                 "] (the graph's k), got " +
                                                 std::to_string(options.k));
  }
  const int k = options.k == 0 ? knn.k : options.k;

  PcaResult result;
  result.normals.resize(n);
  result.surface_variation.resize(n);
  // Points are visited in the graph's spatial order, so the neighbours' coordinates are mostly
  // in cache; in input order nearly every neighbour is a cache miss.
  const bool spatial = knn.spatial_order.size() == n;
  ParallelFor(n, options.threads, kPcaBlock, [&](std::size_t begin, std::size_t end) {
    for (std::size_t s = begin; s < end; ++s) {
      const std::size_t i = spatial ? knn.spatial_order[s] : s;
      if (i >= n) {
        throw Error(ErrorCode::kInvalidArgument, "pca: the kNN graph's spatial order holds id " +
                                                     std::to_string(i) + " out of range");
      }
      const PointId* row = knn.Row(static_cast<PointId>(i));
      // Coordinates relative to p keep the covariance accurate far from the origin.
      const Eigen::Vector3d& p = points[i];
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      Eigen::Matrix3d outer = Eigen::Matrix3d::Zero();
      for (int j = 0; j < k; ++j) {
        const PointId q = row[j];
        if (q >= n) {
          throw Error(ErrorCode::kInvalidArgument, "pca: point " + std::to_string(i) +
                                                       " has neighbour id " + std::to_string(q) +
                                                       " out of range");
        }
        const Eigen::Vector3d d = points[q] - p;
        sum += d;
        outer.noalias() += d * d.transpose();
      }
      const double count = k + 1;  // p itself contributes d = 0
      const Eigen::Vector3d mean = sum / count;
      const Eigen::Matrix3d covariance = outer / count - mean * mean.transpose();
      const double trace = covariance.trace();
      if (!(trace > 0)) {
        result.normals[i] = Eigen::Vector3f::Zero();
        result.surface_variation[i] = 0;
        continue;
      }
      Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
      solver.computeDirect(covariance);
      // Eigenvalues come sorted increasingly; rounding can make the smallest slightly negative.
      const double lambda0 = std::max(0.0, solver.eigenvalues()[0]);
      result.normals[i] = solver.eigenvectors().col(0).normalized().cast<float>();
      result.surface_variation[i] = static_cast<float>(lambda0 / trace);
    }
  });
  return result;
}

}  // namespace ptsil
