#include "ptsil/health.h"

#include <chrono>
#include <future>
#include <vector>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

namespace ptsil {

// The health messages are encoded by hand (the stubs of grpc.health.v1 are not built here):
// HealthCheckRequest is field 1, the service name; HealthCheckResponse field 1, the status enum
// (1 = SERVING).
grpc::Status CheckHealth(const std::string& target, const Connection& connection,
                         const std::string& service, double timeout_s, bool* serving) {
  *serving = false;
  if (service.size() > 127) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "health: the service name has more than 127 characters");
  }
  const std::string request_bytes =
      service.empty() ? "" : std::string("\x0a", 1) + static_cast<char>(service.size()) + service;
  auto channel = CreateChannel(target, connection, grpc::ChannelArguments());
  grpc::GenericStub stub(channel);
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() +
                       std::chrono::duration_cast<std::chrono::system_clock::duration>(
                           std::chrono::duration<double>(timeout_s)));
  grpc::Slice slice(request_bytes);
  grpc::ByteBuffer request(&slice, 1), response;
  std::promise<grpc::Status> done;
  stub.UnaryCall(&context, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request, &response,
                 [&](grpc::Status s) { done.set_value(s); });
  const grpc::Status status = done.get_future().get();
  std::vector<grpc::Slice> slices;
  std::string bytes;
  if (status.ok() && response.Dump(&slices).ok()) {
    for (const auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
  }
  *serving = status.ok() && bytes == std::string("\x08\x01", 2);
  return status;
}

}  // namespace ptsil
