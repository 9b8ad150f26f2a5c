#include "metrics.h"

#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include <cstring>
#include <exception>

#include "connection_cap.h"
#include "ptsil/error.h"
#include "ptsil/v1/ptsil.pb.h"
#include "registry.h"
#include "service.h"
#include "web_endpoint.h"

namespace ptsil::server {

static_assert(kMetricsDescriptors <= kMinReservedDescriptors / 8,
              "the descriptors the connection cap leaves out must cover the metrics endpoint's");

namespace {

namespace ix = grpc::experimental;

constexpr char kStreamSilhouettes[] = "/ptsil.v1.Silhouettes/StreamSilhouettes";

const char* CodeName(grpc::StatusCode code) {
  switch (code) {
    case grpc::OK:
      return "OK";
    case grpc::CANCELLED:
      return "CANCELLED";
    case grpc::UNKNOWN:
      return "UNKNOWN";
    case grpc::INVALID_ARGUMENT:
      return "INVALID_ARGUMENT";
    case grpc::DEADLINE_EXCEEDED:
      return "DEADLINE_EXCEEDED";
    case grpc::NOT_FOUND:
      return "NOT_FOUND";
    case grpc::ALREADY_EXISTS:
      return "ALREADY_EXISTS";
    case grpc::PERMISSION_DENIED:
      return "PERMISSION_DENIED";
    case grpc::RESOURCE_EXHAUSTED:
      return "RESOURCE_EXHAUSTED";
    case grpc::FAILED_PRECONDITION:
      return "FAILED_PRECONDITION";
    case grpc::ABORTED:
      return "ABORTED";
    case grpc::OUT_OF_RANGE:
      return "OUT_OF_RANGE";
    case grpc::UNIMPLEMENTED:
      return "UNIMPLEMENTED";
    case grpc::INTERNAL:
      return "INTERNAL";
    case grpc::UNAVAILABLE:
      return "UNAVAILABLE";
    case grpc::DATA_LOSS:
      return "DATA_LOSS";
    case grpc::UNAUTHENTICATED:
      return "UNAUTHENTICATED";
    default:
      return "UNKNOWN";
  }
}

// "/ptsil.v1.Silhouettes/Ingest" -> "ptsil.v1.Silhouettes/Ingest".
std::string MethodLabel(const char* method) {
  if (method == nullptr) return "unknown";
  return method[0] == '/' ? method + 1 : method;
}

prometheus::MetricFamily Family(const std::string& name, const std::string& help,
                                prometheus::MetricType type) {
  prometheus::MetricFamily f;
  f.name = name;
  f.help = help;
  f.type = type;
  return f;
}

}  // namespace

// Metrics kept as calls happen (the registry) and read when scraped (Collect). The families of
// calls, streams and deltas have a `transport` label: "grpc" for the gRPC server, "websocket"
// for the web endpoint (which it observes as its WebObserver).
struct Metrics::Impl : prometheus::Collectable, WebObserver {
  const Registry* datasets;
  const SilhouettesService* service;
  std::shared_ptr<ConnectionCap> cap;
  std::shared_ptr<prometheus::Registry> live = std::make_shared<prometheus::Registry>();
  prometheus::Family<prometheus::Counter>& rpcs =
      prometheus::BuildCounter()
          .Name("ptsil_rpcs_total")
          .Help("Calls finished, by method and gRPC status code")
          .Register(*live);
  prometheus::Family<prometheus::Gauge>& streams = prometheus::BuildGauge()
                                                       .Name("ptsil_open_streams")
                                                       .Help("Streaming calls open now, by method")
                                                       .Register(*live);
  prometheus::Family<prometheus::Histogram>& delta_family =
      prometheus::BuildHistogram()
          .Name("ptsil_delta_seconds")
          .Help(
              "Server time to compute one silhouette delta of a view stream (its server_ms), "
              "by transport")
          .Register(*live);
  prometheus::Family<prometheus::Counter>& coalesced_family =
      prometheus::BuildCounter()
          .Name("ptsil_coalesced_views_total")
          .Help("Views of view streams skipped because a newer view arrived first, by transport")
          .Register(*live);
  prometheus::Family<prometheus::Counter>& http_requests =
      prometheus::BuildCounter()
          .Name("ptsil_http_requests_total")
          .Help("Answers of the web endpoint (--http-listen), by path class and HTTP status")
          .Register(*live);
  prometheus::Family<prometheus::Counter>& frames =
      prometheus::BuildCounter()
          .Name("ptsil_websocket_frames_total")
          .Help("WebSocket frames of view streams: received (views) and sent (deltas)")
          .Register(*live);
  prometheus::Family<prometheus::Counter>& closes =
      prometheus::BuildCounter()
          .Name("ptsil_websocket_closes_total")
          .Help("WebSockets closed, by close code and by whom (server or viewer)")
          .Register(*live);
  struct Transport {
    prometheus::Histogram* delta_seconds;
    prometheus::Counter* coalesced;
  };
  Transport grpc_transport = AddTransport("grpc");
  Transport web_transport = AddTransport("websocket");
  prometheus::Gauge& web_streams =
      streams.Add({{"method", kStreamSilhouettes + 1}, {"transport", "websocket"}});
  prometheus::Counter& frames_received = frames.Add({{"direction", "received"}});
  prometheus::Counter& frames_sent = frames.Add({{"direction", "sent"}});
  std::unique_ptr<prometheus::Exposer> exposer;

