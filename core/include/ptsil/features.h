#pragma once

// Sharp-feature weights from the umbrellas (paper §5, after the ESOD operator of Hubeli & Gross).

#include <vector>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Per point, in [0, 1]: the paper's ESOD weight (§5), an unoriented angle acos|n_i·n_j| divided
/// by π/2, made robust to badly shaped umbrellas. Each umbrella's normal is the unit
/// area-weighted mean of its face normals. A point's weight is the largest of
///  - the angle between two of its umbrellas (partial ones, or its first one and a held fan,
///    held_faces.h: a crease by construction), and
///  - the second-largest edge angle of the point, over two kinds of edge angle:
///    * per link p–q (q in a ring of p, or p in a ring of q): the angle between the umbrella of p
///      holding q and the umbrella of q holding p (the most parallel pair when either holds
///      several; when one side does not hold the other, any of that side's umbrellas), and
///    * per radial edge p–q: the largest dihedral angle between faces of p's umbrellas that share
///      it, counting only well-shaped faces (smallest angle ≥ 15°: slivers on anisotropic rings
///      have arbitrary normals), and the same edge seen from its other end, for q in a ring of p:
///      the dihedral angle at q–p between the well-shaped faces on either side of it in one of
///      q's umbrellas, and the largest between the boundary faces of q's partial umbrellas that
///      end at p.
/// The second-largest rather than the largest, so that one bad face or neighbour does not set the
/// weight: an angle counts when a second edge, or the umbrella at the edge's other end, confirms
/// it (a sharp edge p–q is a feature of p even where p has no second one). 0 on flat umbrellas
/// and for points without umbrellas. View-independent; identical for any `threads` (0 = all
/// cores).
std::vector<float> FeatureWeights(const Points& points, const Umbrellas& umbrellas,
                                  int threads = 0);

/// FeatureWeights of the points `ids` only, in their order: the same values, at a cost that grows
/// with their neighbourhoods (and one pass over the umbrellas), not with the cloud.
std::vector<float> FeatureWeightsOf(const Points& points, const Umbrellas& umbrellas,
                                    const std::vector<PointId>& ids, int threads = 0);

}  // namespace ptsil
