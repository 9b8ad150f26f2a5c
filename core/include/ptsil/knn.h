#pragma once

#include <cstdint>
#include <vector>

#include "ptsil/cloud.h"

namespace ptsil {

/// Options for the k-nearest-neighbour graph.
struct KnnOptions {
  int k = 16;          // neighbours per point, the point itself excluded (paper §6: 16)
  int threads = 0;     // worker threads, 0 = all cores
  int leaf_size = 16;  // most points per k-d tree leaf: a speed knob only, the graph does not
                       // depend on it (bench/preprocess_bench.cc --leaf-sizes measures it)
};

/// The k nearest neighbours of every point, the point itself excluded, in input-order ids.
/// Row i (neighbors[i*k .. i*k+k)) lists point i's neighbours by increasing distance, ties broken
/// by smaller id, so the graph is deterministic. Exact duplicates of a point appear as neighbours
/// at distance 0. When the cloud has fewer than k+1 points, k is reduced to n-1.
struct KnnGraph {
  int k = 0;
  std::vector<PointId> neighbors;  // n*k ids
  std::vector<float> distances;    // n*k Euclidean distances (not squared)
  /// Point ids in spatial (Morton) order: passes iterate in this order for cache locality.
  std::vector<PointId> spatial_order;

  std::size_t size() const { return k == 0 ? spatial_order.size() : neighbors.size() / k; }
  const PointId* Row(PointId i) const { return neighbors.data() + std::size_t(i) * k; }
  const float* RowDistances(PointId i) const { return distances.data() + std::size_t(i) * k; }
};

/// Builds the kNN graph with a nanoflann k-d tree over the points in Morton order, querying them
/// in the tree's leaf order (spatially coherent) on options.threads threads. The graph is exact:
/// row i holds the k smallest (distance, id) pairs over all other points, whatever the thread count
/// or leaf size. Clouds of 0 or 1 points give k = 0 and no neighbours. `progress` is called about
/// every few thousand points, from worker threads but never concurrently; returning false makes
/// ComputeKnn throw Error(kCancelled). Throws Error(kInvalidArgument) for k < 1, leaf_size < 1,
/// non-finite points (naming the first one) or a bounding box so large that squared distances
/// overflow.
KnnGraph ComputeKnn(const Points& points, const KnnOptions& options = {},
                    const ProgressFn& progress = {});

/// The k nearest neighbours of the points `queries` only, exactly as ComputeKnn would list them
/// (k reduced to n−1 for small clouds): row i belongs to queries[i]. `graph` is the cloud's kNN
/// graph: its Morton order is searched cell by cell (no second k-d tree), from cells about as
/// wide as the graph's k-th distance (`distances` may be empty). For the few points that need a
/// wider neighbourhood than the graph's. Throws Error(kInvalidArgument) for k < 1, a query out of
/// range or a graph of another cloud.
KnnGraph ComputeKnnOf(const Points& points, const KnnGraph& graph,
                      const std::vector<PointId>& queries, int k, int threads = 0);

/// Point ids sorted by the Morton code of their position quantised on a 2^21 grid over the
/// bounding cube (the bounding box's largest side on every axis; ties by id), computed on
/// `threads` threads (0 = all cores). Throws Error(kInvalidArgument) for non-finite points.
std::vector<PointId> MortonOrder(const Points& points, int threads = 0);

}  // namespace ptsil
