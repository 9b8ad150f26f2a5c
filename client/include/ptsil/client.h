#pragma once

// ptsil's C++ client library: uploads, dataset calls, export, one-off silhouettes and view
// streams that apply deltas and expose the current set. Every call throws ClientError on failure.

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/connection.h"
#include "ptsil/failover.h"
#include "ptsil/silhouette.h"
#include "ptsil/status_code_name.h"
#include "ptsil/umbrella.h"
#include "ptsil/v1/ptsil.grpc.pb.h"

namespace grpc {
class Channel;
class ClientContext;
}  // namespace grpc

namespace ptsil {

/// A failed call: the gRPC status code and the server's message.
class ClientError : public std::runtime_error {
 public:
  ClientError(int code, const std::string& message);
  /// The grpc::StatusCode as an int (e.g. 5 = NOT_FOUND).
  int code() const { return code_; }
  /// The status code's name, e.g. "NOT_FOUND".
  const char* code_name() const;

 private:
  int code_;
};

/// Everything Export returns, in point-id order. Umbrellas are stored as in the core structure
/// (first_umbrella / umbrella_count index owner / ring_begin / ring / open), so ForEachFace works.
struct ExportedDataset {
  Points points;
  std::vector<float> feature;  // per point, [0, 1]
  Umbrellas umbrellas;         // normals, flags and counts always; rings with include_umbrellas
};

/// A delta's lists, whichever IdEncoding carried them.
struct DeltaLists {
  std::vector<PointId> added, removed;
  std::vector<Arc> arcs_added, arcs_removed;
};

/// Reads a delta's lists from its plain or its Rice-coded fields. Throws ClientError(INTERNAL)
/// for a malformed list or a delta that fills both kinds of field.
DeltaLists DecodeDelta(const v1::SilhouetteDelta& delta);

/// Applies one delta to a stream's sorted ids and arcs: clears them first if `delta.resync()`,
/// then removes and adds. Throws ClientError(INTERNAL) unless it applies exactly (removes only
/// held items, adds only new ones, and ends at the sizes the server states). Returns the number
/// of ids the delta carried (added plus removed).
std::size_t ApplyDelta(const v1::SilhouetteDelta& delta, std::vector<PointId>* ids,
                       std::vector<Arc>* arcs);

/// The metadata key every call about a dataset carries, its value the dataset's name: a
/// balancer in front of several replicas routes on it (deploy/cluster/haproxy.cfg.in).
inline constexpr char kDatasetMetadataKey[] = "x-ptsil-dataset";
/// Adds "x-ptsil-dataset: `dataset`" to a call's metadata.
void AddDatasetMetadata(grpc::ClientContext* context, const std::string& dataset);

/// The wire values of the core enums.
v1::Method MethodToProto(SilhouetteMethod method);
v1::Boundary BoundaryToProto(BoundaryMode boundary);

/// Per-stream view settings.
struct ViewOptions {
  SilhouetteMethod method = SilhouetteMethod::kSgs;
  std::optional<double> threshold;              // for kThreshold, (0, 1); unset = the server's 0.1
  bool arcs = false;                            // also track consensus arcs
  BoundaryMode boundary = BoundaryMode::kNone;  // how boundary edges count (kSgs; see sgs.h)
  bool compact_ids = true;  // ask for ID_ENCODING_RICE deltas (false: the plain repeated fields)
  // When the stream fails Reconnectable()-ly (its replica died, see failover.h), open a new one
  // with backoff and send it the newest view asking for a resync, for up to this long without an
  // answer; 0 = never: the failure ends the stream.
  double reconnect_timeout_s = 30;
};

/// One StreamSilhouettes stream. Not thread-safe; Send and Receive may be interleaved freely
/// (e.g. several Sends, then Receives), the server answers the newest pending view.
/// A stream that fails Reconnectable()-ly reconnects by itself inside Receive (see
/// ViewOptions::reconnect_timeout_s): the next delta is then the resync answer to the newest view
/// sent (views sent before it whose answers were lost are not answered: count answers by seq).
class ViewStream {
 public:
  ~ViewStream();
  ViewStream(const ViewStream&) = delete;
  ViewStream& operator=(const ViewStream&) = delete;

