#include "service.h"

#include <chrono>
#include <cmath>
#include <cstring>
#include <memory>
#include <optional>
#include <string>

#include <spdlog/spdlog.h>

#include "ingest_decoder.h"
#include "ptsil/error.h"
#include "status.h"
#include "view_session.h"

namespace ptsil::server {
namespace {

constexpr double kDegree = kPi / 180.0;
constexpr std::uint32_t kDefaultExportChunk = 16384;
constexpr std::uint32_t kMaxExportChunk = 65536;

double MillisecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

v1::Vec3 ToProto(const Eigen::Vector3d& v) {
  v1::Vec3 out;
  out.set_x(v.x());
  out.set_y(v.y());
  out.set_z(v.z());
  return out;
}

v1::DatasetState ToProto(DatasetState s) {
  switch (s) {
    case DatasetState::kIngesting:
      return v1::DATASET_STATE_INGESTING;
    case DatasetState::kPreprocessing:
      return v1::DATASET_STATE_PREPROCESSING;
    case DatasetState::kReady:
      return v1::DATASET_STATE_READY;
    case DatasetState::kFailed:
      return v1::DATASET_STATE_FAILED;
  }
  return v1::DATASET_STATE_UNSPECIFIED;
}

[[noreturn]] void Invalid(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, message);
}

// Ingest: reads the header, then appends chunks as they come; the next read starts only after
// the current chunk is appended, so HTTP/2 flow control throttles a fast client.
class IngestReactor : public grpc::ServerReadReactor<v1::IngestRequest> {
 public:
  IngestReactor(SilhouettesService* service, Registry* registry,
                grpc::CallbackServerContext* context, v1::IngestResponse* response)
      : service_(service), registry_(registry), context_(context), response_(response) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      Complete();
      return;
    }
    const grpc::Status status = Guard([this] { Consume(); });
    if (!status.ok()) {
      Fail(status);
      return;
    }
    StartRead(&request_);
  }

  void OnDone() override {
    if (dataset_ && !committed_) registry_->AbortIngest(dataset_);
    service_->ForgetUpload(this);
    ReleaseSlot();
    service_->memory().Release(reserved_);  // stored: the dataset's resident bytes count now
    delete this;
  }

 private:
  void Consume() {
    if (!dataset_) {
      const IngestHeaderInfo h = decoder_.Header(request_);
      client_ = ClientOf(*context_);
      const grpc::Status slot = service_->upload_slots().Acquire(client_);
      if (!slot.ok()) throw StatusError(slot.error_code(), slot.error_message());
      slot_ = true;
      dataset_ = registry_->BeginIngest(h.name, h.options);
      const auto now = std::chrono::steady_clock::now();
      service_->WatchUpload(this, {context_, h.name, now, now});
      spdlog::info("dataset {}: upload started", h.name);
      return;
    }
    // The chunk's bytes count against the memory budget before they are kept.
    const std::size_t bytes =
        request_.has_chunk()
            ? static_cast<std::size_t>(request_.chunk().xyz_size()) * sizeof(double)
            : 0;
    const grpc::Status room = service_->memory().Reserve(bytes);
    if (!room.ok()) throw StatusError(room.error_code(), room.error_message());
    reserved_ += bytes;
    service_->UploadProgress(this, decoder_.Chunk(request_));
  }

  void Complete() {
    if (context_->IsCancelled()) {
      Fail(grpc::Status(grpc::StatusCode::CANCELLED, "upload cancelled by the client"));
      return;
    }
    Points points;
    const grpc::Status decoded = Guard([&] { points = decoder_.Finish(); });
    if (!decoded.ok()) {
      Fail(decoded);
      return;
    }
    const std::size_t n = points.size();
    // Preprocessing needs transient memory beyond the points (kNN graph, umbrella passes, the
    // index build): reserved now, before the upload is acknowledged, and held by the dataset
    // until its preprocessing ends. Too little room fails the upload rather than queueing it.
    const std::uint64_t transient = PreprocessReserve(n);
    const grpc::Status room = service_->memory().Reserve(
        transient, "preprocessing its " + std::to_string(n) + " points (" +
                       std::to_string(kPreprocessBytesPerPoint) + " bytes per point)");
    if (!room.ok()) {
      Fail(room);
      return;
    }
    reserved_ += transient;
    committed_ = true;
    service_->ForgetUpload(this);  // complete: storing it may take long, that is not idling
    const std::uint64_t bytes = n * 3 * sizeof(double);
    std::shared_ptr<Dataset> dataset = dataset_;
    registry_->CommitIngest(
        dataset, std::move(points), [this, dataset, bytes](const grpc::Status& status) {
          if (status.ok()) {
            *response_->mutable_dataset() = DatasetToProto(*dataset);
            response_->set_bytes_received(bytes);
            spdlog::info("dataset {}: upload stored ({} bytes)", dataset->name(), bytes);
          }
          ReleaseSlot();
          Finish(status);
        });
  }

  void Fail(const grpc::Status& status) {
    if (dataset_ && !committed_) {
      registry_->AbortIngest(dataset_);
      spdlog::warn("dataset {}: upload rejected: {}", dataset_->name(), status.error_message());
    }
    dataset_.reset();
    ReleaseSlot();
    Finish(status);
  }

  // Before Finish: OnDone runs only after the client has its status, and a client that uploads
  // again at once must not find its finished upload still counted against its limit.
  void ReleaseSlot() {
    if (slot_.exchange(false)) service_->upload_slots().Release(client_);
  }

  SilhouettesService* service_;
  Registry* registry_;
  grpc::CallbackServerContext* context_;
  v1::IngestResponse* response_;
  v1::IngestRequest request_;
  std::string client_;             // for the per-client upload limit
  std::atomic<bool> slot_{false};  // holds an upload slot
  std::shared_ptr<Dataset> dataset_;
  IngestDecoder decoder_{registry_->max_points()};
  std::size_t reserved_ = 0;  // bytes reserved in the memory budget
  bool committed_ = false;
};

