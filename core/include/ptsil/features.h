#pragma once

// Sharp-feature weights from the umbrellas (paper §5, after the ESOD operator of Hubeli & Gross).

#include <vector>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Per point, in [0, 1]: the largest unoriented dihedral angle acos|n_i·n_j| between two faces of
/// its umbrellas that share a radial edge p–q (adjacent faces of one umbrella, and faces of
/// different umbrellas of p meeting at q), divided by π/2. 0 on flat umbrellas and for points
/// without umbrellas or with a single face. View-independent; computed on `threads` threads.
std::vector<float> FeatureWeights(const Points& points, const Umbrellas& umbrellas,
                                  int threads = 0);

/// FeatureWeights for one point.
float FeatureWeight(const Points& points, const Umbrellas& umbrellas, PointId p);

}  // namespace ptsil
