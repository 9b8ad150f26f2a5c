#pragma once

// The memory budget (--memory-budget): what resident datasets hold plus what uploads in flight
// have received may not exceed it. Uploads reserve as their bytes arrive, so a header's claim
// costs nothing; a chunk that would pass the budget fails the upload with RESOURCE_EXHAUSTED.

#include <cstddef>
#include <cstdint>
#include <functional>
#include <mutex>
#include <string>

#include <grpcpp/support/status.h>

namespace ptsil::server {

/// Preprocessing's transient memory per point, above the points themselves: the peak of the kNN
/// graph, the umbrella passes and the engine's index build, measured by
/// `ptsil-bench-preprocess-memory` (at most 533 B per point on uniform tori and Fibonacci spheres
/// of 10^5 to 10^6 points, 2 threads), with a margin. The server reserves it from the end of an
/// upload until the dataset's preprocessing ends.
inline constexpr std::uint64_t kPreprocessBytesPerPoint = 640;

/// What preprocessing `points` points reserves against the budget.
inline std::uint64_t PreprocessReserve(std::size_t points) {
  return kPreprocessBytesPerPoint * points;
}

/// 3/4 of the machine's physical memory (the --memory-budget default), 0 if unknown.
std::uint64_t DefaultMemoryBudget();

class MemoryBudget {
 public:
  /// `limit` in bytes, 0 = no budget; `resident` returns the bytes the datasets hold now.
  MemoryBudget(std::uint64_t limit, std::function<std::uint64_t()> resident);

  /// Reserves `bytes` more for an upload, or returns RESOURCE_EXHAUSTED naming --memory-budget
  /// and the numbers, saying what needs them (`what`, e.g. "this chunk"; nothing reserved then).
  grpc::Status Reserve(std::uint64_t bytes, const std::string& what = "this chunk");
  /// Gives back bytes an upload reserved (when it ends, stored or not).
  void Release(std::uint64_t bytes);
  std::uint64_t limit() const { return limit_; }
  /// Bytes uploads in flight hold.
  std::uint64_t reserved() const;
  /// Refusals so far.
  std::uint64_t rejections() const;

 private:
  const std::uint64_t limit_;
  const std::function<std::uint64_t()> resident_;
  mutable std::mutex mu_;
  std::uint64_t reserved_ = 0;
  std::uint64_t rejections_ = 0;
};

}  // namespace ptsil::server