// WatchDataset: the latest state wins; at most one write in flight. Owned by a shared_ptr to
// itself (dropped in OnDone) so the dataset's listener can never call into a deleted reactor.
class WatchReactor : public grpc::ServerWriteReactor<v1::Dataset>,
                     public std::enable_shared_from_this<WatchReactor> {
 public:
  static WatchReactor* Start(Registry* registry, const std::string& name) {
    auto reactor = std::shared_ptr<WatchReactor>(new WatchReactor());
    reactor->self_ = reactor;
    try {
      reactor->dataset_ = registry->Get(name);
    } catch (...) {
      reactor->Finish(ToStatus(std::current_exception()));
      return reactor.get();
    }
    std::weak_ptr<WatchReactor> weak = reactor;
    reactor->listener_ = reactor->dataset_->AddListener([weak] {
      if (auto r = weak.lock()) r->OnChange();
    });
    reactor->OnChange();
    return reactor.get();
  }

  void OnWriteDone(bool ok) override {
    std::unique_lock<std::mutex> lock(mu_);
    write_in_flight_ = false;
    if (!ok) {
      FinishUnlocking(lock, grpc::Status(grpc::StatusCode::CANCELLED, "watcher gone"));
    } else if (final_sent_) {
      FinishUnlocking(lock, grpc::Status::OK);
    } else {
      lock.unlock();
      OnChange();
    }
  }

  void OnDone() override {
    if (dataset_) dataset_->RemoveListener(listener_);
    std::shared_ptr<WatchReactor> keep;
    std::lock_guard<std::mutex> lock(mu_);
    done_ = true;
    keep = std::move(self_);
  }

 private:
  WatchReactor() = default;

  // Decides under mu_, then calls into gRPC without holding it.
  void OnChange() {
    std::unique_lock<std::mutex> lock(mu_);
    if (done_ || finished_ || write_in_flight_ || final_sent_) return;
    const DatasetStatus s = dataset_->status();
    if (s.deleted) {
      FinishUnlocking(lock, grpc::Status(grpc::StatusCode::NOT_FOUND,
                                         "dataset '" + dataset_->name() + "' was deleted"));
      return;
    }
    if (s.suspended) {  // not FAILED: it will be READY after a restart
      FinishUnlocking(lock, grpc::Status(grpc::StatusCode::UNAVAILABLE,
                                         "server shutting down; dataset '" + dataset_->name() +
                                             "' resumes preprocessing when it restarts"));
      return;
    }
    message_ = DatasetToProto(*dataset_);
    if (message_.state() == last_state_ && message_.progress() == last_progress_) return;
    last_state_ = message_.state();
    last_progress_ = message_.progress();
    final_sent_ = s.state == DatasetState::kReady || s.state == DatasetState::kFailed;
    write_in_flight_ = true;
    lock.unlock();
    StartWrite(&message_);
  }

  void FinishUnlocking(std::unique_lock<std::mutex>& lock, const grpc::Status& status) {
    if (finished_) return;
    finished_ = true;
    lock.unlock();
    Finish(status);
  }

  std::mutex mu_;
  std::shared_ptr<WatchReactor> self_;
  std::shared_ptr<Dataset> dataset_;
  int listener_ = -1;
  v1::Dataset message_;
  v1::DatasetState last_state_ = v1::DATASET_STATE_UNSPECIFIED;
  double last_progress_ = -1;
  bool write_in_flight_ = false;
  bool final_sent_ = false;
  bool finished_ = false;
  bool done_ = false;
};

