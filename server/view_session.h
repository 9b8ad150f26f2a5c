#pragma once

// The view stream's logic, shared by every transport (the gRPC StreamSilhouettes stream, the web
// endpoint's WebSocket): the newest view wins, skipped views are counted in `coalesced`, a worker
// computes each delta against the set this stream last sent, one write is in flight at a time,
// and method, threshold, arcs or boundary changes resync.

#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/support/status.h>

#include "ptsil/silhouette.h"
#include "ptsil/v1/ptsil.pb.h"
#include "registry.h"
#include "worker_pool.h"

namespace ptsil::server {

/// A validated view: what a tracker or a one-off extraction needs.
struct ViewSpec {
  Eigen::Vector3d eye = Eigen::Vector3d::Zero();
  SilhouetteMethod method = SilhouetteMethod::kSgs;
  double threshold = 0.1;  // for kThreshold, (0, 1)
  bool arcs = false;
  BoundaryMode boundary = BoundaryMode::kNone;

  bool SameConfig(const ViewSpec& o) const {
    return method == o.method && threshold == o.threshold && arcs == o.arcs &&
           boundary == o.boundary;
  }
};

/// A view's fields checked: throws Error(kInvalidArgument) whose message starts with `where` and
/// names the field (missing or non-finite eye, unknown method or boundary, threshold outside
/// (0, 1)).
ViewSpec ParseView(const std::string& where, bool has_eye, const v1::Vec3& eye, int method,
                   bool has_threshold, double threshold, bool arcs, int boundary);

/// The engine of a READY dataset. Throws Error(kInvalidArgument) for an empty name, NOT_FOUND
/// for an unknown one, FAILED_PRECONDITION (or DATA_LOSS) for a dataset that is not READY.
std::shared_ptr<const SilhouetteEngine> ReadyEngine(const Registry& registry,
                                                    const std::string& name);

/// Appends `arcs` flattened, [p0, q0, p1, q1, ...], as the wire sends them.
void AppendArcs(const std::vector<Arc>& arcs, google::protobuf::RepeatedField<std::uint32_t>* out);

/// Where a ViewSession's answers go: one transport's stream.
class ViewSink {
 public:
  virtual ~ViewSink() = default;
  /// Sends `delta` to the viewer, then calls ViewSession::WriteDone. `delta` stays valid until
  /// then. Called on a worker thread, never twice without a WriteDone between.
  virtual void Write(const v1::SilhouetteDelta& delta) = 0;
  /// Ends the stream with `status` (OK after the client closed its side and every pending view was
  /// answered). Called once, when no write is in flight; the session calls the sink no more.
  virtual void Finish(const grpc::Status& status) = 0;
};

/// One viewer's stream. Thread-safe; owned through std::shared_ptr (worker jobs hold it).
class ViewSession : public std::enable_shared_from_this<ViewSession> {
 public:
  /// `pool` computes the deltas; a delta larger than `max_bytes` (serialized) ends the stream with
  /// RESOURCE_EXHAUSTED. `sink` must outlive the session's call of its Finish.
  static std::shared_ptr<ViewSession> Create(const Registry* registry, WorkerPool* pool,
                                             std::size_t max_bytes, ViewSink* sink);

  /// Binds the stream to a dataset before its first view (the WebSocket names it in its path):
  /// OK, or the status ReadyEngine throws. Views must then leave `dataset` empty or repeat it.
  grpc::Status Open(const std::string& dataset);
  /// A view read from the client; it replaces the pending one. Returns false once the stream has
  /// failed (a bad view ends it with INVALID_ARGUMENT naming the seq and field): stop reading.
  bool Receive(const v1::ViewRequest& request);
  /// The client closed its side: the pending view is answered, then the stream ends with OK.
  void ReadsDone();
  /// The sink's write finished (`ok` false: the viewer is gone).
  void WriteDone(bool ok);
  /// Ends the stream with `status` (not OK) as soon as no computation or write is in flight;
  /// a pending view is dropped. Ignored once the stream has an error.
  void Cancel(const grpc::Status& status);

 private:
  struct Pending {
    std::uint64_t seq = 0;
    ViewSpec view;
    bool resync = false;
    bool rice = false;  // ID_ENCODING_RICE: the id lists go in the *_rice bytes fields
  };

  ViewSession(const Registry* registry, WorkerPool* pool, std::size_t max_bytes, ViewSink* sink)
      : registry_(registry), pool_(pool), max_bytes_(max_bytes), sink_(sink) {}
  void Accept(const v1::ViewRequest& request);       // under mu_
  void Advance(std::unique_lock<std::mutex>& lock);  // under mu_: compute, or Finish
  void Compute(const Pending& p, std::uint32_t coalesced);

  const Registry* registry_;
  WorkerPool* pool_;
  const std::size_t max_bytes_;
  ViewSink* sink_;
  std::mutex mu_;
  std::string dataset_;
  std::shared_ptr<const SilhouetteEngine> engine_;
  std::optional<Pending> pending_;
  std::uint32_t coalesced_ = 0;
  bool computing_ = false;
  bool write_in_flight_ = false;
  bool reads_done_ = false;
  bool finished_ = false;
  std::optional<grpc::Status> error_;
  // Owned by whichever worker runs Compute (one at a time: computing_).
  std::unique_ptr<SilhouetteTracker> tracker_;
  ViewSpec config_;
  v1::SilhouetteDelta response_;
};

}  // namespace ptsil::server
