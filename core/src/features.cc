#include "ptsil/features.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <utility>

#include "ptsil/parallel.h"

namespace ptsil {

float FeatureWeight(const Points& points, const Umbrellas& umbrellas, PointId p) {
  // Faces of p keyed by the two neighbours they touch: faces sharing a key share edge p–key.
  struct Touch {
    PointId q;
    Eigen::Vector3d normal;
  };
  std::vector<Touch> touches;
  const std::size_t first = umbrellas.first_umbrella[p];
  for (std::size_t u = first; u < first + umbrellas.umbrella_count[p]; ++u) {
    ForEachFace(umbrellas, u, [&](PointId o, PointId a, PointId b) {
      const Eigen::Vector3d n = (points[a] - points[o]).cross(points[b] - points[o]);
      const double len = n.norm();
      if (len == 0) return;  // a degenerate face has no plane
      touches.push_back({a, n / len});
      touches.push_back({b, n / len});
    });
  }
  std::sort(touches.begin(), touches.end(),
            [](const Touch& x, const Touch& y) { return x.q < y.q; });
  double best_cos = 1;
  for (std::size_t i = 0; i < touches.size();) {
    std::size_t j = i;
    while (j < touches.size() && touches[j].q == touches[i].q) ++j;
    for (std::size_t x = i; x < j; ++x) {
      for (std::size_t y = x + 1; y < j; ++y) {
        best_cos = std::min(best_cos, std::abs(touches[x].normal.dot(touches[y].normal)));
      }
    }
    i = j;
  }
  const double angle = std::acos(std::clamp(best_cos, 0.0, 1.0));
  return static_cast<float>(std::clamp(angle / (kPi / 2), 0.0, 1.0));
}

std::vector<float> FeatureWeights(const Points& points, const Umbrellas& umbrellas, int threads) {
  std::vector<float> w(umbrellas.num_points(), 0.0f);
  ParallelFor(w.size(), threads, 2048, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      w[i] = FeatureWeight(points, umbrellas, static_cast<PointId>(i));
    }
  });
  return w;
}

}  // namespace ptsil