// Export: one chunk in flight; the next is built when the previous write completes.
class ExportReactor : public grpc::ServerWriteReactor<v1::ExportChunk> {
 public:
  ExportReactor(Registry* registry, const v1::ExportRequest& request) {
    const grpc::Status status = Guard([&] {
      engine_ = ReadyEngine(*registry, request.name());
      if (request.points_per_chunk() > kMaxExportChunk) {
        Invalid("field 'points_per_chunk' is " + std::to_string(request.points_per_chunk()) +
                ", at most " + std::to_string(kMaxExportChunk));
      }
    });
    if (!status.ok()) {
      Finish(status);
      return;
    }
    chunk_points_ = request.points_per_chunk() ? request.points_per_chunk() : kDefaultExportChunk;
    umbrellas_ = request.include_umbrellas();
    WriteNext();
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Finish(grpc::Status(grpc::StatusCode::CANCELLED, "export receiver gone"));
      return;
    }
    WriteNext();
  }

  void OnDone() override { delete this; }

 private:
  void WriteNext() {
    const Points& points = engine_->points();
    const Umbrellas& u = engine_->umbrellas();
    const auto& feature = engine_->feature_weights();
    if (next_ >= points.size()) {
      Finish(grpc::Status::OK);
      return;
    }
    const std::size_t end = std::min(points.size(), next_ + chunk_points_);
    chunk_.Clear();
    chunk_.set_first_id(static_cast<std::uint32_t>(next_));
    const int n = static_cast<int>(end - next_);
    chunk_.mutable_xyz()->Reserve(3 * n);
    chunk_.mutable_normal()->Reserve(3 * n);
    for (std::size_t p = next_; p < end; ++p) {
      for (int a = 0; a < 3; ++a) chunk_.add_xyz(points[p][a]);
      for (int a = 0; a < 3; ++a) chunk_.add_normal(u.normals[p][a]);
      chunk_.add_flags(u.flags[p]);
      chunk_.add_feature(p < feature.size() ? feature[p] : 0.0f);
      chunk_.add_umbrella_count(u.umbrella_count[p]);
      if (!umbrellas_) continue;
      for (std::uint32_t k = 0; k < u.umbrella_count[p]; ++k) {
        const std::size_t um = u.first_umbrella[p] + k;
        chunk_.add_ring_lengths(static_cast<std::uint32_t>(u.RingSize(um)));
        for (std::uint32_t j = u.ring_begin[um]; j < u.ring_begin[um + 1]; ++j) {
          chunk_.add_ring(u.ring[j]);
          chunk_.add_open(u.open[j] != 0);
        }
      }
    }
    next_ = end;
    StartWrite(&chunk_);
  }

  std::shared_ptr<const SilhouetteEngine> engine_;
  std::size_t chunk_points_ = kDefaultExportChunk;
  bool umbrellas_ = false;
  std::size_t next_ = 0;
  v1::ExportChunk chunk_;
};

