#include "ptsil/knn.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <mutex>
#include <string>
#include <utility>

#include <nanoflann.hpp>

#include "ptsil/error.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

constexpr int kMortonBits = 21;
constexpr std::uint32_t kMortonMax = (1u << kMortonBits) - 1;
// Points per ParallelFor block: large enough to amortise the scheduling and the progress call,
// small enough to balance two threads on clouds of a few thousand points.
constexpr std::size_t kQueryBlock = 2048;
constexpr std::size_t kMortonBlock = 1 << 16;

// Spreads the low 21 bits of v so that bit i lands at bit 3i.
std::uint64_t Spread21(std::uint32_t v) {
  std::uint64_t x = v & kMortonMax;
  x = (x | x << 32) & 0x001f00000000ffffull;
  x = (x | x << 16) & 0x001f0000ff0000ffull;
  x = (x | x << 8) & 0x100f00f00f00f00full;
  x = (x | x << 4) & 0x10c30c30c30c30c3ull;
  x = (x | x << 2) & 0x1249249249249249ull;
  return x;
}

struct MortonKey {
  std::uint64_t code;
  PointId id;
  bool operator<(const MortonKey& o) const { return code != o.code ? code < o.code : id < o.id; }
};

// Morton order of already validated points. The grid is a cube (one scale for all axes), so a
// flat cloud is not stretched along its thin axis. Halved coordinates keep max - min finite for
// any finite input.
std::vector<PointId> MortonOrderValidated(const Points& points, int threads) {
  const std::size_t n = points.size();
  std::vector<PointId> order(n);
  if (n == 0) return order;
  const Bounds bounds = ComputeBounds(points);
  const Eigen::Vector3d lo = 0.5 * bounds.min;
  const double half_extent = (0.5 * bounds.max - lo).maxCoeff();
  const double scale = half_extent > 0 ? kMortonMax / half_extent : 0.0;
  std::vector<MortonKey> keys(n);
  ParallelFor(n, threads, kMortonBlock, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      std::uint64_t code = 0;
      for (int axis = 0; axis < 3; ++axis) {
        const double q = (0.5 * points[i][axis] - lo[axis]) * scale;
        const auto cell =
            static_cast<std::uint32_t>(std::min<double>(std::max(q, 0.0), kMortonMax));
        code |= Spread21(cell) << axis;
      }
      keys[i] = {code, static_cast<PointId>(i)};
    }
  });
  // Sort contiguous chunks in parallel, then merge them pairwise: (code, id) keys are unique, so
  // the result is the same for any thread count.
  const std::size_t chunks =
      std::min<std::size_t>(ResolveThreads(threads), std::max<std::size_t>(1, n / kMortonBlock));
  std::vector<std::size_t> cuts(chunks + 1);
  for (std::size_t c = 0; c <= chunks; ++c) cuts[c] = n * c / chunks;
  ParallelFor(chunks, threads, 1, [&](std::size_t begin, std::size_t end) {
    for (std::size_t c = begin; c < end; ++c) {
      std::sort(keys.begin() + cuts[c], keys.begin() + cuts[c + 1]);
    }
  });
  for (std::size_t width = 1; width < chunks; width *= 2) {
    const std::size_t merges = (chunks + 2 * width - 1) / (2 * width);
    ParallelFor(merges, threads, 1, [&](std::size_t begin, std::size_t end) {
      for (std::size_t m = begin; m < end; ++m) {
        const std::size_t first = 2 * width * m;
        const std::size_t middle = std::min(chunks, first + width);
        const std::size_t last = std::min(chunks, first + 2 * width);
        std::inplace_merge(keys.begin() + cuts[first], keys.begin() + cuts[middle],
                           keys.begin() + cuts[last]);
      }
    });
  }
  for (std::size_t i = 0; i < n; ++i) order[i] = keys[i].id;
  return order;
}

// nanoflann's dataset interface over a contiguous array of points.
struct PointArray {
  const Eigen::Vector3d* points;
  std::size_t count;
  Bounds bounds;

  std::size_t kdtree_get_point_count() const { return count; }
  double kdtree_get_pt(std::uint32_t i, std::size_t axis) const { return points[i][axis]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox& bb) const {
    for (int axis = 0; axis < 3; ++axis) {
      bb[axis].low = bounds.min[axis];
      bb[axis].high = bounds.max[axis];
    }
    return true;
  }
};

using Tree = nanoflann::KDTreeSingleIndexAdaptor<
    nanoflann::L2_Simple_Adaptor<double, PointArray, double, std::uint32_t>, PointArray, 3,
    std::uint32_t>;

// The k smallest (squared distance, id) pairs seen, excluding the query point itself, ordered
// lexicographically. worstDist() is nudged just above the k-th distance once full, so nanoflann
// also offers points tied with it and the smaller id wins: the result is the exact kNN under
// (distance, id) order, independent of the tree's shape. Indices are tree (Morton) positions;
// `ids` maps them to input-order ids for the tie break.
class ExactKnnResult {
 public:
  ExactKnnResult(std::size_t k, std::uint32_t self, const PointId* ids, PointId* out_ids,
                 double* out_d2)
      : k_(k), self_(self), ids_(ids), out_ids_(out_ids), out_d2_(out_d2) {}

