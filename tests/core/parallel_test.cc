#include "ptsil/parallel.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <mutex>
#include <set>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

namespace ptsil {
namespace {

TEST(ResolveThreadsTest, ZeroMeansAllCoresAndExplicitCountsStay) {
  const int all = ResolveThreads(0);
  EXPECT_GE(all, 1);
  const unsigned hardware = std::thread::hardware_concurrency();
  if (hardware > 0) {
    EXPECT_EQ(all, static_cast<int>(hardware));
  }
  EXPECT_EQ(ResolveThreads(1), 1);
  EXPECT_EQ(ResolveThreads(3), 3);
  EXPECT_GE(ResolveThreads(-2), 1);
}

TEST(ParallelForTest, CoversEveryIndexExactlyOnce) {
  for (std::size_t n : {0u, 1u, 2u, 7u, 64u, 1000u, 4097u}) {
    for (std::size_t grain : {0u, 1u, 3u, 64u, 5000u}) {
      for (int threads : {0, 1, 2, 3, 8}) {
        SCOPED_TRACE("n=" + std::to_string(n) + " grain=" + std::to_string(grain) +
                     " threads=" + std::to_string(threads));
        std::vector<std::atomic<int>> hits(n);
        std::atomic<int> calls{0};
        std::atomic<bool> bad_block{false};
        const std::size_t g = grain == 0 ? 1 : grain;
        ParallelFor(n, threads, grain, [&](std::size_t begin, std::size_t end) {
          ++calls;
          // Blocks are contiguous, start on a grain boundary and hold at most `grain` items.
          if (begin >= end || end > n || begin % g != 0 || end - begin > g) bad_block = true;
          for (std::size_t i = begin; i < end && i < n; ++i) ++hits[i];
        });
        EXPECT_FALSE(bad_block);
        EXPECT_EQ(calls.load(), static_cast<int>((n + g - 1) / g));
        for (std::size_t i = 0; i < n; ++i) ASSERT_EQ(hits[i].load(), 1) << "index " << i;
      }
    }
  }
}

TEST(ParallelForTest, RunsOnSeveralThreadsWhenAsked) {
  std::mutex mutex;
  std::set<std::thread::id> ids;
  std::atomic<int> waiting{0};
  // Each of the two blocks waits until the other has started (up to 10 s, for a busy machine),
  // which can only happen when they run concurrently on two threads.
  ParallelFor(2, 2, 1, [&](std::size_t, std::size_t) {
    {
      std::lock_guard<std::mutex> lock(mutex);
      ids.insert(std::this_thread::get_id());
    }
    ++waiting;
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
    while (waiting.load() < 2 && std::chrono::steady_clock::now() < deadline) {
      std::this_thread::yield();
    }
  });
  EXPECT_EQ(ids.size(), 2u);
  EXPECT_EQ(waiting.load(), 2);
}

TEST(ParallelForTest, PropagatesTheExceptionAndStops) {
  for (int threads : {1, 2, 4}) {
    SCOPED_TRACE("threads=" + std::to_string(threads));
    std::atomic<std::size_t> items{0};
    try {
      ParallelFor(100000, threads, 10, [&](std::size_t begin, std::size_t end) {
        if (begin <= 500 && 500 < end) throw std::runtime_error("item 500 failed");
        items += end - begin;
      });
      FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_STREQ(e.what(), "item 500 failed");
    }
    // Workers stop taking blocks after the failure instead of finishing all 10000.
    EXPECT_LT(items.load(), 100000u);
  }
}

TEST(ParallelForTest, RethrowsOnlyOneOfSeveralExceptions) {
  for (int threads : {1, 2, 3}) {
    try {
      ParallelFor(64, threads, 1, [&](std::size_t begin, std::size_t) {
        throw std::runtime_error("block " + std::to_string(begin));
      });
      FAIL() << "no exception";
    } catch (const std::runtime_error& e) {
      EXPECT_EQ(std::string(e.what()).rfind("block ", 0), 0u) << e.what();
    }
  }
}

}  // namespace
}  // namespace ptsil