// StreamSilhouettes: the gRPC transport of a ViewSession. Reads never stop (they are cheap) until
// the session fails; the session decides what to compute, write and when to finish.
class ViewStreamReactor : public grpc::ServerBidiReactor<v1::ViewRequest, v1::SilhouetteDelta>,
                          public ViewSink {
 public:
  ViewStreamReactor(const Registry* registry, WorkerPool* pool, std::size_t max_bytes,
                    std::function<void()> on_done)
      : session_(ViewSession::Create(registry, pool, max_bytes, this)),
        on_done_(std::move(on_done)) {
    StartRead(&request_);
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      session_->ReadsDone();
    } else if (session_->Receive(request_)) {
      StartRead(&request_);
    }
  }
  void OnWriteDone(bool ok) override { session_->WriteDone(ok); }
  void OnCancel() override {
    session_->Cancel(grpc::Status(grpc::StatusCode::CANCELLED, "stream cancelled"));
  }
  void OnDone() override {
    ReleaseSlot();
    delete this;
  }

  void Write(const v1::SilhouetteDelta& delta) override { StartWrite(&delta); }
  void Finish(const grpc::Status& status) override {
    ReleaseSlot();  // before the status goes out, as for uploads: a viewer may reconnect at once
    grpc::ServerBidiReactor<v1::ViewRequest, v1::SilhouetteDelta>::Finish(status);
  }

 private:
  void ReleaseSlot() {
    if (!released_.exchange(true) && on_done_) on_done_();
  }

  std::shared_ptr<ViewSession> session_;
  std::function<void()> on_done_;  // releases the stream's slot
  std::atomic<bool> released_{false};
  v1::ViewRequest request_;
};

// One page of a GetSilhouette answer: where its ids and arcs start and how many ids it may hold.
struct Page {
  std::uint32_t ids_offset = 0, arcs_offset = 0, ids = 0;
};

// A streaming call refused before it starts (authorization): finishes at once.
template <typename Base>
class RejectedReactor : public Base {
 public:
  explicit RejectedReactor(const grpc::Status& status) { this->Finish(status); }
  void OnDone() override { delete this; }
};

}  // namespace

v1::UmbrellaParameters OptionsToProto(const UmbrellaOptions& o) {
  v1::UmbrellaParameters p;
  p.set_k(static_cast<std::uint32_t>(o.k));
  p.set_omega_deg(o.omega / kDegree);
  p.set_omega_t_deg(o.omega_t / kDegree);
  p.set_phi_deg(o.phi / kDegree);
  p.set_gamma(o.gamma);
  p.set_jet_smoothing(static_cast<std::uint32_t>(o.jet_smoothing));
  return p;
}

v1::Dataset DatasetToProto(const Dataset& dataset) {
  const DatasetStatus s = dataset.status();
  v1::Dataset d;
  d.set_name(dataset.name());
  d.set_state(ToProto(s.state));
  d.set_progress(s.progress);
  d.set_failure_reason(s.failure_reason);
  *d.mutable_parameters() = OptionsToProto(s.options);
  v1::DatasetStats* st = d.mutable_stats();
  st->set_points(s.points);
  st->set_umbrellas(s.stats.umbrellas);
  st->set_faces(s.stats.faces);
  st->set_boundary_points(s.stats.boundary);
  st->set_multi_umbrella_points(s.stats.multi_umbrella);
  st->set_points_without_umbrella(s.stats.without_umbrella);
  st->set_trusted_points(s.stats.trusted);
  st->set_preprocessing_seconds(s.preprocess_seconds);
  st->set_resident_bytes(s.resident_bytes);
  *st->mutable_bounds_min() = ToProto(s.bounds.min);
  *st->mutable_bounds_max() = ToProto(s.bounds.max);
  return d;
}

