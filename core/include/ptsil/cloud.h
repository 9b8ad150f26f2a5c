#pragma once

#include <cstdint>
#include <functional>
#include <vector>

#include <Eigen/Core>

namespace ptsil {

/// A point's id: its 0-based index in input order, forever.
using PointId = std::uint32_t;

/// Points in input order; index i is point id i. 24 bytes per point.
using Points = std::vector<Eigen::Vector3d>;

/// Progress and cancellation for long computations: called with the fraction done in [0, 1];
/// returning false cancels the computation, which then throws Error(kCancelled).
using ProgressFn = std::function<bool(double)>;

/// Throws Error(kInvalidArgument) naming the first point with a NaN or infinite coordinate.
void ValidatePoints(const Points& points);

/// Axis-aligned bounding box of the points (empty box for no points).
struct Bounds {
  Eigen::Vector3d min = Eigen::Vector3d::Constant(0.0);
  Eigen::Vector3d max = Eigen::Vector3d::Constant(0.0);
  Eigen::Vector3d Center() const { return 0.5 * (min + max); }
  double Diagonal() const { return (max - min).norm(); }
};
Bounds ComputeBounds(const Points& points);

}  // namespace ptsil