  Impl(const Registry* r, const SilhouettesService* s, std::shared_ptr<ConnectionCap> c)
      : datasets(r), service(s), cap(std::move(c)) {}

  Transport AddTransport(const std::string& name) {
    return {&delta_family.Add({{"transport", name}},
                              prometheus::Histogram::BucketBoundaries{
                                  0.0001, 0.00025, 0.0005, 0.001, 0.002, 0.004, 0.008, 0.016, 0.032,
                                  0.064, 0.128, 0.256, 1.0}),
            &coalesced_family.Add({{"transport", name}})};
  }

  // WebObserver: the web endpoint's requests, view streams and frames.
  void HttpRequest(const char* path, int status) override {
    http_requests.Add({{"path", path}, {"code", std::to_string(status)}}).Increment();
  }
  void StreamOpened() override { web_streams.Increment(); }
  void StreamClosed() override { web_streams.Decrement(); }
  void StreamFinished(grpc::StatusCode code) override {
    rpcs.Add({{"method", kStreamSilhouettes + 1},
              {"code", CodeName(code)},
              {"transport", "websocket"}})
        .Increment();
  }
  void WebSocketClosed(int code, bool by_server) override {
    closes.Add({{"code", std::to_string(code)}, {"by", by_server ? "server" : "viewer"}})
        .Increment();
  }
  void FrameReceived() override { frames_received.Increment(); }
  void DeltaSent(double server_ms, std::uint64_t coalesced) override {
    frames_sent.Increment();
    web_transport.delta_seconds->Observe(server_ms / 1000.0);
    web_transport.coalesced->Increment(static_cast<double>(coalesced));
  }

  std::vector<prometheus::MetricFamily> Collect() const override {
    using prometheus::MetricType;
    auto uploads = Family("ptsil_uploads_in_flight",
                          "Uploads whose header was accepted and whose points are still arriving",
                          MetricType::Gauge);
    uploads.metric.emplace_back();
    uploads.metric.back().gauge.value = service->UploadsInFlight();
    auto resident = Family("ptsil_dataset_resident_bytes",
                           "Memory a dataset holds: points, and umbrellas and index when READY",
                           MetricType::Gauge);
    for (const auto& d : datasets->Held()) {
      prometheus::ClientMetric m;
      m.label.push_back({"dataset", d->name()});
      m.gauge.value = static_cast<double>(d->status().resident_bytes);
      resident.metric.push_back(std::move(m));
    }
    auto rejections = Family("ptsil_limit_rejections_total",
                             "Calls refused (RESOURCE_EXHAUSTED), uploads cancelled or connections "
                             "closed as accepted by a limit, by the limit's flag",
                             MetricType::Counter);
    auto by_flag = service->LimitRejections();
    if (cap) {
      by_flag["--max-connections"] = cap->refused_total();
      by_flag["--max-connections-per-client"] = cap->refused_per_client();
    }
    for (const auto& [flag, n] : by_flag) {
      prometheus::ClientMetric m;
      m.label.push_back({"limit", flag});
      m.counter.value = static_cast<double>(n);
      rejections.metric.push_back(std::move(m));
    }
    auto budget = Family("ptsil_memory_budget_bytes",
                         "The memory budget (--memory-budget), 0 = none", MetricType::Gauge);
    budget.metric.emplace_back();
    budget.metric.back().gauge.value = static_cast<double>(service->memory().limit());
    auto reserved =
        Family("ptsil_upload_reserved_bytes",
               "Bytes uploads in flight hold against the memory budget", MetricType::Gauge);
    reserved.metric.emplace_back();
    reserved.metric.back().gauge.value = static_cast<double>(service->memory().reserved());
    std::vector<prometheus::MetricFamily> all = {uploads, resident, rejections, budget, reserved};
    if (cap) {
      auto connections =
          Family("ptsil_connections_open",
                 "Connections open that --max-connections counts (gRPC and the web endpoint)",
                 MetricType::Gauge);
      connections.metric.emplace_back();
      connections.metric.back().gauge.value = cap->open();
      all.push_back(std::move(connections));
    }
    return all;
  }
};

namespace {

class MetricsInterceptor : public ix::Interceptor {
 public:
  MetricsInterceptor(ix::ServerRpcInfo* info, std::shared_ptr<Metrics::Impl> metrics)
      : metrics_(std::move(metrics)), method_(MethodLabel(info->method())) {
    view_stream_ =
        info->method() != nullptr && std::strcmp(info->method(), kStreamSilhouettes) == 0;
    if (info->type() != ix::ServerRpcInfo::Type::UNARY) {
      open_ = &metrics_->streams.Add({{"method", method_}, {"transport", "grpc"}});
      open_->Increment();
    }
  }
  ~MetricsInterceptor() override {
    if (open_) open_->Decrement();
  }

