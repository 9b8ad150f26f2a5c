#pragma once

// The cap on connections (--max-connections, --max-connections-per-client): gRPC's and the web
// endpoint's together, kept below the open-file limit so that idle sockets can never take the
// descriptors the server needs for its files and for new clients.
//
// gRPC 1.51's C++ server has no setting for this (GRPC_ARG_MAX_ALLOWED_INCOMING_CONNECTIONS came
// in a later release), but it calls the socket mutator of its channel arguments
// (ChannelArguments::SetSocketMutator, GRPC_ARG_SOCKET_MUTATOR) on every socket it accepts,
// before it reads from it, with the usage GRPC_FD_SERVER_CONNECTION_USAGE. The cap is such a
// mutator: it counts the accepted connections that are still open (by descriptor and socket
// inode, so it sees them closed) overall and per peer IP address, and shuts a connection past
// a limit down at once (shutdown(2); gRPC then reads end-of-file and closes it). A mutator must
// not return false: gRPC 1.51 would stop accepting altogether. The web endpoint calls Admit on
// the sockets it accepts and closes a refused one itself.

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>

namespace grpc {
class ServerBuilderOption;
}

namespace ptsil::server {

/// Descriptors the --max-connections default leaves out at least, whatever the open-file limit:
/// a server with all three endpoints holds 16 at start (stdio, log, lock file, listeners, gRPC's
/// and Asio's event descriptors), the metrics endpoint at most kMetricsDescriptors more, and
/// uploads and snapshot loads a file or two each.
constexpr int kMinReservedDescriptors = 128;

/// The --max-connections default: 7/8 of the open-file limit (RLIMIT_NOFILE, after the server
/// raised it), and at least kMinReservedDescriptors below it (half of a limit below twice that).
int DefaultMaxConnections();

/// Connections accepted and still open, overall and by peer address. Thread-safe.
class ConnectionCap {
 public:
  ConnectionCap(int total, int per_client);

  /// A newly accepted socket: returns whether it is kept (counted) or must be refused.
  bool Admit(int fd);
  /// Connections counted now (closed ones are dropped first).
  int open();
  /// Connections refused so far because --max-connections was reached ...
  std::uint64_t refused_total() const;
  /// ... and because their address had --max-connections-per-client open.
  std::uint64_t refused_per_client() const;
  int total() const { return total_; }
  int per_client() const { return per_client_; }

  /// A ServerBuilder option that installs the cap as the server's socket mutator.
  static std::unique_ptr<grpc::ServerBuilderOption> Option(std::shared_ptr<ConnectionCap> cap);

 private:
  struct Open {
    std::uint64_t inode;
    std::string peer;
  };
  void DropClosed();  // under mu_

  const int total_, per_client_;
  mutable std::mutex mu_;
  std::map<int, Open> open_;  // by descriptor
  std::map<std::string, int> by_peer_;
  std::uint64_t refused_total_ = 0, refused_per_client_ = 0;
  std::chrono::steady_clock::time_point last_scan_, last_client_warning_, last_total_warning_;
};

}  // namespace ptsil::server
