#include "ptsil/failover.h"

#include <algorithm>

#include <grpcpp/support/status.h>

namespace ptsil {

bool Reconnectable(int code, bool cancelled_here) {
  return code == grpc::StatusCode::UNAVAILABLE || code == grpc::StatusCode::UNKNOWN ||
         (code == grpc::StatusCode::CANCELLED && !cancelled_here);
}

Backoff::Backoff(std::chrono::milliseconds initial, std::chrono::milliseconds max)
    : initial_(initial),
      max_(std::max(max, initial)),
      nominal_(initial),
      random_(std::random_device{}()) {}

std::chrono::milliseconds Backoff::Next() {
  std::uniform_real_distribution<double> jitter(0.8, 1.2);
  const auto wait = std::chrono::milliseconds(
      static_cast<long long>(static_cast<double>(nominal_.count()) * jitter(random_)));
  nominal_ = std::min(max_, nominal_ * 2);
  return wait;
}

}  // namespace ptsil
