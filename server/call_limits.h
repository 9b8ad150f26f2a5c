#pragma once

// Limits that hold under abuse: counters of uploads, view streams and queued calls, overall and
// per client, each refusal a RESOURCE_EXHAUSTED that names its flag.

#include <cstddef>
#include <cstdint>
#include <map>
#include <mutex>
#include <string>

#include <grpcpp/server_context.h>
#include <grpcpp/support/status.h>

#include "memory_budget.h"

namespace ptsil::server {

/// The limits, each with its ptsil-server flag.
struct Limits {
  int max_uploads = 8;                   // --max-uploads: Ingest streams in flight, overall
  int max_uploads_per_client = 2;        // --max-uploads-per-client
  double upload_idle_timeout_s = 30;     // --upload-idle-timeout: no chunk for this long: cancelled
  double upload_min_rate = 1 << 20;      // --upload-min-rate (bytes/s), checked once an upload is
                                         // older than upload_idle_timeout_s
  int max_streams = 4096;                // --max-streams: open view streams, overall
  int max_streams_per_client = 2048;     // --max-streams-per-client
  int max_streams_per_connection = 256;  // --max-streams-per-connection (HTTP/2 setting); calls
                                         // beyond it wait on the client for a free slot
  int max_queued_calls = 256;            // --max-queued-calls: GetSilhouette calls waiting or
                                         // running, overall
  int max_queued_calls_per_client = 32;  // --max-queued-calls-per-client
  double idle_timeout_s = 300;           // --idle-timeout: a connection without calls is closed
  int max_connections = 0;               // --max-connections: open gRPC and web connections;
                                         // 0 = DefaultMaxConnections()
  int max_connections_per_client = 0;    // --max-connections-per-client (by IP address); 0 = half
                                         // of max_connections
  // --silhouette-page: ids per GetSilhouette answer (and half as many arcs), at most 400000.
  std::uint32_t silhouette_page_ids = 400000;
  // --memory-budget (bytes, 0 = none): resident datasets plus bytes of uploads in flight.
  std::uint64_t memory_budget = DefaultMemoryBudget();
};

/// Who a call comes from for the per-client limits: its bearer token when it has one, else its
/// peer's IP address (without the port).
std::string ClientOf(const grpc::CallbackServerContext& context);

/// Slots of one kind, at most `total` overall and `per_client` per client. Thread-safe.
class Slots {
 public:
  /// `what` names the slots ("uploads in flight"), `total_flag` and `client_flag` the flags.
  Slots(int total, int per_client, std::string what, std::string total_flag,
        std::string client_flag);
  /// Takes a slot for `client`, or returns RESOURCE_EXHAUSTED naming the limit that is full.
  grpc::Status Acquire(const std::string& client);
  void Release(const std::string& client);
  /// Slots held now.
  int used() const;
  /// Refusals so far, by the flag of the limit that refused.
  std::map<std::string, std::uint64_t> rejections() const;

 private:
  const int total_, per_client_;
  const std::string what_, total_flag_, client_flag_;
  mutable std::mutex mu_;
  int used_ = 0;
  std::map<std::string, int> by_client_;
  std::uint64_t rejected_total_ = 0, rejected_client_ = 0;
};

}  // namespace ptsil::server
