#include "server.h"

#include <algorithm>
#include <chrono>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/impl/server_builder_plugin.h>
#include <spdlog/spdlog.h>

#include "connection_cap.h"
#include "listen.h"
#include "metrics.h"
#include "ptsil/error.h"
#include "ptsil/io.h"
#include "ptsil/parallel.h"
#include "service.h"
#include "web_endpoint.h"
#include "worker_pool.h"

namespace ptsil::server {

constexpr char kServiceName[] = "ptsil.v1.Silhouettes";

// Linking grpc++_reflection registers its plugin with every ServerBuilder (a static
// initializer), so reflection would always be on; this option takes it out again.
class WithoutReflection : public grpc::ServerBuilderOption {
 public:
  void UpdateArguments(grpc::ChannelArguments*) override {}
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>* plugins) override {
    plugins->erase(
        std::remove_if(plugins->begin(), plugins->end(),
                       [](const std::unique_ptr<grpc::ServerBuilderPlugin>& p) {
                         return dynamic_cast<grpc::reflection::ProtoServerReflectionPlugin*>(
                                    p.get()) != nullptr;
                       }),
        plugins->end());
  }
};

// Plaintext, TLS, or TLS that requires a client certificate signed by tls_client_ca.
std::shared_ptr<grpc::ServerCredentials> Credentials(const ServerOptions& o) {
  if (o.tls_cert.empty() != o.tls_key.empty()) {
    throw Error(ErrorCode::kInvalidArgument, "--tls-cert and --tls-key go together");
  }
  if (!o.tls_client_ca.empty() && o.tls_cert.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                "--tls-client-ca needs --tls-cert and --tls-key (client certificates are "
                "checked over TLS only)");
  }
  if (o.tls_cert.empty()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl(
      o.tls_client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                              : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  ssl.pem_key_cert_pairs.push_back(
      {ReadWholeFile(o.tls_key, "--tls-key"), ReadWholeFile(o.tls_cert, "--tls-cert")});
  if (!o.tls_client_ca.empty())
    ssl.pem_root_certs = ReadWholeFile(o.tls_client_ca, "--tls-client-ca");
  return grpc::SslServerCredentials(ssl);
}

struct Server::Impl {
  std::shared_ptr<ConnectionCap> cap;  // gRPC's and the web endpoint's connections
  std::unique_ptr<WorkerPool> compute;
  std::unique_ptr<SilhouettesService> service;
  std::unique_ptr<grpc::Server> server;
  std::unique_ptr<WebEndpoint> web;
  std::unique_ptr<Metrics> metrics;  // last: gone before what it reads
};

Server::Server(ServerOptions options) : options_(std::move(options)), impl_(new Impl) {
  if (!options_.auth_tokens.empty()) {
    auth_ = std::make_unique<TokenAuth>(options_.auth_tokens);
    spdlog::info("auth tokens: {} loaded from {}", auth_->size(), options_.auth_tokens);
  }
  RegistryOptions r;
  r.data_dir = options_.data_dir;
  r.store = options_.store;
  r.threads = options_.threads;
  r.max_points = options_.max_points;
  r.max_datasets = options_.max_datasets;
  r.before_preprocess = options_.before_preprocess;
  registry_ = std::make_unique<Registry>(std::move(r));
}

Server::~Server() { Shutdown(); }

void Server::Start() {
  const ListenAddress address = ParseListenAddress(options_.listen);
  const auto credentials = Credentials(options_);
  const bool guarded = !options_.tls_cert.empty() && auth_;
  if (!address.loopback && !guarded) {
    if (!options_.insecure) {
      throw Error(ErrorCode::kFailedPrecondition,
                  "refusing to listen on " + options_.listen +
                      " without TLS and tokens: anyone who reaches it could read, upload and "
                      "delete datasets. Give --tls-cert/--tls-key and --auth-tokens, or "
                      "--insecure if the network is trusted");
    }
    spdlog::warn("--insecure: serving {} without {}", options_.listen,
                 options_.tls_cert.empty() ? (auth_ ? "TLS" : "TLS and tokens") : "tokens");
  }
  registry_->LoadStored();
  if (options_.limits.memory_budget == 0) {
    spdlog::info("memory budget none (--memory-budget 0)");
  } else {
    spdlog::info("memory budget {} bytes (--memory-budget)", options_.limits.memory_budget);
  }
  if (options_.demo) registry_->AddDemo(options_.demo_points);
  impl_->compute = std::make_unique<WorkerPool>(ResolveThreads(options_.threads));
  impl_->service = std::make_unique<SilhouettesService>(
      registry_.get(), impl_->compute.get(), options_.max_send_bytes, auth_.get(), options_.limits);
  grpc::EnableDefaultHealthCheckService(true);  // open to all: probes carry no token
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  // Connections, gRPC's and the web endpoint's together: at most max_connections open (below
  // the open-file limit) and half of them from one address, unless set; those past a cap are
  // closed as they are accepted. Made first: the metrics read it.
  const Limits& l = options_.limits;
  const int connections = l.max_connections ? l.max_connections : DefaultMaxConnections();
  const int per_client =
      l.max_connections_per_client ? l.max_connections_per_client : std::max(1, connections / 2);
  impl_->cap = std::make_shared<ConnectionCap>(connections, per_client);
  spdlog::info(
      "connections capped at {} (--max-connections), {} per client address "
      "(--max-connections-per-client)",
      connections, per_client);
  grpc::ServerBuilder builder;
  if (!options_.metrics_listen.empty()) StartMetrics(&builder);
  // Reflection tells anyone the whole API; off unless asked for.
  if (!options_.reflection) builder.SetOption(std::make_unique<WithoutReflection>());
  builder.AddListeningPort(options_.listen, credentials, &port_);
  // gRPC sets SO_REUSEPORT by default, which lets a second server bind the same port and take
  // half of the new connections; a port in use must make the second server fail instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  // Connections: a bounded number of concurrent streams each; closed when idle; peers that stop
  // answering pings are dropped, and clients that ping too often are sent away.
  builder.AddChannelArgument(GRPC_ARG_MAX_CONCURRENT_STREAMS, l.max_streams_per_connection);
  builder.AddChannelArgument(GRPC_ARG_MAX_CONNECTION_IDLE_MS,
                             static_cast<int>(l.idle_timeout_s * 1000));
  builder.AddChannelArgument(GRPC_ARG_SERVER_HANDSHAKE_TIMEOUT_MS, 20000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 60000);
  builder.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 20000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 10000);
  builder.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 2);
  builder.SetOption(ConnectionCap::Option(impl_->cap));
  builder.SetMaxReceiveMessageSize(static_cast<int>(options_.max_receive_bytes));
  builder.SetMaxSendMessageSize(static_cast<int>(options_.max_send_bytes));
  builder.RegisterService(impl_->service.get());
  impl_->server = builder.BuildAndStart();
  if (!impl_->server || port_ == 0) {
    throw Error(ErrorCode::kFailedPrecondition,
                "cannot listen on " + options_.listen +
                    ": the port is in use or the host is not an address of this machine");
  }
  impl_->server->GetHealthCheckService()->SetServingStatus(kServiceName, true);
  running_ = true;
  if (!options_.http_listen.empty()) {
    WebOptions w;
    w.listen = options_.http_listen;
    w.max_frame_bytes = options_.max_receive_bytes;
    w.max_send_bytes = options_.max_send_bytes;
    w.idle_timeout_s = l.idle_timeout_s;
    w.insecure = options_.insecure;
    w.cap = impl_->cap;
    if (impl_->metrics) w.observer = impl_->metrics->web_observer();
    impl_->web = std::make_unique<WebEndpoint>(w, registry_.get(), impl_->compute.get(),
                                               auth_.get(), &impl_->service->stream_slots());
    impl_->web->Start();
  }
  spdlog::info("listening on {} (port {}), {}, data in {}{}", options_.listen, port_,
               options_.tls_cert.empty()        ? "plaintext"
               : options_.tls_client_ca.empty() ? "TLS"
                                                : "TLS with client certificates",
               options_.store.empty() ? options_.data_dir : options_.store,
               options_.store.empty() ? "" : " (shared store)");
}

