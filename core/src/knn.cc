#include "ptsil/knn.h"

#include <sys/mman.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <cstring>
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
constexpr std::size_t kPrefetchAhead = 8;

// Resizes an empty vector to n value-initialised elements. Large buffers are first marked for
// transparent huge pages: first-touching the graph's arrays with 4 KiB pages costs more than the
// queries on some virtual machines, and huge pages also spare TLB misses on the scattered row
// writes. Only a hint; nothing depends on it being honoured.
template <typename T>
void ResizeLarge(std::vector<T>& v, std::size_t n) {
#ifdef MADV_HUGEPAGE
  constexpr std::size_t kHugePage = std::size_t(2) << 20;
  if (v.capacity() == 0 && n * sizeof(T) >= 2 * kHugePage) {
    v.reserve(n);
    const auto page = static_cast<std::uintptr_t>(sysconf(_SC_PAGESIZE));
    const auto start = reinterpret_cast<std::uintptr_t>(v.data());
    const std::uintptr_t first = (start + page - 1) & ~(page - 1);
    const std::uintptr_t last = (start + n * sizeof(T)) & ~(page - 1);
    if (last > first) madvise(reinterpret_cast<void*>(first), last - first, MADV_HUGEPAGE);
  }
#endif
  v.resize(n);
}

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

// The quantisation of MortonOrder: 2^21 cells a side over the bounding box's largest side. The
// grid is a cube (one scale for all axes), so a flat cloud is not stretched along its thin axis.
// Halved coordinates keep max - min finite for any finite input.
struct MortonGrid {
  explicit MortonGrid(const Bounds& bounds) : lo(0.5 * bounds.min) {
    const double half_extent = (0.5 * bounds.max - lo).maxCoeff();
    scale = half_extent > 0 ? kMortonMax / half_extent : 0.0;
  }
  std::uint32_t Cell(const Eigen::Vector3d& p, int axis) const {
    const double q = (0.5 * p[axis] - lo[axis]) * scale;
    return static_cast<std::uint32_t>(std::min<double>(std::max(q, 0.0), kMortonMax));
  }
  std::uint64_t Code(const Eigen::Vector3d& p) const {
    std::uint64_t code = 0;
    for (int axis = 0; axis < 3; ++axis) code |= Spread21(Cell(p, axis)) << axis;
    return code;
  }
  Eigen::Vector3d lo;
  double scale = 0;
};

// Morton order of already validated points.
std::vector<PointId> MortonOrderValidated(const Points& points, const Bounds& bounds, int threads) {
  const std::size_t n = points.size();
  std::vector<PointId> order;
  ResizeLarge(order, n);
  if (n == 0) return order;
  const MortonGrid grid(bounds);
  std::vector<MortonKey> keys;
  ResizeLarge(keys, n);
  ParallelFor(n, threads, kMortonBlock, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i)
      keys[i] = {grid.Code(points[i]), static_cast<PointId>(i)};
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
    std::size_t i = count_;
    if (i == k_) {
      // nanoflann compares a whole leaf against the bound it had on entering the leaf, so d2
      // may be beyond the current k-th entry.
      const double last = out_d2_[k_ - 1];
      if (d2 > last || (d2 == last && id > out_ids_[k_ - 1])) return true;
      --i;  // the current k-th entry drops out
    } else {
      ++count_;
    }
    for (; i > 0 && out_d2_[i - 1] > d2; --i) {
      out_d2_[i] = out_d2_[i - 1];
      out_ids_[i] = out_ids_[i - 1];
    }
    for (; i > 0 && out_d2_[i - 1] == d2 && out_ids_[i - 1] > id; --i) {
      out_d2_[i] = out_d2_[i - 1];
      out_ids_[i] = out_ids_[i - 1];
    }
    out_d2_[i] = d2;
    out_ids_[i] = id;
    if (count_ == k_) worst_ = NextUp(out_d2_[k_ - 1]);
    return true;
  }

 private:
  // The next double above a non-negative x: incrementing the bit pattern.
  static double NextUp(double x) {
    std::uint64_t bits;
    std::memcpy(&bits, &x, sizeof bits);
    ++bits;
    std::memcpy(&x, &bits, sizeof bits);
    return x;
  }

  std::size_t k_;
  std::uint32_t self_;
  const PointId* ids_;
  PointId* out_ids_;
  double* out_d2_;
  std::size_t count_ = 0;
  double worst_ = std::numeric_limits<double>::infinity();
};

