#pragma once

// Internal to core: the small set of ids one point's gathering has looked at (a fan's rings, some
// tens of ids), for passes that visit every point in turn.

#include <algorithm>
#include <cstddef>
#include <cstdint>

#include "ptsil/cloud.h"

namespace ptsil {

/// Open addressing over 256 slots, each tagged with the point it was filled for, so nothing is
/// cleared between points: a slot counts only while its tag is the current point. Keep the load
/// at one half or less (at most 128 ids per point).
class NeighbourSet {
 public:
  static constexpr int kBits = 8;
  static constexpr int kSlots = 1 << kBits;

  /// The points of the block [begin, end) a thread visits; `n` the number of points. The tags
  /// start as an id no point of the block has.
  NeighbourSet(std::size_t begin, std::size_t n) {
    std::fill(owner_, owner_ + kSlots, static_cast<PointId>(begin == 0 ? n : 0));
  }

  /// Adds q to point p's set; false when it was there already.
  bool Insert(PointId p, PointId q) {
    std::uint32_t h = (q * 2654435761u) >> (32 - kBits);
    while (owner_[h] == p) {
      if (id_[h] == q) return false;
      h = (h + 1) & (kSlots - 1);
    }
    owner_[h] = p;
    id_[h] = q;
    return true;
  }

 private:
  PointId id_[kSlots];
  PointId owner_[kSlots];
};

}  // namespace ptsil