  void Intercept(ix::InterceptorBatchMethods* methods) override {
    if (view_stream_ &&
        methods->QueryInterceptionHookPoint(ix::InterceptionHookPoints::PRE_SEND_MESSAGE)) {
      const auto* delta = static_cast<const v1::SilhouetteDelta*>(methods->GetSendMessage());
      if (delta != nullptr) {
        metrics_->grpc_transport.delta_seconds->Observe(delta->server_ms() / 1000.0);
        metrics_->grpc_transport.coalesced->Increment(static_cast<double>(delta->coalesced()));
      }
    }
    if (methods->QueryInterceptionHookPoint(ix::InterceptionHookPoints::PRE_SEND_STATUS)) {
      const grpc::Status status = methods->GetSendStatus();
      metrics_->rpcs
          .Add(
              {{"method", method_}, {"code", CodeName(status.error_code())}, {"transport", "grpc"}})
          .Increment();
    }
    methods->Proceed();
  }

 private:
  std::shared_ptr<Metrics::Impl> metrics_;
  std::string method_;
  bool view_stream_ = false;
  prometheus::Gauge* open_ = nullptr;
};

class MetricsInterceptorFactory : public ix::ServerInterceptorFactoryInterface {
 public:
  explicit MetricsInterceptorFactory(std::shared_ptr<Metrics::Impl> metrics)
      : metrics_(std::move(metrics)) {}
  ix::Interceptor* CreateServerInterceptor(ix::ServerRpcInfo* info) override {
    return new MetricsInterceptor(info, metrics_);
  }

 private:
  std::shared_ptr<Metrics::Impl> metrics_;
};

}  // namespace

Metrics::Metrics(const std::string& listen, const Registry* registry,
                 const SilhouettesService* service, std::shared_ptr<ConnectionCap> cap)
    : impl_(std::make_shared<Impl>(registry, service, std::move(cap))) {
  try {
    // civetweb's options that bound its descriptors (kMetricsDescriptors, metrics.h).
    impl_->exposer = std::make_unique<prometheus::Exposer>(std::vector<std::string>{
        "listening_ports", listen, "num_threads", std::to_string(kMetricsThreads),
        "connection_queue", std::to_string(kMetricsQueue), "request_timeout_ms",
        std::to_string(kMetricsRequestTimeoutMs), "enable_keep_alive", "no"});
  } catch (const std::exception& e) {
    throw Error(ErrorCode::kFailedPrecondition,
                "--metrics-listen: cannot listen on " + listen + ": " + e.what());
  }
  impl_->exposer->RegisterCollectable(impl_->live);
  impl_->exposer->RegisterCollectable(impl_);
}

// Calls still running may keep impl_ alive a while; nothing scrapes it once this returns.
Metrics::~Metrics() { impl_->exposer.reset(); }

int Metrics::port() const {
  const auto ports = impl_->exposer->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

std::vector<std::unique_ptr<ix::ServerInterceptorFactoryInterface>>
Metrics::InterceptorFactories() {
  std::vector<std::unique_ptr<ix::ServerInterceptorFactoryInterface>> out;
  out.push_back(std::make_unique<MetricsInterceptorFactory>(impl_));
  return out;
}

std::shared_ptr<WebObserver> Metrics::web_observer() {
  return std::shared_ptr<WebObserver>(impl_, impl_.get());
}

}  // namespace ptsil::server
