#include "call_limits.h"

namespace ptsil::server {

std::string ClientOf(const grpc::CallbackServerContext& context) {
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  if (it != metadata.end()) return "token " + std::string(it->second.data(), it->second.size());
  // "ipv4:127.0.0.1:5432", "ipv6:[::1]:5432": the address without the port.
  const std::string peer = context.peer();
  const std::size_t colon = peer.rfind(':');
  return colon == std::string::npos ? peer : peer.substr(0, colon);
}

Slots::Slots(int total, int per_client, std::string what, std::string total_flag,
             std::string client_flag)
    : total_(total),
      per_client_(per_client),
      what_(std::move(what)),
      total_flag_(std::move(total_flag)),
      client_flag_(std::move(client_flag)) {}

grpc::Status Slots::Acquire(const std::string& client) {
  std::lock_guard<std::mutex> lock(mu_);
  int& mine = by_client_[client];
  if (mine >= per_client_) {
    if (mine == 0) by_client_.erase(client);
    ++rejected_client_;
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "this client has " + std::to_string(per_client_) + " " + what_ +
                            ", the limit (" + client_flag_ + ")");
  }
  if (used_ >= total_) {
    if (mine == 0) by_client_.erase(client);
    ++rejected_total_;
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                        "the server has " + std::to_string(total_) + " " + what_ + ", the limit (" +
                            total_flag_ + ")");
  }
  ++mine;
  ++used_;
  return grpc::Status::OK;
}

void Slots::Release(const std::string& client) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = by_client_.find(client);
  if (it == by_client_.end()) return;
  --used_;
  if (--it->second == 0) by_client_.erase(it);
}

int Slots::used() const {
  std::lock_guard<std::mutex> lock(mu_);
  return used_;
}

std::map<std::string, std::uint64_t> Slots::rejections() const {
  std::lock_guard<std::mutex> lock(mu_);
  return {{total_flag_, rejected_total_}, {client_flag_, rejected_client_}};
}

}  // namespace ptsil::server