// /metrics has no TLS and no tokens: off-host only with --insecure.
void Server::StartMetrics(grpc::ServerBuilder* builder) {
  const ListenAddress address = ParseListenAddress(options_.metrics_listen);
  if (!address.loopback && !options_.insecure) {
    throw Error(ErrorCode::kFailedPrecondition,
                "refusing to serve metrics on " + options_.metrics_listen +
                    ": /metrics has no TLS and no tokens and names every dataset. Use a loopback "
                    "address, or --insecure if the network is trusted");
  }
  impl_->metrics = std::make_unique<Metrics>(options_.metrics_listen, registry_.get(),
                                             impl_->service.get(), impl_->cap);
  builder->experimental().SetInterceptorCreators(impl_->metrics->InterceptorFactories());
  spdlog::info("metrics on http://{}/metrics (metrics port {})", options_.metrics_listen,
               impl_->metrics->port());
}

int Server::metrics_port() const { return impl_->metrics ? impl_->metrics->port() : 0; }

int Server::http_port() const { return impl_->web ? impl_->web->port() : 0; }

bool Server::ReloadTokens() {
  if (!auth_) {
    spdlog::warn("SIGHUP: no --auth-tokens file to reload");
    return false;
  }
  try {
    auth_->Reload();
  } catch (const std::exception& e) {
    spdlog::error("auth tokens not reloaded, keeping the {} token(s) in force: {}", auth_->size(),
                  e.what());
    return false;
  }
  spdlog::info("auth tokens reloaded: {} from {}", auth_->size(), auth_->path());
  return true;
}

void Server::Shutdown(double grace_seconds) {
  if (running_) {
    running_ = false;
    spdlog::info("shutting down");
    impl_->server->GetHealthCheckService()->Shutdown();
    registry_->CancelPreprocessing();
    if (impl_->web) impl_->web->Shutdown(grace_seconds);
    const auto deadline = std::chrono::system_clock::now() +
                          std::chrono::milliseconds(static_cast<long>(grace_seconds * 1000));
    impl_->server->Shutdown(deadline);
    impl_->server->Wait();
  }
  registry_->Shutdown();
  if (impl_->compute) impl_->compute->Stop();
}

}  // namespace ptsil::server
