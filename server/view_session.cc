#include "view_session.h"

#include <chrono>
#include <cmath>
#include <utility>

#include "ptsil/error.h"
#include "ptsil/id_codec.h"
#include "status.h"

namespace ptsil::server {
namespace {

[[noreturn]] void Invalid(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, message);
}

}  // namespace

void AppendArcs(const std::vector<Arc>& arcs, google::protobuf::RepeatedField<std::uint32_t>* out) {
  out->Reserve(static_cast<int>(2 * arcs.size()));
  for (const Arc& a : arcs) {
    out->Add(a[0]);
    out->Add(a[1]);
  }
}

std::shared_ptr<const SilhouetteEngine> ReadyEngine(const Registry& registry,
                                                    const std::string& name) {
  if (name.empty()) Invalid("field 'dataset' is empty: name the dataset to view");
  const auto dataset = registry.Get(name);
  const DatasetStatus s = dataset->status();
  if (s.state == DatasetState::kFailed) {
    throw Error(s.data_loss ? ErrorCode::kDataLoss : ErrorCode::kFailedPrecondition,
                "dataset '" + name + "' is FAILED: " + s.failure_reason);
  }
  auto engine = dataset->engine();
  if (!engine && s.loading) {
    throw Error(ErrorCode::kUnavailable,
                "dataset '" + name + "' is loading from the store on this replica; retry");
  }
  if (!engine) {
    throw Error(ErrorCode::kFailedPrecondition,
                "dataset '" + name + "' is " + StateName(s.state) + " (" +
                    std::to_string(static_cast<int>(s.progress * 100)) + "%), not READY");
  }
  return engine;
}

ViewSpec ParseView(const std::string& where, bool has_eye, const v1::Vec3& eye, int method,
                   bool has_threshold, double threshold, bool arcs, int boundary) {
  ViewSpec v;
  if (!has_eye) Invalid(where + "field 'eye' is missing");
  v.eye = Eigen::Vector3d(eye.x(), eye.y(), eye.z());
  const char* axes[] = {"x", "y", "z"};
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(v.eye[i])) Invalid(where + "field 'eye." + axes[i] + "' is not finite");
  }
  switch (method) {
    case v1::METHOD_UNSPECIFIED:
    case v1::METHOD_SGS:
      v.method = SilhouetteMethod::kSgs;
      break;
    case v1::METHOD_THRESHOLD:
      v.method = SilhouetteMethod::kThreshold;
      break;
    default:
      Invalid(where + "field 'method' has unknown value " + std::to_string(method));
  }
  switch (boundary) {
    case v1::BOUNDARY_NONE:
      v.boundary = BoundaryMode::kNone;
      break;
    case v1::BOUNDARY_FRONT:
      v.boundary = BoundaryMode::kFrontFacing;
      break;
    case v1::BOUNDARY_ALWAYS:
      v.boundary = BoundaryMode::kAlwaysOn;
      break;
    default:
      Invalid(where + "field 'boundary' has unknown value " + std::to_string(boundary));
  }
  if (has_threshold) {
    if (!(threshold > 0 && threshold < 1)) {
      Invalid(where + "field 'threshold' is " + std::to_string(threshold) + ", must be in (0, 1)");
    }
    v.threshold = threshold;
  }
  v.arcs = arcs;
  return v;
}

std::shared_ptr<ViewSession> ViewSession::Create(const Registry* registry, WorkerPool* pool,
                                                 std::size_t max_bytes, ViewSink* sink) {
  return std::shared_ptr<ViewSession>(new ViewSession(registry, pool, max_bytes, sink));
}

grpc::Status ViewSession::Open(const std::string& dataset) {
  std::lock_guard<std::mutex> lock(mu_);
  return Guard([&] {
    engine_ = ReadyEngine(*registry_, dataset);
    dataset_ = dataset;
  });
}

bool ViewSession::Receive(const v1::ViewRequest& request) {
  std::unique_lock<std::mutex> lock(mu_);
  if (error_ || finished_) return false;
  const grpc::Status status = Guard([&] { Accept(request); });
  if (!status.ok()) {
    error_ = status;
    pending_.reset();
  }
  Advance(lock);
  return status.ok();
}

void ViewSession::ReadsDone() {
  std::unique_lock<std::mutex> lock(mu_);
  reads_done_ = true;
  Advance(lock);
}

void ViewSession::WriteDone(bool ok) {
  std::unique_lock<std::mutex> lock(mu_);
  write_in_flight_ = false;
  if (!ok && !error_) error_ = grpc::Status(grpc::StatusCode::CANCELLED, "viewer gone");
  Advance(lock);
}

