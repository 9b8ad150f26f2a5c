#include "ptsil/load.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <limits>
#include <memory>
#include <mutex>
#include <thread>

#include <grpcpp/grpcpp.h>

#include "ptsil/client.h"
#include "ptsil/error.h"

namespace ptsil {
namespace {

using Clock = std::chrono::steady_clock;

constexpr int kMaxReceiveBytes = 64 << 20;
constexpr double kGolden = 0.6180339887498949;
// A stream that failed is replaced after a backoff (failover.h), so a server that is down is not
// hammered.
// The scheduler's shortest sleep (see the send loop).
constexpr auto kSendQuantum = std::chrono::microseconds(1000);
// How long the end of a run waits for streams to drain before cancelling them.
constexpr auto kDrainTimeout = std::chrono::seconds(30);

double Ms(Clock::duration d) { return std::chrono::duration<double, std::milli>(d).count(); }

void SetEye(const Eigen::Vector3d& e, v1::Vec3* out) {
  out->set_x(e.x());
  out->set_y(e.y());
  out->set_z(e.z());
}

// Nearest-rank quantile of an unsorted sample (reordered in place).
double Quantile(std::vector<float>* v, double q) {
  if (v->empty()) return 0;
  const double rank = std::ceil(q * static_cast<double>(v->size()));
  const std::size_t k = std::min(v->size() - 1, static_cast<std::size_t>(std::max(rank, 1.0)) - 1);
  std::nth_element(v->begin(), v->begin() + static_cast<std::ptrdiff_t>(k), v->end());
  return (*v)[k];
}

// What a finished stream hands back to the run.
struct StreamResult {
  grpc::Status status;
  bool cancelled_here = false;  // the run cancelled it (drain timeout)
  bool mismatch = false;
  std::vector<PointId> set;
  std::optional<Eigen::Vector3d> last_eye;  // the eye of the last answered view
  std::vector<float> latency_ms, server_ms;
  std::uint64_t answered = 0, coalesced = 0, set_sizes = 0;
  std::uint64_t delta_bytes = 0, delta_ids = 0;  // serialized deltas, ids they carried
};

// One view stream on gRPC's callback API. The run's scheduler thread sends (at most one write
// in flight) and closes; gRPC's threads read and apply deltas. A hold keeps the stream alive
// until the scheduler has closed its write side, so OnDone comes only after the last Send.
class ViewerStream : public grpc::ClientBidiReactor<v1::ViewRequest, v1::SilhouetteDelta> {
 public:
  ViewerStream(v1::Silhouettes::Stub* stub, const LoadOptions& options,
               std::atomic<std::uint64_t>* answered)
      : answered_total_(answered) {
    request_.set_dataset(options.dataset);
    request_.set_method(MethodToProto(options.method));
    if (options.threshold) request_.set_threshold(*options.threshold);
    request_.set_boundary(BoundaryToProto(options.boundary));
    request_.set_ids(options.compact_ids ? v1::ID_ENCODING_RICE : v1::ID_ENCODING_PLAIN);
    AddDatasetMetadata(&context_, options.dataset);
    stub->async()->StreamSilhouettes(&context_, this);
    AddHold();
    StartRead(&delta_);
    StartCall();
  }

  // Scheduler thread. False when the send was skipped: a write still in flight or closing.
  bool Send(const Eigen::Vector3d& eye) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (write_in_flight_ || close_requested_ || broken_) return false;
      write_in_flight_ = true;
      sent_.push_back({seq_, Clock::now(), eye});
    }
    request_.set_seq(seq_++);
    SetEye(eye, request_.mutable_eye());
    StartWrite(&request_);
    return true;
  }