void CheckK(int k) {
  if (k < 1) {
    throw Error(ErrorCode::kInvalidArgument, "knn: k must be at least 1, got " + std::to_string(k));
  }
}

}  // namespace

std::vector<PointId> MortonOrder(const Points& points, int threads) {
  ValidatePoints(points);
  return MortonOrderValidated(points, ComputeBounds(points), threads);
}

KnnGraph ComputeKnn(const Points& points, const KnnOptions& options, const ProgressFn& progress) {
  CheckK(options.k);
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
  const Bounds bounds = ComputeBounds(points);

  KnnGraph graph;
  graph.spatial_order = MortonOrderValidated(points, bounds, threads);
  if (n < 2) return graph;
  if (!std::isfinite((bounds.max - bounds.min).squaredNorm())) {
    throw Error(ErrorCode::kInvalidArgument,
                "knn: the points' bounding box is too large (squared distances overflow a "
                "double); scale the cloud");
  }
  const std::size_t k = std::min<std::size_t>(options.k, n - 1);
  graph.k = static_cast<int>(k);
  ResizeLarge(graph.neighbors, n * k);
  ResizeLarge(graph.distances, n * k);

  // The tree is built over a Morton-sorted copy, which keeps the build's partitioning and every
  // leaf's points close in memory. Queries then run in the tree's leaf order (Morton order
  // refined by the k-d split), so consecutive queries walk the same leaves.
  const std::vector<PointId>& order = graph.spatial_order;
  Points tree_points;
  ResizeLarge(tree_points, n);
  ParallelFor(n, threads, kMortonBlock, [&](std::size_t begin, std::size_t end) {
    for (std::size_t j = begin; j < end; ++j) tree_points[j] = points[order[j]];
  });
  const PointArray array{tree_points.data(), n, bounds};
  Tree tree(3, array, nanoflann::KDTreeSingleIndexAdaptorParams(options.leaf_size));
  const std::vector<std::uint32_t>& leaf_order = tree.vAcc;  // tree position -> Morton position

  std::atomic<bool> cancelled{false};
  std::size_t done = 0;  // guarded by progress_mutex
  std::mutex progress_mutex;
  ParallelFor(n, threads, kQueryBlock, [&](std::size_t begin, std::size_t end) {
    if (cancelled.load(std::memory_order_relaxed)) {
      throw Error(ErrorCode::kCancelled, "knn: cancelled");
    }
    std::vector<double> d2(k);
    for (std::size_t t = begin; t < end; ++t) {
      // Rows are written in input order, i.e. scattered: fetching a row a few queries ahead
      // hides most of that latency.
      if (t + kPrefetchAhead < end) {
        const std::size_t ahead = std::size_t(order[leaf_order[t + kPrefetchAhead]]) * k;
        __builtin_prefetch(graph.neighbors.data() + ahead, 1);
        __builtin_prefetch(graph.neighbors.data() + ahead + k - 1, 1);
        __builtin_prefetch(graph.distances.data() + ahead, 1);
        __builtin_prefetch(graph.distances.data() + ahead + k - 1, 1);
      }
      const std::uint32_t j = leaf_order[t];
      const PointId id = order[j];
      PointId* row = graph.neighbors.data() + std::size_t(id) * k;
      ExactKnnResult result(k, j, order.data(), row, d2.data());
      tree.findNeighbors(result, tree_points[j].data(), nanoflann::SearchParams());
      if (result.size() != k) {
        throw Error(ErrorCode::kInternal, "knn: point " + std::to_string(id) + " found only " +
                                              std::to_string(result.size()) + " of " +
                                              std::to_string(k) + " neighbours");
      }
      float* row_distances = graph.distances.data() + std::size_t(id) * k;
      for (std::size_t i = 0; i < k; ++i) row_distances[i] = static_cast<float>(std::sqrt(d2[i]));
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

KnnGraph ComputeKnnOf(const Points& points, const KnnGraph& graph,
                      const std::vector<PointId>& queries, int k, int threads) {
  CheckK(k);
  const std::size_t n = points.size();
  if (graph.spatial_order.size() != n || (graph.k > 0 && graph.size() != n)) {
    throw Error(ErrorCode::kInvalidArgument, "knn: the graph has " +
                                                 std::to_string(graph.spatial_order.size()) +
                                                 " points, the cloud " + std::to_string(n));
  }
  KnnGraph wide;
  if (queries.empty() || n < 2) return wide;
  ValidatePoints(points);
  for (const PointId q : queries) {
    if (q >= n) {
      throw Error(ErrorCode::kInvalidArgument, "knn: query point " + std::to_string(q) +
                                                   " out of range (" + std::to_string(n) +
                                                   " points)");
    }
  }
  const std::size_t kk = std::min<std::size_t>(k, n - 1);
  wide.k = static_cast<int>(kk);
  wide.neighbors.resize(queries.size() * kk);
  wide.distances.resize(queries.size() * kk);
  const std::vector<PointId>& order = graph.spatial_order;
  const MortonGrid grid(ComputeBounds(points));
  // The Morton codes along the order, computed once: each query bisects the order 54 times or
  // more (two bounds for each of 27 cells), and a code costs far more than a comparison.
  std::vector<std::uint64_t> codes;
  ResizeLarge(codes, n);
  ParallelFor(n, threads, kMortonBlock, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) codes[i] = grid.Code(points[order[i]]);
  });
  // The points of the Morton order whose codes lie in [first, last): a grid cell at any level is
  // one such range.
  auto range = [&](std::uint64_t first, std::uint64_t last) {
    const auto b = std::lower_bound(codes.begin(), codes.end(), first);
    const auto e = std::lower_bound(b, codes.end(), last);
    return std::make_pair(order.begin() + (b - codes.begin()), order.begin() + (e - codes.begin()));
  };
  ParallelFor(queries.size(), threads, 16, [&](std::size_t begin, std::size_t end) {
    std::vector<std::pair<double, PointId>> found;
    for (std::size_t i = begin; i < end; ++i) {
      const PointId id = queries[i];
      const Eigen::Vector3d& p = points[id];
      const std::uint32_t cell[3] = {grid.Cell(p, 0), grid.Cell(p, 1), grid.Cell(p, 2)};
      // Start at cells about as wide as the graph's k-th distance; double until the block of
      // 3 × 3 × 3 cells about p holds kk points nearer than any point outside it can be.
      const double start = graph.k == 0 ? 0.0
                           : graph.distances.size() == graph.neighbors.size()
                               ? graph.RowDistances(id)[graph.k - 1]
                               : (points[graph.Row(id)[graph.k - 1]] - p).norm();
      int level = 0;
      while (level < kMortonBits && grid.scale > 0 &&
             2.0 * std::ldexp(1.0, level) / grid.scale < start)
        ++level;
      for (;; ++level) {
        found.clear();
        const std::uint32_t top = kMortonMax >> level;
        std::uint32_t lo[3], hi[3];
        for (int axis = 0; axis < 3; ++axis) {
          const std::uint32_t c = cell[axis] >> level;
          lo[axis] = c > 0 ? c - 1 : 0;
          hi[axis] = std::min(c + 1, top);
        }
        for (std::uint32_t z = lo[2]; z <= hi[2]; ++z)
          for (std::uint32_t y = lo[1]; y <= hi[1]; ++y)
            for (std::uint32_t x = lo[0]; x <= hi[0]; ++x) {
              const std::uint64_t first = (Spread21(x) | Spread21(y) << 1 | Spread21(z) << 2)
                                          << (3 * level);
              const auto [b, e] = range(first, first + (std::uint64_t(1) << (3 * level)));
              for (auto it = b; it != e; ++it) {
                if (*it == id) continue;
                double d2 = 0;  // axis by axis, as the tree's metric sums them
                for (int axis = 0; axis < 3; ++axis) {
                  const double d = points[*it][axis] - p[axis];
                  d2 += d * d;
                }
                found.emplace_back(d2, *it);
              }
            }
        // A point outside the block is at least two cells (of halved coordinates) away on some
        // axis; at the top level the block is the whole cube.
        const double safe = grid.scale > 0 ? 2.0 * std::ldexp(1.0, level) / grid.scale : 0.0;
        if (found.size() >= kk) {
          std::nth_element(found.begin(), found.begin() + (kk - 1), found.end());
          if (level >= kMortonBits || found[kk - 1].first < 0.999 * safe * safe) break;
        } else if (level >= kMortonBits) {
          break;
        }
      }
      std::partial_sort(found.begin(), found.begin() + kk, found.end());
      for (std::size_t c = 0; c < kk; ++c) {
        wide.neighbors[i * kk + c] = found[c].second;
        wide.distances[i * kk + c] = static_cast<float>(std::sqrt(found[c].first));
      }
    }
  });
  return wide;
}

}  // namespace ptsil
