#include "server.h"

#include <cerrno>
#include <chrono>
#include <cstring>
#include <fstream>
#include <sstream>

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include "listen.h"
#include "ptsil/error.h"
#include "ptsil/parallel.h"
#include "service.h"
#include "worker_pool.h"

namespace ptsil::server {

constexpr char kServiceName[] = "ptsil.v1.Silhouettes";

std::string ReadPem(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  if (in) s << in.rdbuf();
  if (!in || in.bad()) {
    throw Error(ErrorCode::kInvalidArgument,
                std::string(flag) + " " + path + ": cannot read: " + std::strerror(errno));
  }
  return s.str();
}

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
      {ReadPem(o.tls_key, "--tls-key"), ReadPem(o.tls_cert, "--tls-cert")});
  if (!o.tls_client_ca.empty()) ssl.pem_root_certs = ReadPem(o.tls_client_ca, "--tls-client-ca");
  return grpc::SslServerCredentials(ssl);
}

struct Server::Impl {
  std::unique_ptr<WorkerPool> compute;
  std::unique_ptr<SilhouettesService> service;
  std::unique_ptr<grpc::Server> server;
};

Server::Server(ServerOptions options) : options_(std::move(options)), impl_(new Impl) {
  RegistryOptions r;
  r.data_dir = options_.data_dir;
  r.threads = options_.threads;
  r.max_points = options_.max_points;
  r.max_datasets = options_.max_datasets;
  r.before_preprocess = options_.before_preprocess;
  registry_ = std::make_unique<Registry>(std::move(r));
}

Server::~Server() { Shutdown(); }

void Server::Start() {
  ParseListenAddress(options_.listen);  // before touching the data directory
  const auto credentials = Credentials(options_);
  registry_->LoadStored();
  if (options_.demo) registry_->AddDemo(options_.demo_points);
  impl_->compute = std::make_unique<WorkerPool>(ResolveThreads(options_.threads));
  impl_->service = std::make_unique<SilhouettesService>(registry_.get(), impl_->compute.get(),
                                                        options_.max_send_bytes);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options_.listen, credentials, &port_);
  // gRPC sets SO_REUSEPORT by default, which lets a second server bind the same port and take
  // half of the new connections; a port in use must make the second server fail instead.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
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
  spdlog::info("listening on {} (port {}), {}, data in {}", options_.listen, port_,
               options_.tls_cert.empty()        ? "plaintext"
               : options_.tls_client_ca.empty() ? "TLS"
                                                : "TLS with client certificates",
               options_.data_dir);
}

void Server::Shutdown(double grace_seconds) {
  if (running_) {
    running_ = false;
    spdlog::info("shutting down");
    impl_->server->GetHealthCheckService()->Shutdown();
    registry_->CancelPreprocessing();
    const auto deadline = std::chrono::system_clock::now() +
                          std::chrono::milliseconds(static_cast<long>(grace_seconds * 1000));
    impl_->server->Shutdown(deadline);
    impl_->server->Wait();
  }
  registry_->Shutdown();
  if (impl_->compute) impl_->compute->Stop();
}

}  // namespace ptsil::server
