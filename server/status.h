#pragma once

#include <exception>
#include <stdexcept>
#include <string>

#include <grpcpp/support/status.h>

namespace ptsil::server {

/// A failure that is best expressed directly as a gRPC status (ALREADY_EXISTS, UNAVAILABLE, ...),
/// for the few server-side conditions that have no ptsil::ErrorCode.
class StatusError : public std::runtime_error {
 public:
  StatusError(grpc::StatusCode code, const std::string& message)
      : std::runtime_error(message), code_(code) {}
  grpc::StatusCode code() const { return code_; }

 private:
  grpc::StatusCode code_;
};

/// A failed file operation as the status a client should see: RESOURCE_EXHAUSTED for a full
/// disk or quota, FAILED_PRECONDITION for a read-only or forbidden path, UNAVAILABLE for the rest
/// (I/O errors, a vanished directory): never INTERNAL, which is for bugs. The message is
/// "<what> <path>: <strerror(err)>".
StatusError FileError(const std::string& what, const std::string& path, int err);
/// The status code FileError gives `err`.
grpc::StatusCode CodeForErrno(int err);

/// The one mapping from exceptions to gRPC status: ptsil::Error by its ErrorCode, StatusError as
/// it says, std::bad_alloc as RESOURCE_EXHAUSTED, anything else INTERNAL. The message is kept.
grpc::Status ToStatus(std::exception_ptr error);

/// Runs f() and returns OK, or the mapped status of what it threw.
template <typename F>
grpc::Status Guard(F&& f) {
  try {
    f();
    return grpc::Status::OK;
  } catch (...) {
    return ToStatus(std::current_exception());
  }
}

}  // namespace ptsil::server