  // Scheduler thread; idempotent. Half-closes once no write is in flight.
  void RequestClose() {
    bool now = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (close_requested_) return;
      close_requested_ = true;
      now = !write_in_flight_;
      writes_done_started_ = now;
    }
    if (now) CloseWrites();
  }

  void Cancel() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      result_.cancelled_here = true;
    }
    context_.TryCancel();
  }
  bool broken() const {
    std::lock_guard<std::mutex> lock(mu_);
    return broken_;
  }
  bool done() const { return done_.load(std::memory_order_acquire); }
  // After done().
  StreamResult& result() { return result_; }

  void OnWriteDone(bool ok) override {
    bool close = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      write_in_flight_ = false;
      if (!ok) broken_ = true;
      request_.clear_dataset();  // only the first view names it
      close = close_requested_ && !writes_done_started_;
      writes_done_started_ = writes_done_started_ || close;
    }
    if (close) CloseWrites();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {
      std::lock_guard<std::mutex> lock(mu_);
      broken_ = true;  // the server ended the stream (normally after our half-close)
      return;
    }
    const Clock::time_point now = Clock::now();
    bool mismatch = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      StreamResult& r = result_;
      try {
        r.delta_ids += ApplyDelta(delta_, &r.set, &arcs_);
        r.delta_bytes += delta_.ByteSizeLong();
      } catch (const ClientError&) {
        mismatch = true;
      }
      while (!sent_.empty() && sent_.front().seq < delta_.seq()) sent_.pop_front();
      if (!sent_.empty() && sent_.front().seq == delta_.seq()) {
        r.latency_ms.push_back(static_cast<float>(Ms(now - sent_.front().at)));
        r.last_eye = sent_.front().eye;
        sent_.pop_front();
      } else {
        mismatch = true;  // a delta for a view never sent (or answered twice)
      }
      r.server_ms.push_back(static_cast<float>(delta_.server_ms()));
      ++r.answered;
      r.coalesced += delta_.coalesced();
      r.set_sizes += delta_.size();
      r.mismatch = r.mismatch || mismatch;
      broken_ = broken_ || mismatch;
    }
    answered_total_->fetch_add(1, std::memory_order_relaxed);
    if (mismatch) {
      context_.TryCancel();
      return;
    }
    StartRead(&delta_);
  }

  void OnDone(const grpc::Status& status) override {
    result_.status = status;
    done_.store(true, std::memory_order_release);  // the owner may delete this from now on
  }

 private:
  struct Sent {
    std::uint64_t seq;
    Clock::time_point at;
    Eigen::Vector3d eye;
  };

  void CloseWrites() {
    StartWritesDone();
    RemoveHold();
  }

  std::atomic<std::uint64_t>* answered_total_;
  grpc::ClientContext context_;
  v1::ViewRequest request_;
  v1::SilhouetteDelta delta_;
  std::vector<Arc> arcs_;
  std::uint64_t seq_ = 0;
  mutable std::mutex mu_;
  std::deque<Sent> sent_;
  bool write_in_flight_ = false;
  bool close_requested_ = false;
  bool writes_done_started_ = false;
  bool broken_ = false;
  std::atomic<bool> done_{false};
  StreamResult result_;
};

// Checks finished streams' sets against GetSilhouette on its own thread, so churn does not
// stall the scheduler.
class Verifier {
 public:
  Verifier(std::shared_ptr<grpc::Channel> channel, const LoadOptions& options)
      : stub_(v1::Silhouettes::NewStub(channel)), options_(options), thread_([this] { Loop(); }) {}
  ~Verifier() { Finish(); }

  void Add(std::vector<PointId> set, const Eigen::Vector3d& eye) {
    std::lock_guard<std::mutex> lock(mu_);
    jobs_.push_back({std::move(set), eye});
    cv_.notify_one();
  }