void ViewSession::Cancel(const grpc::Status& status) {
  std::unique_lock<std::mutex> lock(mu_);
  if (!error_) error_ = status;
  pending_.reset();
  Advance(lock);
}

void ViewSession::Accept(const v1::ViewRequest& r) {
  const std::string where = "view seq " + std::to_string(r.seq()) + ": ";
  if (!engine_) {
    dataset_ = r.dataset();
    engine_ = ReadyEngine(*registry_, dataset_);
  } else if (!r.dataset().empty() && r.dataset() != dataset_) {
    Invalid(where + "field 'dataset' is '" + r.dataset() + "', but this stream views '" + dataset_ +
            "'");
  }
  Pending p;
  p.seq = r.seq();
  p.view = ParseView(where, r.has_eye(), r.eye(), r.method(), r.has_threshold(), r.threshold(),
                     r.arcs(), r.boundary());
  p.resync = r.resync();
  if (r.ids() != v1::ID_ENCODING_PLAIN && r.ids() != v1::ID_ENCODING_RICE)
    Invalid(where + "field 'ids' has unknown value " + std::to_string(r.ids()));
  p.rice = r.ids() == v1::ID_ENCODING_RICE;
  if (pending_) {
    ++coalesced_;
    p.resync = p.resync || pending_->resync;  // a skipped view's resync request still holds
  }
  pending_ = p;
}

void ViewSession::Advance(std::unique_lock<std::mutex>& lock) {
  if (finished_ || computing_ || write_in_flight_) return;
  if (!error_ && pending_) {
    computing_ = true;
    Pending p = *pending_;
    pending_.reset();
    const std::uint32_t coalesced = coalesced_;
    coalesced_ = 0;
    auto self = shared_from_this();
    lock.unlock();
    const bool queued = pool_->Submit([self, p, coalesced] { self->Compute(p, coalesced); });
    lock.lock();
    if (queued) return;
    computing_ = false;
    error_ = grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down");
  }
  if (error_ || reads_done_) {
    finished_ = true;
    const grpc::Status status = error_ ? *error_ : grpc::Status::OK;
    lock.unlock();
    sink_->Finish(status);
    lock.lock();
  }
}

void ViewSession::Compute(const Pending& p, std::uint32_t coalesced) {
  const auto t0 = std::chrono::steady_clock::now();
  const grpc::Status status = Guard([&] {
    bool resync = p.resync;
    if (!tracker_ || !config_.SameConfig(p.view)) {
      tracker_ = std::make_unique<SilhouetteTracker>(engine_, p.view.method, p.view.threshold,
                                                     p.view.arcs, p.view.boundary);
      config_ = p.view;
      resync = true;
    } else if (resync) {
      tracker_->Reset();
    }
    const SilhouetteDelta delta = tracker_->Update(p.view.eye);
    response_.Clear();
    response_.set_seq(p.seq);
    if (p.rice) {
      response_.set_added_rice(EncodeSortedIds(delta.added.data(), delta.added.size()));
      response_.set_removed_rice(EncodeSortedIds(delta.removed.data(), delta.removed.size()));
      response_.set_arcs_added_rice(
          EncodeSortedPairs(delta.arcs_added.data(), delta.arcs_added.size()));
      response_.set_arcs_removed_rice(
          EncodeSortedPairs(delta.arcs_removed.data(), delta.arcs_removed.size()));
    } else {
      response_.mutable_added()->Add(delta.added.begin(), delta.added.end());
      response_.mutable_removed()->Add(delta.removed.begin(), delta.removed.end());
      AppendArcs(delta.arcs_added, response_.mutable_arcs_added());
      AppendArcs(delta.arcs_removed, response_.mutable_arcs_removed());
    }
    response_.set_size(tracker_->silhouette().size());
    response_.set_arcs_size(tracker_->arcs().size());
    response_.set_coalesced(coalesced);
    response_.set_resync(resync);
    response_.set_server_ms(
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
    if (response_.ByteSizeLong() > max_bytes_) {
      tracker_.reset();  // what was sent is unknown to the client: force a resync next time
      throw Error(ErrorCode::kResourceExhausted,
                  "view seq " + std::to_string(p.seq) + ": the delta needs " +
                      std::to_string(response_.ByteSizeLong()) + " bytes, above the limit of " +
                      std::to_string(max_bytes_));
    }
  });
  std::unique_lock<std::mutex> lock(mu_);
  computing_ = false;
  if (!status.ok() && !error_) error_ = status;
  if (error_) {  // failed, or cancelled meanwhile: do not write
    Advance(lock);
    return;
  }
  write_in_flight_ = true;
  lock.unlock();
  sink_->Write(response_);
}

}  // namespace ptsil::server
