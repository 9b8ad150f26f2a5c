#pragma once

// Prometheus metrics (--metrics-listen HOST:PORT, text format at /metrics): RPCs by method and
// status code, open streams by method, the time each silhouette delta took, coalesced views (each
// by transport: gRPC or the web endpoint's WebSockets), the web endpoint's HTTP answers, WebSocket
// frames and close codes, uploads in flight, resident bytes per dataset, refusals by limit
// (connection caps included), and the connections the caps count.
// prometheus-cpp stays behind this header.

#include <memory>
#include <string>
#include <vector>

#include <grpcpp/support/server_interceptor.h>

namespace ptsil::server {

class ConnectionCap;
class Registry;
class SilhouettesService;
class WebObserver;

// /metrics is served by civetweb 1.15 (Debian 12's, under prometheus-cpp's Exposer), which has
// no accept hook for the connection cap; instead its descriptors are bounded. Each worker serves
// one connection at a time and waits at most kMetricsRequestTimeoutMs for its request (keep-alive
// is off); accepted connections wait in a queue of kMetricsQueue, and while that is full the accept
// thread holds one more and stops accepting. Connections beyond those wait in the kernel's
// listen backlog, which costs no descriptor.
constexpr int kMetricsThreads = 2;
constexpr int kMetricsQueue = 2;
constexpr int kMetricsRequestTimeoutMs = 2000;
/// The most descriptors the metrics endpoint holds: its listener and the connections above.
constexpr int kMetricsDescriptors = 1 + kMetricsThreads + kMetricsQueue + 1;

class Metrics {
 public:
  /// Serves /metrics on `listen` (HOST:PORT, port 0 = any free one) for `registry` and
  /// `service`, which must outlive it, and `cap` (may be null). Throws
  /// Error(kFailedPrecondition) if the address cannot be bound.
  Metrics(const std::string& listen, const Registry* registry, const SilhouettesService* service,
          std::shared_ptr<ConnectionCap> cap);
  ~Metrics();
  Metrics(const Metrics&) = delete;
  Metrics& operator=(const Metrics&) = delete;

  /// The bound TCP port.
  int port() const;
  /// For ServerBuilder::experimental().SetInterceptorCreators: counts every call, its status
  /// and, for view streams, each delta sent.
  std::vector<std::unique_ptr<grpc::experimental::ServerInterceptorFactoryInterface>>
  InterceptorFactories();
  /// For WebOptions::observer: counts the web endpoint's requests, WebSockets and frames.
  std::shared_ptr<WebObserver> web_observer();

  struct Impl;

 private:
  std::shared_ptr<Impl> impl_;
};

}  // namespace ptsil::server