  // Waits for every job; idempotent.
  void Finish() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      stop_ = true;
      cv_.notify_one();
    }
    if (thread_.joinable()) thread_.join();
  }

  // After Finish.
  std::uint64_t verified = 0, mismatched = 0;
  std::map<std::string, std::uint64_t> errors;

 private:
  struct Job {
    std::vector<PointId> set;
    Eigen::Vector3d eye;
  };

  void Loop() {
    for (;;) {
      Job job;
      {
        std::unique_lock<std::mutex> lock(mu_);
        cv_.wait(lock, [&] { return stop_ || !jobs_.empty(); });
        if (jobs_.empty()) return;
        job = std::move(jobs_.front());
        jobs_.pop_front();
      }
      v1::GetSilhouetteRequest request;
      request.set_dataset(options_.dataset);
      SetEye(job.eye, request.mutable_eye());
      request.set_method(MethodToProto(options_.method));
      if (options_.threshold) request.set_threshold(*options_.threshold);
      request.set_boundary(BoundaryToProto(options_.boundary));
      v1::GetSilhouetteResponse response;
      // Asked again while the dataset's replica fails over (up to the deadline).
      const auto deadline = std::chrono::system_clock::now() + std::chrono::seconds(60);
      Backoff backoff;
      grpc::Status status;
      for (;;) {
        grpc::ClientContext context;
        context.set_deadline(deadline);
        AddDatasetMetadata(&context, options_.dataset);
        status = stub_->GetSilhouette(&context, request, &response);
        const auto wait = backoff.Next();
        if (status.ok() || !Reconnectable(status.error_code(), false) ||
            std::chrono::system_clock::now() + wait > deadline) {
          break;
        }
        std::this_thread::sleep_for(wait);
      }
      if (!status.ok()) {
        ++errors[StatusCodeName(status.error_code())];
      } else if (std::equal(job.set.begin(), job.set.end(), response.silhouette().begin(),
                            response.silhouette().end())) {
        ++verified;
      } else {
        ++mismatched;
      }
    }
  }

  std::unique_ptr<v1::Silhouettes::Stub> stub_;
  const LoadOptions& options_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::deque<Job> jobs_;
  bool stop_ = false;
  std::thread thread_;
};

void Validate(const LoadOptions& o) {
  auto bad = [](const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); };
  if (o.dataset.empty()) bad("load: the dataset name is empty");
  if (o.viewers < 1 || o.viewers > kMaxLoadViewers) {
    bad("load: viewers is " + std::to_string(o.viewers) + ", must be in [1, " +
        std::to_string(kMaxLoadViewers) + "]");
  }
  if (!(o.rate_hz > 0 && o.rate_hz <= 1000)) {
    bad("load: rate is " + std::to_string(o.rate_hz) + " Hz, must be in (0, 1000]");
  }
  if (!(o.duration_s > 0 && o.duration_s <= 86400)) {
    bad("load: duration is " + std::to_string(o.duration_s) + " s, must be in (0, 86400]");
  }
  if (o.channels < 0 || o.channels > o.viewers) {
    bad("load: channels is " + std::to_string(o.channels) +
        ", must be in [0, viewers] (0 = default)");
  }
  if (o.threshold && !(*o.threshold > 0 && *o.threshold < 1)) {
    bad("load: threshold must be in (0, 1)");
  }
  if (!std::isfinite(o.orbit_deg_per_s)) bad("load: the orbit speed must be finite");
  if (!(o.churn_s >= 0) || !std::isfinite(o.churn_s)) bad("load: churn must be >= 0 seconds");
  for (std::size_t i = 0; i < o.views.size(); ++i) {
    if (!o.views[i].allFinite()) bad("load: view " + std::to_string(i) + " is not finite");
  }
}

// Where viewer `i` looks from at its `tick`-th view.
class ViewPlan {
 public:
  ViewPlan(const LoadOptions& o, const v1::Dataset& dataset) : o_(o) {
    const auto &lo = dataset.stats().bounds_min(), &hi = dataset.stats().bounds_max();
    const Eigen::Vector3d a(lo.x(), lo.y(), lo.z()), b(hi.x(), hi.y(), hi.z());
    centre_ = 0.5 * (a + b);
    half_diagonal_ = std::max(0.5 * (b - a).norm(), 1e-9);
  }