  /// Sends a view; `resync` asks for the full set. Returns false if the stream is already broken
  /// for good (Receive / Close then report why); a view that a failing stream could not take is
  /// kept for its reconnection.
  bool Send(const Eigen::Vector3d& eye, std::uint64_t seq, bool resync = false);
  /// Waits for the next delta and applies it to silhouette() / arcs(). Returns false when the
  /// server has ended the stream (then call Close for the status). Throws ClientError if the
  /// delta does not apply (removes an id not held, adds one already held).
  bool Receive(v1::SilhouetteDelta* delta);
  /// Send, then Receive: the delta that answers `eye`.
  v1::SilhouetteDelta Update(const Eigen::Vector3d& eye, std::uint64_t seq, bool resync = false);
  /// Half-closes, drains the remaining deltas (applying them) and checks the final status.
  /// Throws ClientError unless it is OK. Idempotent.
  void Close();

  /// The current silhouette, sorted ids.
  const std::vector<PointId>& silhouette() const { return silhouette_; }
  /// The current consensus arcs, sorted pairs (when tracked).
  const std::vector<Arc>& arcs() const { return arcs_; }
  /// How many times the stream was opened again after a failure.
  std::uint64_t reconnects() const { return reconnects_; }

 private:
  friend class Client;
  ViewStream(v1::Silhouettes::Stub* stub, const std::string& dataset, const ViewOptions& options);
  void Open();
  void Apply(const v1::SilhouetteDelta& delta);
  bool Reconnect();

  v1::Silhouettes::Stub* stub_;
  std::unique_ptr<grpc::ClientContext> context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::ViewRequest, v1::SilhouetteDelta>> stream_;
  std::string dataset_;
  ViewOptions options_;
  bool first_ = true;
  bool writes_done_ = false;
  bool closed_ = false;
  bool finished_ = false;  // the current stream's status is in status_
  grpc::Status status_;
  std::optional<v1::ViewRequest> last_;  // the newest view sent, resent after a reconnection
  std::uint64_t reconnects_ = 0;
  Backoff backoff_;
  std::optional<std::chrono::steady_clock::time_point> reconnect_deadline_;
  std::vector<PointId> silhouette_;
  std::vector<Arc> arcs_;
};

/// A connection to a ptsil-server.
class Client {
 public:
  /// Connects (lazily) to `target`, "HOST:PORT", with `connection`'s TLS and token (default:
  /// plaintext, no token). Throws ptsil::Error as CreateChannel does.
  explicit Client(const std::string& target, const Connection& connection = {});
  ~Client();

  /// Uploads `points` as dataset `name` in chunks of `chunk_points` points; `progress` gets the
  /// fraction sent, in [0, 1]. Returns the dataset as accepted (PREPROCESSING or READY).
  v1::Dataset Ingest(const std::string& name, const Points& points,
                     const v1::UmbrellaParameters& parameters = {},
                     const std::function<void(double)>& progress = {},
                     std::size_t chunk_points = 32768);
  /// Calls `on_update` with every state change until the dataset is READY or FAILED, and returns
  /// that final state (FAILED is returned, not thrown).
  v1::Dataset Watch(const std::string& name,
                    const std::function<void(const v1::Dataset&)>& on_update = {});
  v1::Dataset GetDataset(const std::string& name);
  std::vector<v1::Dataset> ListDatasets();
  void DeleteDataset(const std::string& name);
  /// Downloads every point's attributes (and umbrellas, if asked).
  ExportedDataset Export(const std::string& name, bool include_umbrellas);
  /// The whole silhouette at `eye` (sorted ids) for options' method, threshold and boundary;
  /// with `arcs`, also the consensus arcs.
  std::vector<PointId> GetSilhouette(const std::string& dataset, const Eigen::Vector3d& eye,
                                     const ViewOptions& options = {},
                                     std::vector<Arc>* arcs = nullptr);
  /// Opens a view stream on `dataset`. Nothing is sent until the first Send.
  std::unique_ptr<ViewStream> OpenViewStream(const std::string& dataset,
                                             const ViewOptions& options = {});

 private:
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Silhouettes::Stub> stub_;
};

}  // namespace ptsil
