#pragma once

#include <cstddef>
#include <functional>

namespace ptsil {

/// Number of worker threads to use for `threads` as given by a caller: 0 means all hardware
/// threads; the result is at least 1.
int ResolveThreads(int threads);

/// Runs body(begin, end) over [0, n) split into contiguous blocks of `grain` items, on up to
/// `threads` threads (0 = all cores). Blocks are handed out dynamically, so callers must make each
/// item's result independent of which thread ran it; every ptsil pass does, which keeps results
/// identical for any thread count. Exceptions from body are rethrown (the first one) after all
/// threads stop.
void ParallelFor(std::size_t n, int threads, std::size_t grain,
                 const std::function<void(std::size_t begin, std::size_t end)>& body);

}  // namespace ptsil