  Eigen::Vector3d Eye(int i, std::uint64_t tick) const {
    if (!o_.views.empty()) {
      const std::size_t m = o_.views.size();
      const std::size_t start = static_cast<std::size_t>(i) * m / o_.viewers;
      return o_.views[(start + tick) % m];
    }
    const double frac = std::fmod(i * kGolden, 1.0);
    const double distance = half_diagonal_ * (2 + 2 * frac);
    const double elevation = (kPi / 4) * std::sin(2 * kPi * std::fmod(i * (1 - kGolden), 1.0));
    const double azimuth =
        2 * kPi * i / o_.viewers + o_.orbit_deg_per_s * (kPi / 180) * (tick / o_.rate_hz);
    return centre_ + distance * Eigen::Vector3d(std::cos(azimuth) * std::cos(elevation),
                                                std::sin(azimuth) * std::cos(elevation),
                                                std::sin(elevation));
  }

 private:
  const LoadOptions& o_;
  Eigen::Vector3d centre_;
  double half_diagonal_;
};

}  // namespace

std::uint64_t LoadReport::error_count() const {
  std::uint64_t n = 0;
  for (const auto& [code, count] : errors) n += count;
  return n;
}

LoadReport RunLoad(const std::string& target, const LoadOptions& options,
                   const std::function<void(double, const LoadReport&)>& progress) {
  Validate(options);
  const int viewers = options.viewers;
  const int num_channels = options.channels > 0 ? options.channels : std::min(viewers, 4);

  // Distinct channel arguments and local subchannel pools: one TCP connection per channel.
  std::vector<std::shared_ptr<grpc::Channel>> channels;
  std::vector<std::unique_ptr<v1::Silhouettes::Stub>> stubs;
  for (int c = 0; c < num_channels; ++c) {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(kMaxReceiveBytes);
    args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    args.SetInt("ptsil.load_channel", c);
    channels.push_back(CreateChannel(target, options.connection, args));
    stubs.push_back(v1::Silhouettes::NewStub(channels.back()));
  }

  v1::Dataset dataset = Client(target, options.connection).GetDataset(options.dataset);
  if (dataset.state() != v1::DATASET_STATE_READY) {
    throw ClientError(grpc::StatusCode::FAILED_PRECONDITION,
                      "dataset '" + options.dataset + "' is not READY");
  }
  const ViewPlan plan(options, dataset);

  LoadReport report;
  report.viewers = viewers;
  report.channels = num_channels;
  report.rate_hz = options.rate_hz;
  report.compact_ids = options.compact_ids;
  std::atomic<std::uint64_t> answered{0};
  std::vector<float> latency, server;
  std::uint64_t set_sizes = 0, delta_ids = 0;
  Verifier verifier(channels[0], options);

  bool draining = false;  // once set, failed streams are not replaced: their failures count
  auto retire = [&](std::unique_ptr<ViewerStream> stream) {
    StreamResult& r = stream->result();
    report.coalesced += r.coalesced;
    set_sizes += r.set_sizes;
    report.delta_bytes += r.delta_bytes;
    delta_ids += r.delta_ids;
    latency.insert(latency.end(), r.latency_ms.begin(), r.latency_ms.end());
    server.insert(server.end(), r.server_ms.begin(), r.server_ms.end());
    if (r.mismatch) {
      ++report.mismatched_streams;
    } else if (!r.status.ok() && !draining &&
               Reconnectable(r.status.error_code(), r.cancelled_here)) {
      ++report.reconnects;  // its replica went away: a new stream takes its place
    } else if (!r.status.ok()) {
      ++report.errors[StatusCodeName(r.status.error_code())];
    } else if (r.last_eye) {
      verifier.Add(std::move(r.set), *r.last_eye);
    } else {
      ++report.verified_streams;  // nothing answered: the empty set is trivially right
    }
  };

  std::vector<std::unique_ptr<ViewerStream>> closing;
  auto sweep = [&] {  // retires the closing streams that are done
    for (auto it = closing.begin(); it != closing.end();) {
      if ((*it)->done()) {
        retire(std::move(*it));
        it = closing.erase(it);
      } else {
        ++it;
      }
    }
  };

  struct Slot {
    std::unique_ptr<ViewerStream> stream;
    Backoff backoff;
    std::uint64_t tick = 0;
    Clock::time_point next, close_at, reopen_at;
  };
  const auto period = std::chrono::duration<double>(1.0 / options.rate_hz);
  const Clock::time_point start = Clock::now() + std::chrono::milliseconds(20);
  const Clock::time_point end = start + std::chrono::duration_cast<Clock::duration>(
                                            std::chrono::duration<double>(options.duration_s));
  const auto churn =
      std::chrono::duration_cast<Clock::duration>(std::chrono::duration<double>(options.churn_s));
  std::vector<Slot> slots(viewers);
  auto open = [&](int i, Clock::time_point now) {
    slots[i].stream =
        std::make_unique<ViewerStream>(stubs[i % num_channels].get(), options, &answered);
    ++report.streams;
    slots[i].close_at = options.churn_s > 0 ? now + churn : Clock::time_point::max();
  };
  auto tick_time = [&](int i, std::uint64_t k) {
    // Viewers are spread evenly over one period, so their sends do not all coincide.
    return start + std::chrono::duration_cast<Clock::duration>(
                       period * (static_cast<double>(k) + static_cast<double>(i) / viewers));
  };
  for (int i = 0; i < viewers; ++i) {
    open(i, start);
    if (options.churn_s > 0) slots[i].close_at = start + churn * (i + 1) / viewers;
    slots[i].next = tick_time(i, 0);
  }

  Clock::time_point next_progress = start + std::chrono::seconds(1);
  Clock::time_point last_wake = start - kSendQuantum;
  for (;;) {
    Clock::time_point wake = end;
    for (const Slot& s : slots) wake = std::min(wake, s.next);
    // Waking at most once per quantum sends the views that fell due together, which the
    // channels then carry in fewer system calls (costly on virtual machines) at the price of
    // up to a quantum of send jitter; latency is timed from the actual send.
    wake = std::max(wake, last_wake + kSendQuantum);
    std::this_thread::sleep_until(std::min(wake, end));
    last_wake = Clock::now();
    const Clock::time_point now = Clock::now();
    if (now >= end) break;
    for (int i = 0; i < viewers; ++i) {
      Slot& s = slots[i];
      if (s.next > now) continue;
      // Ticks missed because this thread fell behind are skipped, not sent late in a burst.
      const std::uint64_t due = static_cast<std::uint64_t>(
          std::max(0.0, std::floor(std::chrono::duration<double>(now - start) / period -
                                   static_cast<double>(i) / viewers)));
      if (due > s.tick) report.skipped += due - s.tick;
      s.tick = std::max(s.tick, due);
      const std::uint64_t k = s.tick++;
      s.next = tick_time(i, s.tick);
      if (s.stream && (s.stream->broken() || now >= s.close_at)) {
        const bool failed = s.stream->broken();
        s.stream->RequestClose();
        closing.push_back(std::move(s.stream));
        s.reopen_at = failed ? now + s.backoff.Next() : now;
        if (!failed) s.backoff.Reset();
      }
      if (!s.stream && now >= s.reopen_at) open(i, now);
      if (!s.stream) continue;
      if (s.stream->Send(plan.Eye(i, k))) {
        ++report.sent;
      } else {
        ++report.skipped;
      }
    }
    sweep();
    if (progress && now >= next_progress) {
      next_progress += std::chrono::seconds(1);
      report.answered = answered.load();
      progress(std::chrono::duration<double>(now - start).count(), report);
    }
  }
  report.duration_s = std::chrono::duration<double>(Clock::now() - start).count();

  // Drain: half-close every stream, wait for the last deltas, then check the sets.
  draining = true;
  for (Slot& s : slots) {
    if (!s.stream) continue;
    s.stream->RequestClose();
    closing.push_back(std::move(s.stream));
  }
  const Clock::time_point deadline = Clock::now() + kDrainTimeout;
  bool cancelled = false;
  while (!closing.empty()) {
    sweep();
    if (!cancelled && Clock::now() > deadline) {
      for (auto& c : closing) c->Cancel();  // their status (CANCELLED) counts as an error
      cancelled = true;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(2));
  }
  verifier.Finish();
  report.verified_streams += verifier.verified;
  report.mismatched_streams += verifier.mismatched;
  for (const auto& [code, count] : verifier.errors) report.errors[code] += count;

  report.answered = answered.load();
  report.achieved_hz = report.answered / (viewers * report.duration_s);
  report.mean_set_size = report.answered ? static_cast<double>(set_sizes) / report.answered : 0;
  report.bytes_per_delta =
      report.answered ? static_cast<double>(report.delta_bytes) / report.answered : 0;
  report.bytes_per_id = delta_ids ? static_cast<double>(report.delta_bytes) / delta_ids : 0;
  report.p50_ms = Quantile(&latency, 0.50);
  report.p95_ms = Quantile(&latency, 0.95);
  report.p99_ms = Quantile(&latency, 0.99);
  report.max_ms = latency.empty() ? 0 : *std::max_element(latency.begin(), latency.end());
  report.server_p50_ms = Quantile(&server, 0.50);
  report.server_p99_ms = Quantile(&server, 0.99);
  report.verified = report.error_count() == 0 && report.mismatched_streams == 0 &&
                    report.verified_streams + report.reconnects == report.streams &&
                    report.verified_streams >= static_cast<std::uint64_t>(viewers);
  return report;
}