SilhouettesService::SilhouettesService(Registry* registry, WorkerPool* compute,
                                       std::size_t max_message_bytes, const TokenAuth* auth,
                                       const Limits& limits)
    : registry_(registry),
      compute_(compute),
      max_message_bytes_(max_message_bytes),
      auth_(auth),
      limits_(limits),
      uploads_(limits.max_uploads, limits.max_uploads_per_client, "uploads in flight",
               "--max-uploads", "--max-uploads-per-client"),
      streams_(limits.max_streams, limits.max_streams_per_client, "view streams open",
               "--max-streams", "--max-streams-per-client"),
      calls_(limits.max_queued_calls, limits.max_queued_calls_per_client,
             "GetSilhouette calls queued", "--max-queued-calls", "--max-queued-calls-per-client"),
      memory_(limits.memory_budget, [registry] { return registry->ResidentBytes(); }),
      watchdog_([this] { Watchdog(); }) {}

SilhouettesService::~SilhouettesService() {
  {
    std::lock_guard<std::mutex> lock(uploads_mu_);
    stopping_ = true;
  }
  uploads_cv_.notify_all();
  watchdog_.join();
}

std::map<std::string, std::uint64_t> SilhouettesService::LimitRejections() const {
  std::map<std::string, std::uint64_t> all;
  for (const Slots* slots : {&uploads_, &streams_, &calls_}) all.merge(slots->rejections());
  all["--memory-budget"] = memory_.rejections();
  std::lock_guard<std::mutex> lock(uploads_mu_);
  for (const auto& [flag, n] : watchdog_cancels_) all[flag] += n;
  return all;
}

void SilhouettesService::WatchUpload(const void* key, Upload upload) {
  std::lock_guard<std::mutex> lock(uploads_mu_);
  watched_.emplace(key, std::move(upload));
}

void SilhouettesService::UploadProgress(const void* key, std::size_t bytes) {
  std::lock_guard<std::mutex> lock(uploads_mu_);
  auto it = watched_.find(key);
  if (it == watched_.end()) return;
  it->second.bytes += bytes;
  it->second.last = std::chrono::steady_clock::now();
}

void SilhouettesService::ForgetUpload(const void* key) {
  std::lock_guard<std::mutex> lock(uploads_mu_);
  watched_.erase(key);
}

// Twice a second: an upload that sent nothing for upload_idle_timeout_s, or that is older than
// that and averages below upload_min_rate, is cancelled, which aborts it and frees its name.
// Under uploads_mu_, which the reactors take before they are deleted, so contexts are alive.
void SilhouettesService::Watchdog() {
  std::unique_lock<std::mutex> lock(uploads_mu_);
  while (!stopping_) {
    uploads_cv_.wait_for(lock, std::chrono::milliseconds(200));
    const auto now = std::chrono::steady_clock::now();
    for (auto& [key, u] : watched_) {
      if (u.cancelled) continue;
      const double idle = std::chrono::duration<double>(now - u.last).count();
      const double age = std::chrono::duration<double>(now - u.start).count();
      std::string why, flag;
      if (idle > limits_.upload_idle_timeout_s) {
        flag = "--upload-idle-timeout";
        why = "idle for " + std::to_string(static_cast<int>(idle)) + " s (" + flag + ")";
      } else if (age > limits_.upload_idle_timeout_s && u.bytes < limits_.upload_min_rate * age) {
        flag = "--upload-min-rate";
        why = "at " + std::to_string(static_cast<long>(u.bytes / age)) + " bytes/s, below " + flag;
      }
      if (why.empty()) continue;
      ++watchdog_cancels_[flag];
      spdlog::warn("dataset {}: upload cancelled: {}", u.name, why);
      u.cancelled = true;
      u.context->TryCancel();
    }
  }
}

