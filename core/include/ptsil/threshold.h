#pragma once

// Normal thresholding (Zakaria & Seidel; the paper's baseline): p is on the silhouette for eye e
// iff the view ray is nearly tangent, |n_p·(e − p)| < t·|e − p|.

#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"

namespace ptsil {

/// Whether a point at `p` with unit (unoriented) normal `n` is a thresholding silhouette for eye
/// e and threshold t (the sine of the largest grazing angle, in [0, 1]). A zero normal (no
/// estimate) or an eye at p is never a silhouette.
bool IsThresholdSilhouette(const Eigen::Vector3d& p, const Eigen::Vector3f& n,
                           const Eigen::Vector3d& eye, double t);

/// Sorted ids of the thresholding silhouette; `normals` has one entry per point (umbrella normals,
/// Umbrellas::normals, or PCA normals from baselines.h). Throws Error(kInvalidArgument) when the
/// sizes differ, t is not in [0, 1] or the eye is not finite.
std::vector<PointId> ThresholdSilhouette(const Points& points,
                                         const std::vector<Eigen::Vector3f>& normals,
                                         const Eigen::Vector3d& eye, double t, int threads = 1);

}  // namespace ptsil