std::string LoadReportJson(const LoadReport& r) {
  auto num = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.6g", v);
    return std::string(buf);
  };
  std::string errors = "{";
  for (const auto& [code, count] : r.errors) {
    if (errors.size() > 1) errors += ", ";
    errors += "\"" + code + "\": " + std::to_string(count);
  }
  errors += "}";
  return "{\"viewers\": " + std::to_string(r.viewers) + ", \"rate_hz\": " + num(r.rate_hz) +
         ", \"duration_s\": " + num(r.duration_s) + ", \"sent\": " + std::to_string(r.sent) +
         ", \"answered\": " + std::to_string(r.answered) +
         ", \"achieved_hz\": " + num(r.achieved_hz) + ", \"p50_ms\": " + num(r.p50_ms) +
         ", \"p95_ms\": " + num(r.p95_ms) + ", \"p99_ms\": " + num(r.p99_ms) +
         ", \"max_ms\": " + num(r.max_ms) + ", \"coalesced\": " + std::to_string(r.coalesced) +
         ", \"skipped\": " + std::to_string(r.skipped) + ", \"errors\": " + errors +
         ", \"reconnects\": " + std::to_string(r.reconnects) +
         ", \"verified\": " + (r.verified ? "true" : "false") +
         ", \"channels\": " + std::to_string(r.channels) +
         ", \"streams\": " + std::to_string(r.streams) +
         ", \"verified_streams\": " + std::to_string(r.verified_streams) +
         ", \"mismatched_streams\": " + std::to_string(r.mismatched_streams) +
         ", \"server_p50_ms\": " + num(r.server_p50_ms) +
         ", \"server_p99_ms\": " + num(r.server_p99_ms) +
         ", \"mean_set_size\": " + num(r.mean_set_size) +
         ", \"compact_ids\": " + (r.compact_ids ? "true" : "false") +
         ", \"delta_bytes\": " + std::to_string(r.delta_bytes) +
         ", \"bytes_per_delta\": " + num(r.bytes_per_delta) +
         ", \"bytes_per_id\": " + num(r.bytes_per_id) + "}";
}

}  // namespace ptsil