  double worstDist() const { return worst_; }
  std::size_t size() const { return count_; }
  bool full() const { return count_ == k_; }

  bool addPoint(double d2, std::uint32_t index) {
    if (index == self_) return true;
    const PointId id = ids_[index];
    if (count_ == k_ && !Before(d2, id, out_d2_[k_ - 1], out_ids_[k_ - 1])) return true;
    std::size_t i = std::min(count_, k_ - 1);
    for (; i > 0 && Before(d2, id, out_d2_[i - 1], out_ids_[i - 1]); --i) {
      out_d2_[i] = out_d2_[i - 1];
      out_ids_[i] = out_ids_[i - 1];
    }
    out_d2_[i] = d2;
    out_ids_[i] = id;
    if (count_ < k_) ++count_;
    if (count_ == k_) {
      worst_ = std::nextafter(out_d2_[k_ - 1], std::numeric_limits<double>::infinity());
    }
    return true;
  }

 private:
  static bool Before(double d2, PointId id, double other_d2, PointId other_id) {
    return d2 < other_d2 || (d2 == other_d2 && id < other_id);
  }

  std::size_t k_;
  std::uint32_t self_;
  const PointId* ids_;
  PointId* out_ids_;
  double* out_d2_;
  std::size_t count_ = 0;
  double worst_ = std::numeric_limits<double>::infinity();
};

}  // namespace

std::vector<PointId> MortonOrder(const Points& points, int threads) {
  ValidatePoints(points);
  return MortonOrderValidated(points, threads);
}

KnnGraph ComputeKnn(const Points& points, const KnnOptions& options, const ProgressFn& progress) {
  if (options.k < 1) {
    throw Error(ErrorCode::kInvalidArgument,
                "knn: k must be at least 1, got " + std::to_string(options.k));
  }
  if (options.leaf_size < 1) {
    throw Error(ErrorCode::kInvalidArgument,
                "knn: leaf_size must be at least 1, got " + std::to_string(options.leaf_size));
  }
  const std::size_t n = points.size();
  if (n > std::numeric_limits<PointId>::max()) {
    throw Error(ErrorCode::kResourceExhausted,
                "knn: " + std::to_string(n) + " points exceed the 32-bit point id range");
  }
  ValidatePoints(points);
  const int threads = ResolveThreads(options.threads);

  KnnGraph graph;
  graph.spatial_order = MortonOrderValidated(points, threads);
  if (n < 2) return graph;
  const Bounds bounds = ComputeBounds(points);
  if (!std::isfinite((bounds.max - bounds.min).squaredNorm())) {
    throw Error(ErrorCode::kInvalidArgument,
                "knn: the points' bounding box is too large (squared distances overflow a "
                "double); scale the cloud");
  }
  const std::size_t k = std::min<std::size_t>(options.k, n - 1);
  graph.k = static_cast<int>(k);
  graph.neighbors.resize(n * k);
  graph.distances.resize(n * k);

  // The tree is built over a Morton-sorted copy, so a leaf's points are close in memory and
  // consecutive queries (also in Morton order) walk the same leaves.
  const std::vector<PointId>& order = graph.spatial_order;
  Points sorted(n);
  for (std::size_t j = 0; j < n; ++j) sorted[j] = points[order[j]];
  const PointArray array{sorted.data(), n, bounds};
  Tree tree(3, array, nanoflann::KDTreeSingleIndexAdaptorParams(options.leaf_size));

  std::atomic<bool> cancelled{false};
  std::size_t done = 0;  // guarded by progress_mutex
  std::mutex progress_mutex;
  ParallelFor(n, threads, kQueryBlock, [&](std::size_t begin, std::size_t end) {
    if (cancelled.load(std::memory_order_relaxed)) {
      throw Error(ErrorCode::kCancelled, "knn: cancelled");
    }
    std::vector<double> d2(k);
    for (std::size_t j = begin; j < end; ++j) {
      const PointId id = order[j];
      PointId* row = graph.neighbors.data() + std::size_t(id) * k;
      ExactKnnResult result(k, static_cast<std::uint32_t>(j), order.data(), row, d2.data());
      tree.findNeighbors(result, sorted[j].data(), nanoflann::SearchParams());
      if (result.size() != k) {
        throw Error(ErrorCode::kInternal, "knn: point " + std::to_string(id) + " found only " +
                                              std::to_string(result.size()) + " of " +
                                              std::to_string(k) + " neighbours");
      }
      float* row_distances = graph.distances.data() + std::size_t(id) * k;
      for (std::size_t t = 0; t < k; ++t) row_distances[t] = static_cast<float>(std::sqrt(d2[t]));
    }
    if (progress) {
      // Counting under the lock keeps the reported fractions increasing.
      std::lock_guard<std::mutex> lock(progress_mutex);
      done += end - begin;
      if (!cancelled && !progress(double(done) / double(n))) cancelled = true;
    }
    if (cancelled.load(std::memory_order_relaxed)) {
      throw Error(ErrorCode::kCancelled, "knn: cancelled");
    }
  });
  return graph;
}

}  // namespace ptsil
