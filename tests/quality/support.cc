#include "support.h"

#include <algorithm>
#include <cmath>
#include <iomanip>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <utility>

namespace ptsil::quality {

double NormalAngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const double na = a.norm(), nb = b.norm();
  if (!(na > 0) || !(nb > 0)) return 90.0;
  const double c = std::min(1.0, std::abs(a.dot(b)) / (na * nb));
  return std::acos(c) * 180.0 / 3.14159265358979323846;
}

double Quantile(std::vector<double> values, double q) {
  if (values.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(values.begin(), values.end());
  const double pos = std::clamp(q, 0.0, 1.0) * static_cast<double>(values.size() - 1);
  const std::size_t lo = static_cast<std::size_t>(std::floor(pos));
  const std::size_t hi = std::min(lo + 1, values.size() - 1);
  return values[lo] + (pos - static_cast<double>(lo)) * (values[hi] - values[lo]);
}

double BoundaryScore::MissedPercent() const {
  return truth == 0 ? 0.0 : 100.0 * static_cast<double>(missed) / static_cast<double>(truth);
}

double BoundaryScore::ExtraPercent() const {
  return truth == 0 ? 0.0 : 100.0 * static_cast<double>(extra) / static_cast<double>(truth);
}

BoundaryScore ScoreBoundary(const std::vector<std::uint8_t>& truth,
                            const std::vector<std::uint8_t>& detected) {
  if (truth.size() != detected.size()) {
    throw std::invalid_argument("ScoreBoundary: " + std::to_string(truth.size()) +
                                " truth flags but " + std::to_string(detected.size()) +
                                " detected flags");
  }
  BoundaryScore s;
  for (std::size_t i = 0; i < truth.size(); ++i) {
    const bool t = truth[i] != 0, d = detected[i] != 0;
    s.truth += t;
    s.detected += d;
    s.missed += t && !d;
    s.extra += d && !t;
  }
  return s;
}

std::string Fixed(double value, int digits) {
  std::ostringstream out;
  out << std::fixed << std::setprecision(digits) << value;
  return out.str();
}

Table::Table(std::string title, std::vector<std::string> header) : title_(std::move(title)) {
  rows_.push_back(std::move(header));
}

void Table::AddRow(std::vector<std::string> row) {
  row.resize(rows_[0].size());
  rows_.push_back(std::move(row));
}

void Table::Print(std::ostream& out) const {
  std::vector<std::size_t> width(rows_[0].size(), 0);
  for (const auto& row : rows_) {
    for (std::size_t c = 0; c < row.size(); ++c) width[c] = std::max(width[c], row[c].size());
  }
  out << "\n" << title_ << "\n";
  for (std::size_t r = 0; r < rows_.size(); ++r) {
    for (std::size_t c = 0; c < rows_[r].size(); ++c) {
      out << (c == 0 ? "" : "  ") << std::setw(static_cast<int>(width[c]))
          << (c == 0 ? std::left : std::right) << rows_[r][c];
    }
    out << "\n";
    if (r == 0) {
      std::size_t total = 0;
      for (std::size_t w : width) total += w + 2;
      out << std::string(total - 2, '-') << "\n";
    }
  }
  out.flush();
}

void Table::PrintMarkdown(std::ostream& out) const {
  out << "\n" << title_ << "\n\n";
  for (std::size_t r = 0; r < rows_.size(); ++r) {
    out << "|";
    for (const std::string& cell : rows_[r]) out << " " << cell << " |";
    out << "\n";
    if (r == 0) {
      out << "|";
      for (std::size_t c = 0; c < rows_[0].size(); ++c) out << (c == 0 ? "---|" : "---:|");
      out << "\n";
    }
  }
  out.flush();
}

}  // namespace ptsil::quality
