#pragma once

// Metrics shared by the quality tests: angles between unoriented normals, order statistics,
// the paper's Table 1 boundary measure, and plain-text tables for the quality report.

#include <cstddef>
#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace ptsil::quality {

/// Angle in degrees, in [0, 90], between the lines spanned by a and b (normals are unoriented).
/// 90 when either vector is zero (a missing normal counts as the worst possible one).
double NormalAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b);

/// The q-quantile (q in [0, 1]) of the values by linear interpolation between order statistics;
/// NaN for no values.
double Quantile(std::vector<double> values, double q);
inline double Median(std::vector<double> values) { return Quantile(std::move(values), 0.5); }

/// The paper's Table 1 measure: detected boundary points against the true ones.
struct BoundaryScore {
  std::size_t truth = 0;         // true boundary points
  std::size_t detected = 0;      // points flagged as boundary
  std::size_t missed = 0;        // true but not flagged
  std::size_t extra = 0;         // flagged but not true
  double MissedPercent() const;  // missed / truth, in %
  double ExtraPercent() const;   // extra / truth, in %
};

/// Compares per-point flags (nonzero: boundary) with the truth; both of the same length.
BoundaryScore ScoreBoundary(const std::vector<std::uint8_t>& truth,
                            const std::vector<std::uint8_t>& detected);

/// `value` with `digits` digits after the point.
std::string Fixed(double value, int digits);

/// A plain-text table with a title, a header row and aligned columns.
class Table {
 public:
  Table(std::string title, std::vector<std::string> header);
  void AddRow(std::vector<std::string> row);
  void Print(std::ostream& out) const;
  /// The same as a markdown table, the title as a paragraph above it.
  void PrintMarkdown(std::ostream& out) const;

 private:
  std::string title_;
  std::vector<std::vector<std::string>> rows_;  // rows_[0] is the header
};

}  // namespace ptsil::quality
