#pragma once

#include <condition_variable>
#include <deque>
#include <functional>
#include <mutex>
#include <thread>
#include <vector>

namespace ptsil::server {

/// A fixed set of threads running submitted jobs in FIFO order, so that blocking or long work
/// (preprocessing, silhouette updates) stays off gRPC's reactor threads.
class WorkerPool {
 public:
  /// Starts `threads` workers (at least 1).
  explicit WorkerPool(int threads);
  /// Stop(), then joins the workers.
  ~WorkerPool();
  WorkerPool(const WorkerPool&) = delete;
  WorkerPool& operator=(const WorkerPool&) = delete;

  /// Queues a job; returns false (and drops it) once Stop() was called.
  bool Submit(std::function<void()> job);
  /// Refuses new jobs, lets the queued ones run, and joins the workers. Idempotent.
  void Stop();

 private:
  void Run();

  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<std::function<void()>> jobs_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace ptsil::server
