#include "ptsil/client.h"

#include <algorithm>
#include <iterator>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "ptsil/error.h"
#include "ptsil/id_codec.h"

namespace ptsil {
namespace {

constexpr int kMaxReceiveBytes = 64 << 20;  // matches the server's send cap

[[noreturn]] void Throw(const grpc::Status& status) {
  throw ClientError(status.error_code(), status.error_message());
}

void Check(const grpc::Status& status) {
  if (!status.ok()) Throw(status);
}

v1::Vec3 ToProto(const Eigen::Vector3d& v) {
  v1::Vec3 out;
  out.set_x(v.x());
  out.set_y(v.y());
  out.set_z(v.z());
  return out;
}

std::vector<Arc> ArcsFromFlat(const google::protobuf::RepeatedField<std::uint32_t>& flat) {
  if (flat.size() % 2 != 0) {
    throw ClientError(grpc::StatusCode::INTERNAL, "the server sent an odd-length arc list");
  }
  std::vector<Arc> arcs(flat.size() / 2);
  for (std::size_t i = 0; i < arcs.size(); ++i) arcs[i] = {flat[2 * i], flat[2 * i + 1]};
  return arcs;
}

// held := (held − removed) ∪ added, checking that the delta applies exactly. The server sends
// sorted lists; anything else is sorted here first.
template <typename T>
void ApplySorted(std::vector<T>* held, const T* added, std::size_t num_added, const T* removed,
                 std::size_t num_removed, const char* what) {
  std::vector<T> sorted_added, sorted_removed;
  if (!std::is_sorted(added, added + num_added)) {
    sorted_added.assign(added, added + num_added);
    std::sort(sorted_added.begin(), sorted_added.end());
    added = sorted_added.data();
  }
  if (!std::is_sorted(removed, removed + num_removed)) {
    sorted_removed.assign(removed, removed + num_removed);
    std::sort(sorted_removed.begin(), sorted_removed.end());
    removed = sorted_removed.data();
  }
  std::vector<T> kept;
  kept.reserve(held->size());
  std::set_difference(held->begin(), held->end(), removed, removed + num_removed,
                      std::back_inserter(kept));
  if (kept.size() + num_removed != held->size()) {
    throw ClientError(grpc::StatusCode::INTERNAL,
                      std::string("the delta removes ") + what + " this stream does not hold");
  }
  held->clear();
  held->reserve(kept.size() + num_added);
  std::set_union(kept.begin(), kept.end(), added, added + num_added, std::back_inserter(*held));
  if (held->size() != kept.size() + num_added) {
    throw ClientError(grpc::StatusCode::INTERNAL,
                      std::string("the delta adds ") + what + " this stream already holds");
  }
}

}  // namespace

v1::Method MethodToProto(SilhouetteMethod method) {
  return method == SilhouetteMethod::kThreshold ? v1::METHOD_THRESHOLD : v1::METHOD_SGS;
}

v1::Boundary BoundaryToProto(BoundaryMode boundary) {
  switch (boundary) {
    case BoundaryMode::kFrontFacing:
      return v1::BOUNDARY_FRONT;
    case BoundaryMode::kAlwaysOn:
      return v1::BOUNDARY_ALWAYS;
    case BoundaryMode::kNone:
      break;
  }
  return v1::BOUNDARY_NONE;
}

void AddDatasetMetadata(grpc::ClientContext* context, const std::string& dataset) {
  context->AddMetadata(kDatasetMetadataKey, dataset);
}

ClientError::ClientError(int code, const std::string& message)
    : std::runtime_error(message), code_(code) {}

const char* ClientError::code_name() const { return StatusCodeName(code_); }

DeltaLists DecodeDelta(const v1::SilhouetteDelta& delta) {
  const bool plain = !delta.added().empty() || !delta.removed().empty() ||
                     !delta.arcs_added().empty() || !delta.arcs_removed().empty();
  const bool rice = !delta.added_rice().empty() || !delta.removed_rice().empty() ||
                    !delta.arcs_added_rice().empty() || !delta.arcs_removed_rice().empty();
  if (plain && rice) {
    throw ClientError(grpc::StatusCode::INTERNAL,
                      "view seq " + std::to_string(delta.seq()) +
                          ": the delta carries both plain and Rice-coded id lists");
  }
  DeltaLists lists;
  if (!rice) {
    lists.added.assign(delta.added().begin(), delta.added().end());
    lists.removed.assign(delta.removed().begin(), delta.removed().end());
    lists.arcs_added = ArcsFromFlat(delta.arcs_added());
    lists.arcs_removed = ArcsFromFlat(delta.arcs_removed());
    return lists;
  }
  try {
    DecodeSortedIds(delta.added_rice(), "added_rice", &lists.added);
    DecodeSortedIds(delta.removed_rice(), "removed_rice", &lists.removed);
    DecodeSortedPairs(delta.arcs_added_rice(), "arcs_added_rice", &lists.arcs_added);
    DecodeSortedPairs(delta.arcs_removed_rice(), "arcs_removed_rice", &lists.arcs_removed);
  } catch (const Error& e) {
    throw ClientError(grpc::StatusCode::INTERNAL,
                      "view seq " + std::to_string(delta.seq()) + ": " + e.what());
  }
  return lists;
}

std::size_t ApplyDelta(const v1::SilhouetteDelta& delta, std::vector<PointId>* ids,
                       std::vector<Arc>* arcs) {
  if (delta.resync()) {
    ids->clear();
    arcs->clear();
  }
  const DeltaLists d = DecodeDelta(delta);
  ApplySorted(ids, d.added.data(), d.added.size(), d.removed.data(), d.removed.size(), "ids");
  if (!d.arcs_added.empty() || !d.arcs_removed.empty()) {
    ApplySorted(arcs, d.arcs_added.data(), d.arcs_added.size(), d.arcs_removed.data(),
                d.arcs_removed.size(), "arcs");
  }
  if (ids->size() != delta.size() || arcs->size() != delta.arcs_size()) {
    throw ClientError(grpc::StatusCode::INTERNAL,
                      "after view seq " + std::to_string(delta.seq()) + " the stream holds " +
                          std::to_string(ids->size()) + " ids and " + std::to_string(arcs->size()) +
                          " arcs, the server says " + std::to_string(delta.size()) + " and " +
                          std::to_string(delta.arcs_size()));
  }
  return d.added.size() + d.removed.size();
}

// ---------------------------------------------------------------------------------------------
// ViewStream

ViewStream::ViewStream(v1::Silhouettes::Stub* stub, const std::string& dataset,
                       const ViewOptions& options)
    : stub_(stub), dataset_(dataset), options_(options) {
  Open();
}

void ViewStream::Open() {
  context_ = std::make_unique<grpc::ClientContext>();
  AddDatasetMetadata(context_.get(), dataset_);
  stream_ = stub_->StreamSilhouettes(context_.get());
  first_ = true;
  finished_ = false;
}

ViewStream::~ViewStream() {
  if (!closed_ && !finished_) {
    context_->TryCancel();
    stream_->Finish();
  }
}

bool ViewStream::Send(const Eigen::Vector3d& eye, std::uint64_t seq, bool resync) {
  v1::ViewRequest request;
  request.set_seq(seq);
  *request.mutable_eye() = ToProto(eye);
  request.set_method(MethodToProto(options_.method));
  if (options_.threshold) request.set_threshold(*options_.threshold);
  request.set_arcs(options_.arcs);
  request.set_boundary(BoundaryToProto(options_.boundary));
  request.set_resync(resync);
  request.set_ids(options_.compact_ids ? v1::ID_ENCODING_RICE : v1::ID_ENCODING_PLAIN);
  last_ = request;
  if (finished_) return false;
  if (first_) request.set_dataset(dataset_);
  first_ = false;
  // A failed write means the stream is failing: Receive learns why, and reconnects if it may.
  return stream_->Write(request) || options_.reconnect_timeout_s > 0;
}

void ViewStream::Apply(const v1::SilhouetteDelta& delta) {
  ApplyDelta(delta, &silhouette_, &arcs_);
}

bool ViewStream::Receive(v1::SilhouetteDelta* delta) {
  while (!closed_) {
    if (!finished_ && stream_->Read(delta)) {
      Apply(*delta);
      backoff_.Reset();
      reconnect_deadline_.reset();
      return true;
    }
    if (!finished_) {
      status_ = stream_->Finish();
      finished_ = true;
    }
    if (writes_done_ || !Reconnect()) return false;
  }
  return false;
}

// Opens new streams, with backoff, until one takes the newest view (with resync set, so its
// answer replaces the held set), for up to reconnect_timeout_s since the last answer. False if
// the failure is not one to reconnect after, nothing was sent yet, or time ran out: status_ then
// holds the last failure.
bool ViewStream::Reconnect() {
  if (options_.reconnect_timeout_s <= 0 || !last_ ||
      !Reconnectable(status_.error_code(), /*cancelled_here=*/false)) {
    return false;
  }
  const auto now = std::chrono::steady_clock::now();
  if (!reconnect_deadline_) {
    reconnect_deadline_ = now + std::chrono::duration_cast<std::chrono::steady_clock::duration>(
                                    std::chrono::duration<double>(options_.reconnect_timeout_s));
  }
  for (;;) {
    const auto wait = backoff_.Next();
    if (std::chrono::steady_clock::now() + wait > *reconnect_deadline_) return false;
    std::this_thread::sleep_for(wait);
    Open();
    ++reconnects_;
    v1::ViewRequest request = *last_;
    request.set_dataset(dataset_);
    request.set_resync(true);
    first_ = false;
    if (stream_->Write(request)) return true;
    status_ = stream_->Finish();
    finished_ = true;
    if (!Reconnectable(status_.error_code(), false)) return false;
  }
}

v1::SilhouetteDelta ViewStream::Update(const Eigen::Vector3d& eye, std::uint64_t seq, bool resync) {
  v1::SilhouetteDelta delta;
  if (!Send(eye, seq, resync) || !Receive(&delta)) {
    Close();  // throws the server's reason
    throw ClientError(grpc::StatusCode::UNAVAILABLE, "the view stream ended unexpectedly");
  }
  return delta;
}

void ViewStream::Close() {
  if (closed_) return;
  if (!finished_) {
    if (!writes_done_) {
      stream_->WritesDone();
      writes_done_ = true;
    }
    v1::SilhouetteDelta delta;
    while (stream_->Read(&delta)) Apply(delta);
    status_ = stream_->Finish();
    finished_ = true;
  }
  closed_ = true;
  Check(status_);
}

// ---------------------------------------------------------------------------------------------
// Client

Client::Client(const std::string& target, const Connection& connection) {
  grpc::ChannelArguments args;
  args.SetMaxReceiveMessageSize(kMaxReceiveBytes);
  channel_ = CreateChannel(target, connection, args);
  stub_ = v1::Silhouettes::NewStub(channel_);
}

Client::~Client() = default;

v1::Dataset Client::Ingest(const std::string& name, const Points& points,
                           const v1::UmbrellaParameters& parameters,
                           const std::function<void(double)>& progress, std::size_t chunk_points) {
  grpc::ClientContext context;
  AddDatasetMetadata(&context, name);
  v1::IngestResponse response;
  auto writer = stub_->Ingest(&context, &response);
  v1::IngestRequest request;
  v1::IngestHeader* header = request.mutable_header();
  header->set_name(name);
  *header->mutable_parameters() = parameters;
  header->set_expected_points(points.size());
  bool ok = writer->Write(request);
  chunk_points = std::max<std::size_t>(chunk_points, 1);
  v1::IngestRequest chunk;
  auto* xyz = chunk.mutable_chunk()->mutable_xyz();
  for (std::size_t begin = 0; ok && begin < points.size(); begin += chunk_points) {
    const std::size_t end = std::min(points.size(), begin + chunk_points);
    xyz->Resize(static_cast<int>(3 * (end - begin)), 0.0);
    std::copy_n(points[begin].data(), 3 * (end - begin), xyz->mutable_data());
    ok = writer->Write(chunk);
    if (ok && progress) progress(static_cast<double>(end) / points.size());
  }
  if (ok) writer->WritesDone();
  Check(writer->Finish());
  return response.dataset();
}

v1::Dataset Client::Watch(const std::string& name,
                          const std::function<void(const v1::Dataset&)>& on_update) {
  grpc::ClientContext context;
  AddDatasetMetadata(&context, name);
  v1::WatchDatasetRequest request;
  request.set_name(name);
  auto reader = stub_->WatchDataset(&context, request);
  v1::Dataset dataset, last;
  bool any = false;
  while (reader->Read(&dataset)) {
    any = true;
    last = dataset;
    if (on_update) on_update(dataset);
  }
  Check(reader->Finish());
  if (!any) throw ClientError(grpc::StatusCode::INTERNAL, "WatchDataset sent no state");
  return last;
}

v1::Dataset Client::GetDataset(const std::string& name) {
  grpc::ClientContext context;
  AddDatasetMetadata(&context, name);
  v1::GetDatasetRequest request;
  request.set_name(name);
  v1::Dataset dataset;
  Check(stub_->GetDataset(&context, request, &dataset));
  return dataset;
}

std::vector<v1::Dataset> Client::ListDatasets() {
  grpc::ClientContext context;
  v1::ListDatasetsResponse response;
  Check(stub_->ListDatasets(&context, v1::ListDatasetsRequest(), &response));
  return {response.datasets().begin(), response.datasets().end()};
}

void Client::DeleteDataset(const std::string& name) {
  grpc::ClientContext context;
  AddDatasetMetadata(&context, name);
  v1::DeleteDatasetRequest request;
  request.set_name(name);
  v1::DeleteDatasetResponse response;
  Check(stub_->DeleteDataset(&context, request, &response));
}

ExportedDataset Client::Export(const std::string& name, bool include_umbrellas) {
  grpc::ClientContext context;
  AddDatasetMetadata(&context, name);
  v1::ExportRequest request;
  request.set_name(name);
  request.set_include_umbrellas(include_umbrellas);
  auto reader = stub_->Export(&context, request);
  ExportedDataset out;
  Umbrellas& u = out.umbrellas;
  u.ring_begin.push_back(0);
  v1::ExportChunk chunk;
  auto bad = [](const std::string& what) {
    throw ClientError(grpc::StatusCode::INTERNAL, "malformed export chunk: " + what);
  };
  while (reader->Read(&chunk)) {
    const std::size_t n = chunk.xyz().size() / 3;
    if (chunk.first_id() != out.points.size()) bad("chunk does not continue the previous one");
    if (chunk.xyz().size() % 3 || chunk.normal().size() != static_cast<int>(3 * n) ||
        chunk.flags().size() != static_cast<int>(n) ||
        chunk.feature().size() != static_cast<int>(n) ||
        chunk.umbrella_count().size() != static_cast<int>(n)) {
      bad("per-point arrays differ in length");
    }
    int ring_index = 0, slot = 0;
    for (std::size_t i = 0; i < n; ++i) {
      const PointId p = static_cast<PointId>(out.points.size());
      out.points.emplace_back(chunk.xyz(3 * i), chunk.xyz(3 * i + 1), chunk.xyz(3 * i + 2));
      u.normals.emplace_back(chunk.normal(3 * i), chunk.normal(3 * i + 1), chunk.normal(3 * i + 2));
      u.flags.push_back(static_cast<std::uint8_t>(chunk.flags(i)));
      out.feature.push_back(chunk.feature(i));
      const std::uint32_t count = chunk.umbrella_count(i);
      u.umbrella_count.push_back(static_cast<std::uint8_t>(count));
      u.first_umbrella.push_back(static_cast<std::uint32_t>(u.owner.size()));
      if (!include_umbrellas) continue;
      for (std::uint32_t k = 0; k < count; ++k) {
        if (ring_index >= chunk.ring_lengths().size()) bad("too few ring_lengths");
        const int m = static_cast<int>(chunk.ring_lengths(ring_index++));
        if (slot + m > chunk.ring().size() || slot + m > chunk.open().size()) bad("short ring");
        for (int j = 0; j < m; ++j, ++slot) {
          u.ring.push_back(chunk.ring(slot));
          u.open.push_back(chunk.open(slot) ? 1 : 0);
        }
        u.owner.push_back(p);
        u.ring_begin.push_back(static_cast<std::uint32_t>(u.ring.size()));
      }
    }
  }
  Check(reader->Finish());
  return out;
}

std::vector<PointId> Client::GetSilhouette(const std::string& dataset, const Eigen::Vector3d& eye,
                                           const ViewOptions& options, std::vector<Arc>* arcs) {
  v1::GetSilhouetteRequest request;
  request.set_dataset(dataset);
  *request.mutable_eye() = ToProto(eye);
  request.set_method(MethodToProto(options.method));
  if (options.threshold) request.set_threshold(*options.threshold);
  request.set_arcs(arcs != nullptr);
  request.set_boundary(BoundaryToProto(options.boundary));
  // Page by page (see the proto): each answer continues where the previous one ended.
  std::vector<PointId> ids;
  std::vector<Arc> all_arcs;
  for (;;) {
    grpc::ClientContext page_context;
    AddDatasetMetadata(&page_context, dataset);
    request.set_ids_offset(static_cast<std::uint32_t>(ids.size()));
    request.set_arcs_offset(static_cast<std::uint32_t>(all_arcs.size()));
    v1::GetSilhouetteResponse response;
    Check(stub_->GetSilhouette(&page_context, request, &response));
    ids.insert(ids.end(), response.silhouette().begin(), response.silhouette().end());
    const std::vector<Arc> page_arcs = ArcsFromFlat(response.arcs());
    all_arcs.insert(all_arcs.end(), page_arcs.begin(), page_arcs.end());
    if (!response.more()) break;
    if (response.silhouette().empty() && page_arcs.empty()) {
      throw ClientError(grpc::StatusCode::INTERNAL,
                        "GetSilhouette: an empty page that says more follows");
    }
  }
  if (arcs) *arcs = std::move(all_arcs);
  return ids;
}

std::unique_ptr<ViewStream> Client::OpenViewStream(const std::string& dataset,
                                                   const ViewOptions& options) {
  return std::unique_ptr<ViewStream>(new ViewStream(stub_.get(), dataset, options));
}

}  // namespace ptsil