grpc::Status SilhouettesService::Authorize(const grpc::CallbackServerContext* context, Role role,
                                           const char* method) const {
  return auth_ ? auth_->Check(*context, role, method) : grpc::Status::OK;
}

grpc::ServerReadReactor<v1::IngestRequest>* SilhouettesService::Ingest(
    grpc::CallbackServerContext* context, v1::IngestResponse* response) {
  const grpc::Status allowed = Authorize(context, Role::kWrite, "Ingest");
  if (!allowed.ok())
    return new RejectedReactor<grpc::ServerReadReactor<v1::IngestRequest>>(allowed);
  return new IngestReactor(this, registry_, context, response);
}

grpc::ServerUnaryReactor* SilhouettesService::GetDataset(grpc::CallbackServerContext* context,
                                                         const v1::GetDatasetRequest* request,
                                                         v1::Dataset* response) {
  auto* reactor = context->DefaultReactor();
  if (const grpc::Status allowed = Authorize(context, Role::kRead, "GetDataset"); !allowed.ok()) {
    reactor->Finish(allowed);
    return reactor;
  }
  reactor->Finish(Guard([&] { *response = DatasetToProto(*registry_->Get(request->name())); }));
  return reactor;
}

grpc::ServerUnaryReactor* SilhouettesService::ListDatasets(grpc::CallbackServerContext* context,
                                                           const v1::ListDatasetsRequest*,
                                                           v1::ListDatasetsResponse* response) {
  auto* reactor = context->DefaultReactor();
  if (const grpc::Status allowed = Authorize(context, Role::kRead, "ListDatasets"); !allowed.ok()) {
    reactor->Finish(allowed);
    return reactor;
  }
  reactor->Finish(Guard([&] {
    for (const auto& d : registry_->List()) *response->add_datasets() = DatasetToProto(*d);
  }));
  return reactor;
}

grpc::ServerUnaryReactor* SilhouettesService::DeleteDataset(grpc::CallbackServerContext* context,
                                                            const v1::DeleteDatasetRequest* request,
                                                            v1::DeleteDatasetResponse*) {
  auto* reactor = context->DefaultReactor();
  if (const grpc::Status allowed = Authorize(context, Role::kAdmin, "DeleteDataset");
      !allowed.ok()) {
    reactor->Finish(allowed);
    return reactor;
  }
  // Deleting may wait for a snapshot write to end: keep it off the reactor thread and off the
  // compute workers, which unrelated calls need meanwhile.
  const std::string name = request->name();
  Registry* registry = registry_;
  if (!disk_.Submit(
          [reactor, name, registry] { reactor->Finish(Guard([&] { registry->Delete(name); })); })) {
    reactor->Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
  }
  return reactor;
}

grpc::ServerWriteReactor<v1::Dataset>* SilhouettesService::WatchDataset(
    grpc::CallbackServerContext* context, const v1::WatchDatasetRequest* request) {
  const grpc::Status allowed = Authorize(context, Role::kRead, "WatchDataset");
  if (!allowed.ok()) return new RejectedReactor<grpc::ServerWriteReactor<v1::Dataset>>(allowed);
  return WatchReactor::Start(registry_, request->name());
}

grpc::ServerWriteReactor<v1::ExportChunk>* SilhouettesService::Export(
    grpc::CallbackServerContext* context, const v1::ExportRequest* request) {
  const grpc::Status allowed = Authorize(context, Role::kRead, "Export");
  if (!allowed.ok()) return new RejectedReactor<grpc::ServerWriteReactor<v1::ExportChunk>>(allowed);
  return new ExportReactor(registry_, *request);
}

grpc::ServerBidiReactor<v1::ViewRequest, v1::SilhouetteDelta>*
SilhouettesService::StreamSilhouettes(grpc::CallbackServerContext* context) {
  const grpc::Status allowed = Authorize(context, Role::kRead, "StreamSilhouettes");
  if (!allowed.ok()) {
    return new RejectedReactor<grpc::ServerBidiReactor<v1::ViewRequest, v1::SilhouetteDelta>>(
        allowed);
  }
  const std::string client = ClientOf(*context);
  const grpc::Status slot = streams_.Acquire(client);
  if (!slot.ok()) {
    return new RejectedReactor<grpc::ServerBidiReactor<v1::ViewRequest, v1::SilhouetteDelta>>(slot);
  }
  return new ViewStreamReactor(registry_, compute_, max_message_bytes_,
                               [this, client] { streams_.Release(client); });
}

