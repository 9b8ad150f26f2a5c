#include "server.h"

#include <chrono>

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
  registry_->LoadStored();
  if (options_.demo) registry_->AddDemo(options_.demo_points);
  impl_->compute = std::make_unique<WorkerPool>(ResolveThreads(options_.threads));
  impl_->service = std::make_unique<SilhouettesService>(registry_.get(), impl_->compute.get(),
                                                        options_.max_send_bytes);
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  builder.AddListeningPort(options_.listen, grpc::InsecureServerCredentials(), &port_);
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
  spdlog::info("listening on {} (port {}), data in {}", options_.listen, port_, options_.data_dir);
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
