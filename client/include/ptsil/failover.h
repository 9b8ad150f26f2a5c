#pragma once

// How a client rides out the loss of the server behind a stream (a replica killed or restarted
// behind the balancer, see deploy/cluster.sh): which failures are worth a new stream, and the
// backoff between attempts.

#include <chrono>
#include <random>

namespace ptsil {

/// Whether a call that ended with gRPC status `code` may work if made again: UNAVAILABLE (the
/// server is gone or restarting, the balancer has no replica now, or the dataset is loading on
/// the replica that now serves it); CANCELLED unless this client cancelled the call itself, and
/// UNKNOWN ("No status received": the stream ended without the server's status), which is what
/// a balancer gives the client when the replica behind its stream dies (HAProxy resets the
/// stream with CANCEL, or ends it without trailers). ptsil-server itself never answers UNKNOWN
/// or CANCELLED.
bool Reconnectable(int code, bool cancelled_here);

/// Exponential backoff with jitter: `initial`, then twice as long each time up to `max`, each
/// wait drawn in [0.8, 1.2] of its nominal value.
class Backoff {
 public:
  explicit Backoff(std::chrono::milliseconds initial = std::chrono::milliseconds(50),
                   std::chrono::milliseconds max = std::chrono::milliseconds(1000));
  /// The next wait.
  std::chrono::milliseconds Next();
  /// Starts again from `initial` (after a success).
  void Reset() { nominal_ = initial_; }

 private:
  std::chrono::milliseconds initial_, max_, nominal_;
  std::minstd_rand random_;
};

}  // namespace ptsil