grpc::ServerUnaryReactor* SilhouettesService::GetSilhouette(grpc::CallbackServerContext* context,
                                                            const v1::GetSilhouetteRequest* request,
                                                            v1::GetSilhouetteResponse* response) {
  auto* reactor = context->DefaultReactor();
  if (const grpc::Status allowed = Authorize(context, Role::kRead, "GetSilhouette");
      !allowed.ok()) {
    reactor->Finish(allowed);
    return reactor;
  }
  std::shared_ptr<const SilhouetteEngine> engine;
  ViewSpec view;
  const grpc::Status status = Guard([&] {
    if (request->page_ids() > limits_.silhouette_page_ids) {
      Invalid("field 'page_ids' is " + std::to_string(request->page_ids()) +
              ", above the server's page size of " + std::to_string(limits_.silhouette_page_ids) +
              " (--silhouette-page)");
    }
    engine = ReadyEngine(*registry_, request->dataset());
    view = ParseView("", request->has_eye(), request->eye(), request->method(),
                     request->has_threshold(), request->threshold(), request->arcs(),
                     request->boundary());
  });
  if (!status.ok()) {
    reactor->Finish(status);
    return reactor;
  }
  // Excess calls fail fast rather than wait behind thousands of others, and one client's excess
  // leaves room for the others.
  const std::string client = ClientOf(*context);
  if (const grpc::Status slot = calls_.Acquire(client); !slot.ok()) {
    reactor->Finish(slot);
    return reactor;
  }
  const std::size_t max_bytes = max_message_bytes_;
  Slots* calls = &calls_;
  const Page page{request->ids_offset(), request->arcs_offset(),
                  request->page_ids() ? request->page_ids() : limits_.silhouette_page_ids};
  const bool queued =
      compute_->Submit([reactor, response, engine, view, max_bytes, calls, client, page] {
        const auto t0 = std::chrono::steady_clock::now();
        reactor->Finish(Guard([&] {
          const std::vector<PointId> s = view.method == SilhouetteMethod::kSgs
                                             ? engine->Extract(view.eye, view.boundary)
                                             : engine->Threshold(view.eye, view.threshold);
          const std::size_t first = std::min<std::size_t>(page.ids_offset, s.size());
          const std::size_t end = std::min<std::size_t>(s.size(), first + page.ids);
          response->mutable_silhouette()->Add(s.begin() + first, s.begin() + end);
          response->set_total_ids(static_cast<std::uint32_t>(s.size()));
          bool more = end < s.size();
          if (view.arcs) {
            const std::vector<Arc> arcs = engine->ConsensusArcs(s, view.eye, view.boundary);
            const std::size_t a0 = std::min<std::size_t>(page.arcs_offset, arcs.size());
            const std::size_t a1 =
                std::min<std::size_t>(arcs.size(), a0 + std::max(1u, page.ids / 2));
            AppendArcs({arcs.begin() + a0, arcs.begin() + a1}, response->mutable_arcs());
            response->set_total_arcs(static_cast<std::uint32_t>(arcs.size()));
            more = more || a1 < arcs.size();
          }
          response->set_more(more);
          response->set_server_ms(MillisecondsSince(t0));
          if (response->ByteSizeLong() > max_bytes) {
            throw Error(ErrorCode::kResourceExhausted,
                        "the silhouette needs " + std::to_string(response->ByteSizeLong()) +
                            " bytes, above the limit of " + std::to_string(max_bytes));
          }
        }));
        calls->Release(client);
      });
  if (!queued) {
    calls_.Release(client);
    reactor->Finish(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
  }
  return reactor;
}

}  // namespace ptsil::server
