#pragma once

// ptsil-server assembled: options → registry + service + gRPC server. Used by main.cc and, in
// process, by the service tests and benchmarks.

#include <cstddef>
#include <functional>
#include <memory>
#include <string>

#include "auth.h"
#include "call_limits.h"
#include "registry.h"

namespace grpc {
class Server;
class ServerBuilder;
}  // namespace grpc

namespace ptsil::server {

struct ServerOptions {
  std::string listen = "127.0.0.1:50051";  // HOST:PORT; port 0 picks a free one (see port())
  std::string http_listen;  // the web endpoint's HOST:PORT (viewer, JSON, WebSocket); empty = off
  std::string data_dir = "./ptsil-data";
  std::string store;  // the shared snapshot store (see RegistryOptions::store); empty = none
  bool demo = true;   // generate the built-in `demo` dataset
  std::size_t demo_points = 100000;     // its approximate size
  int threads = 0;                      // preprocessing and stream workers, 0 = all cores
  std::size_t max_points = 10'000'000;  // per dataset
  std::size_t max_datasets = 64;
  std::size_t max_receive_bytes = 4 << 20;  // per incoming message (Ingest chunks)
  std::size_t max_send_bytes = 64 << 20;    // per outgoing message (deltas, silhouettes)
  std::string tls_cert;        // PEM certificate chain file; with tls_key, serve TLS only
  std::string tls_key;         // PEM private key file of tls_cert
  std::string tls_client_ca;   // PEM CA file: require client certificates it signed (mTLS)
  std::string auth_tokens;     // "ROLE TOKEN" lines (see TokenAuth); empty = no authentication
  bool reflection = false;     // offer gRPC server reflection
  bool insecure = false;       // allow a non-loopback listen address without TLS and tokens
  std::string metrics_listen;  // HOST:PORT for Prometheus text at /metrics; empty = none
  Limits limits;               // uploads, streams, queued calls, idle connections
  /// Test hook, see RegistryOptions::before_preprocess.
  std::function<void(const std::string&)> before_preprocess;
};

class Server {
 public:
  /// Reads the auth tokens and takes the data directory's lock (see Registry); throws
  /// Error(kInvalidArgument) for an unusable tokens file (see TokenAuth::Reload), or if another
  /// server holds the lock.
  explicit Server(ServerOptions options);
  /// Shutdown().
  ~Server();
  Server(const Server&) = delete;
  Server& operator=(const Server&) = delete;

  /// Loads the stored datasets, queues the demo, and starts serving. Throws
  /// Error(kInvalidArgument) for a malformed listen address (or http_listen), TLS files that cannot
  /// be read or a TLS option without the others it needs, Error(kFailedPrecondition) for a
  /// non-loopback address without TLS and tokens (unless `insecure`), or if the address cannot be
  /// bound (also when another process listens on the port: SO_REUSEPORT is off).
  void Start();
  /// The bound TCP port (after Start).
  int port() const { return port_; }
  /// The bound metrics port (after Start), 0 without metrics_listen.
  int metrics_port() const;
  /// The web endpoint's bound TCP port (after Start), 0 without http_listen.
  int http_port() const;
  /// Graceful stop: reports NOT_SERVING, refuses uploads and cancels preprocessing, lets running
  /// calls end (up to `grace_seconds`, then cancels them), and joins every worker. Idempotent.
  void Shutdown(double grace_seconds = 5.0);
  Registry& registry() { return *registry_; }
  /// Reads the auth tokens file again (on SIGHUP); on failure logs why and keeps the tokens in
  /// force. Returns whether the new tokens were taken. False without --auth-tokens.
  bool ReloadTokens();

 private:
  void StartMetrics(grpc::ServerBuilder* builder);

  struct Impl;
  ServerOptions options_;
  std::unique_ptr<TokenAuth> auth_;
  std::unique_ptr<Registry> registry_;
  std::unique_ptr<Impl> impl_;
  int port_ = 0;
  bool running_ = false;
};

}  // namespace ptsil::server
