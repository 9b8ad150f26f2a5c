#pragma once

// The web endpoint (--http-listen): HTTP/1.1 and WebSocket for browsers, on Boost.Beast.
//   GET /                                the viewer (client/web, compiled into the binary)
//   GET /v1/datasets                     ListDatasetsResponse in the proto's JSON mapping
//   GET /v1/datasets/{name}/points       the points for drawing (PointsPayload's layout)
//   GET /v1/datasets/{name}/silhouettes  WebSocket: binary frames, ViewRequest in and
//                                        SilhouetteDelta out, served by a ViewSession exactly like
//                                        the gRPC StreamSilhouettes stream
// Errors are HTTP statuses with a JSON body {"code": "NOT_FOUND", "message": "..."}, or a
// WebSocket close with code 4000 + the HTTP status (HttpStatusOf) and the message as reason.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include <grpcpp/support/status.h>

#include "auth.h"
#include "call_limits.h"
#include "ptsil/silhouette.h"
#include "registry.h"
#include "worker_pool.h"

namespace ptsil::server {

class ConnectionCap;

/// The HTTP status for a gRPC status code: INVALID_ARGUMENT 400, UNAUTHENTICATED 401,
/// PERMISSION_DENIED 403, NOT_FOUND 404, ALREADY_EXISTS 409, FAILED_PRECONDITION 409,
/// RESOURCE_EXHAUSTED 429, CANCELLED 499, UNAVAILABLE 503, DEADLINE_EXCEEDED 504, others 500.
int HttpStatusOf(grpc::StatusCode code);

/// WebSocket close codes besides 4000 + HttpStatusOf(code).
constexpr int kCloseNormal = 1000;       // the viewer closed, or the server is done
constexpr int kCloseUnsupported = 1003;  // a text frame: frames must be binary
constexpr int kCloseBadPayload = 1007;   // a binary frame that is no serialized ViewRequest
constexpr int kCloseTooBig = 1009;       // a frame above the receive limit

/// GET /v1/datasets/{name}/points: little-endian, every array 4-byte aligned, 16 + 29·n bytes:
///   offset 0       char[4]     magic "PTSP"
///   offset 4       uint32      version (1)
///   offset 8       uint32      n, the number of points (ids 0 .. n-1)
///   offset 12      uint32      0 (reserved)
///   offset 16      float32[3n] x y z per point
///   offset 16+12n  float32[3n] nx ny nz per point: unit, unoriented normal of the main umbrella
///                              (Umbrellas::normals; 0 0 0 for a point without one)
///   offset 16+24n  float32[n]  sharp-feature weight in [0, 1] (paper §5)
///   offset 16+28n  uint8[n]    flags: bit 0 trusted, bit 1 boundary, bit 2 multi-umbrella
///                              (sharp feature), as ExportChunk.flags
std::string PointsPayload(const SilhouetteEngine& engine);

/// What the endpoint reports as it serves (Metrics implements it for --metrics-listen). Called
/// from the I/O threads and the compute workers at once: implementations are thread-safe.
class WebObserver {
 public:
  virtual ~WebObserver() = default;
  /// An HTTP answer sent: `path` is the request's class ("viewer" for the page and its assets,
  /// "datasets", "points", "silhouettes", "other"), `status` the HTTP status (101 for an accepted
  /// WebSocket upgrade).
  virtual void HttpRequest(const char* path, int status) = 0;
  /// A WebSocket view stream began (the upgrade request arrived) or ended (its session is gone).
  virtual void StreamOpened() = 0;
  virtual void StreamClosed() = 0;
  /// The view stream's end, as its ViewSession finished it.
  virtual void StreamFinished(grpc::StatusCode code) = 0;
  /// A WebSocket closed with `code`, sent by the server or the viewer (`by_server`); 1006 when
  /// the connection ended without a close frame.
  virtual void WebSocketClosed(int code, bool by_server) = 0;
  /// A frame received from a viewer (any frame, also one then refused).
  virtual void FrameReceived() = 0;
  /// A delta sent to a viewer (its server_ms and coalesced views).
  virtual void DeltaSent(double server_ms, std::uint64_t coalesced) = 0;
};

struct WebOptions {
  std::string listen;                     // HOST:PORT; port 0 picks a free one (see port())
  int threads = 2;                        // threads running the HTTP and WebSocket I/O
  std::size_t max_frame_bytes = 4 << 20;  // per incoming WebSocket frame
  std::size_t max_send_bytes = 64 << 20;  // per delta, as the gRPC stream
  double idle_timeout_s = 300;            // a connection with no traffic is closed
  bool insecure = false;                  // allow a non-loopback address (plaintext HTTP)
  std::shared_ptr<WebObserver> observer;  // told of requests, streams and frames; may be null
  std::shared_ptr<ConnectionCap> cap;     // admits each accepted connection (with gRPC's); may
                                          // be null
};

class WebEndpoint {
 public:
  /// `compute` computes the deltas, `auth` (if set) decides who may read, `streams` are the view
  /// stream slots the gRPC service counts too. All must outlive the endpoint.
  WebEndpoint(WebOptions options, const Registry* registry, WorkerPool* compute,
              const TokenAuth* auth, Slots* streams);
  /// Shutdown().
  ~WebEndpoint();
  WebEndpoint(const WebEndpoint&) = delete;
  WebEndpoint& operator=(const WebEndpoint&) = delete;

  /// Binds and starts serving. Throws Error(kInvalidArgument) for a malformed address,
  /// Error(kFailedPrecondition) for a non-loopback one without `insecure`, or one that cannot be
  /// bound.
  void Start();
  /// The bound TCP port (after Start).
  int port() const;
  /// Stops accepting, ends every WebSocket with 4503 (the server is shutting down), waits up to
  /// `grace_seconds` for them, then stops the I/O threads. Idempotent.
  void Shutdown(double grace_seconds = 5.0);

  struct Impl;  // sockets, sessions and threads (web_endpoint.cc)

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace ptsil::server
