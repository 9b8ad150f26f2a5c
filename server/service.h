#pragma once

// The gRPC service: stateless shells over the Registry. Every handler uses the callback API;
// anything that blocks or computes runs on a WorkerPool, never on gRPC's reactor threads.

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <map>
#include <mutex>
#include <thread>

#include "auth.h"
#include "call_limits.h"
#include "ingest_decoder.h"
#include "ptsil/umbrella.h"
#include "ptsil/v1/ptsil.grpc.pb.h"
#include "registry.h"
#include "worker_pool.h"

namespace ptsil::server {

/// The wire form of options, every field set.
v1::UmbrellaParameters OptionsToProto(const UmbrellaOptions& options);
/// The wire form of a dataset's name, state and statistics.
v1::Dataset DatasetToProto(const Dataset& dataset);

class SilhouettesService final : public v1::Silhouettes::CallbackService {
 public:
  /// `compute` runs silhouette updates and exports; `max_message_bytes` caps each response;
  /// `auth`, if set, decides who may call what (health and reflection are other services).
  /// `limits` bound uploads, streams and queued calls (see Limits).
  SilhouettesService(Registry* registry, WorkerPool* compute, std::size_t max_message_bytes,
                     const TokenAuth* auth = nullptr, const Limits& limits = {});
  /// Stops the upload watchdog.
  ~SilhouettesService() override;

  /// An upload the watchdog checks: its context, when it started and last received bytes.
  struct Upload {
    grpc::CallbackServerContext* context;
    std::string name;
    std::chrono::steady_clock::time_point start, last;
    std::size_t bytes = 0;
    bool cancelled = false;
  };
  /// Called by the Ingest reactors: register once the header is accepted, report each chunk,
  /// unregister when the points are complete (or the call ends).
  void WatchUpload(const void* key, Upload upload);
  void UploadProgress(const void* key, std::size_t bytes);
  void ForgetUpload(const void* key);
  Slots& upload_slots() { return uploads_; }
  MemoryBudget& memory() { return memory_; }
  const MemoryBudget& memory() const { return memory_; }
  int UploadsInFlight() const { return uploads_.used(); }
  /// Calls and uploads refused or cancelled by a limit so far, by the limit's flag (every flag
  /// of the slot limits, the memory budget and the upload watchdog is present, 0 until it
  /// refuses).
  std::map<std::string, std::uint64_t> LimitRejections() const;
  Slots& stream_slots() { return streams_; }

  grpc::ServerReadReactor<v1::IngestRequest>* Ingest(grpc::CallbackServerContext* context,
                                                     v1::IngestResponse* response) override;
  grpc::ServerUnaryReactor* GetDataset(grpc::CallbackServerContext* context,
                                       const v1::GetDatasetRequest* request,
                                       v1::Dataset* response) override;
  grpc::ServerUnaryReactor* ListDatasets(grpc::CallbackServerContext* context,
                                         const v1::ListDatasetsRequest* request,
                                         v1::ListDatasetsResponse* response) override;
  grpc::ServerUnaryReactor* DeleteDataset(grpc::CallbackServerContext* context,
                                          const v1::DeleteDatasetRequest* request,
                                          v1::DeleteDatasetResponse* response) override;
  grpc::ServerWriteReactor<v1::Dataset>* WatchDataset(
      grpc::CallbackServerContext* context, const v1::WatchDatasetRequest* request) override;
  grpc::ServerWriteReactor<v1::ExportChunk>* Export(grpc::CallbackServerContext* context,
                                                    const v1::ExportRequest* request) override;
  grpc::ServerBidiReactor<v1::ViewRequest, v1::SilhouetteDelta>* StreamSilhouettes(
      grpc::CallbackServerContext* context) override;
  grpc::ServerUnaryReactor* GetSilhouette(grpc::CallbackServerContext* context,
                                          const v1::GetSilhouetteRequest* request,
                                          v1::GetSilhouetteResponse* response) override;

 private:
  // OK without auth, else the token's verdict for `role`.
  grpc::Status Authorize(const grpc::CallbackServerContext* context, Role role,
                         const char* method) const;

  Registry* registry_;
  WorkerPool* compute_;
  std::size_t max_message_bytes_;
  const TokenAuth* auth_;
  const Limits limits_;
  Slots uploads_, streams_, calls_;  // calls_: GetSilhouette calls waiting or running
  MemoryBudget memory_;
  WorkerPool disk_{1};  // calls that wait for the disk (deletes)

  // The upload watchdog: cancels uploads idle or slower than the limits allow.
  void Watchdog();
  mutable std::mutex uploads_mu_;
  std::condition_variable uploads_cv_;
  std::map<const void*, Upload> watched_;
  std::map<std::string, std::uint64_t> watchdog_cancels_{{"--upload-idle-timeout", 0},
                                                         {"--upload-min-rate", 0}};
  bool stopping_ = false;
  std::thread watchdog_;
};

}  // namespace ptsil::server
