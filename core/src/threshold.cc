#include "ptsil/threshold.h"

#include <cmath>
#include <string>

#include "ptsil/error.h"
#include "ptsil/parallel.h"

namespace ptsil {

bool IsThresholdSilhouette(const Eigen::Vector3d& p, const Eigen::Vector3f& n,
                           const Eigen::Vector3d& eye, double t) {
  const Eigen::Vector3d nd = n.cast<double>();
  const double nn = nd.norm();
  if (nn == 0) return false;
  const Eigen::Vector3d d = eye - p;
  const double dn = d.norm();
  if (dn == 0) return false;
  return std::abs(nd.dot(d)) < t * nn * dn;
}

std::vector<PointId> ThresholdSilhouette(const Points& points,
                                         const std::vector<Eigen::Vector3f>& normals,
                                         const Eigen::Vector3d& eye, double t, int threads) {
  if (normals.size() != points.size()) {
    throw Error(ErrorCode::kInvalidArgument, "threshold: " + std::to_string(normals.size()) +
                                                 " normals for " + std::to_string(points.size()) +
                                                 " points");
  }
  if (!(t >= 0 && t <= 1)) {
    throw Error(ErrorCode::kInvalidArgument,
                "threshold: t = " + std::to_string(t) + " is not in [0, 1]");
  }
  if (!eye.allFinite()) {
    throw Error(ErrorCode::kInvalidArgument, "threshold: the eye has a non-finite coordinate");
  }
  const std::size_t n = points.size();
  constexpr std::size_t kGrain = 8192;
  std::vector<std::vector<PointId>> blocks((n + kGrain - 1) / kGrain);
  ParallelFor(n, threads, kGrain, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      if (IsThresholdSilhouette(points[i], normals[i], eye, t)) {
        blocks[begin / kGrain].push_back(static_cast<PointId>(i));
      }
    }
  });
  std::vector<PointId> out;
  for (const auto& b : blocks) out.insert(out.end(), b.begin(), b.end());
  return out;
}

}  // namespace ptsil
