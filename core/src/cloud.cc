#include "ptsil/cloud.h"

#include <cmath>
#include <string>

#include "ptsil/error.h"

namespace ptsil {

void ValidatePoints(const Points& points) {
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) {
      throw Error(ErrorCode::kInvalidArgument,
                  "point " + std::to_string(i) + " has a non-finite coordinate (NaN or Inf)");
    }
  }
}

Bounds ComputeBounds(const Points& points) {
  Bounds b;
  if (points.empty()) return b;
  b.min = b.max = points[0];
  for (const auto& p : points) {
    b.min = b.min.cwiseMin(p);
    b.max = b.max.cwiseMax(p);
  }
  return b;
}

}  // namespace ptsil
