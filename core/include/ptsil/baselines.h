#pragma once

// Baselines the umbrella reconstruction is measured against: local PCA (principal component
// analysis) of each point's k-neighbourhood, the classical way to estimate normals and to flag
// sharp features on a point cloud.

#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/knn.h"

namespace ptsil {

/// Options for the PCA baseline.
struct PcaOptions {
  int k = 0;        // neighbours per point (the point itself is added): 0 = all of the graph's k;
                    // more than the graph's k is an error
  int threads = 0;  // worker threads, 0 = all cores
};

/// Per-point PCA of the neighbourhood {p} ∪ Q_k(p), indexed by PointId (n entries each).
/// With λ0 ≤ λ1 ≤ λ2 the eigenvalues of the neighbourhood's covariance (about its centroid):
struct PcaResult {
  /// Unit eigenvector of λ0, unoriented (its sign is arbitrary but deterministic). Zero when
  /// the neighbourhood is a single location (all points coincide), where no plane is defined.
  std::vector<Eigen::Vector3f> normals;
  /// Surface variation λ0 / (λ0 + λ1 + λ2) (Pauly et al. 2002), dimensionless in [0, 1/3]: 0 on a
  /// plane, growing at edges and corners; 0 when all points coincide.
  std::vector<float> surface_variation;
};

/// PCA normals and surface variation of every point on the given kNN graph (the graph of
/// `points`). Results are identical for any thread count. Throws Error(kInvalidArgument) when
/// the graph does not match the points or options.k is out of range.
PcaResult ComputePca(const Points& points, const KnnGraph& knn, const PcaOptions& options = {});

}  // namespace ptsil
