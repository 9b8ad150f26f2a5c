#include "status.h"

#include <cerrno>
#include <cstring>
#include <new>

#include "ptsil/error.h"

namespace ptsil::server {

grpc::StatusCode CodeForErrno(int err) {
  switch (ErrorCodeForErrno(err)) {
    case ErrorCode::kResourceExhausted:
      return grpc::StatusCode::RESOURCE_EXHAUSTED;
    case ErrorCode::kFailedPrecondition:
      return grpc::StatusCode::FAILED_PRECONDITION;
    default:  // a vanished file or directory too: the storage, not the request, is at fault
      return grpc::StatusCode::UNAVAILABLE;
  }
}

StatusError FileError(const std::string& what, const std::string& path, int err) {
  return StatusError(CodeForErrno(err), what + " " + path + ": " + std::strerror(err));
}

grpc::Status ToStatus(std::exception_ptr error) {
  try {
    std::rethrow_exception(error);
  } catch (const Error& e) {
    grpc::StatusCode code = grpc::StatusCode::INTERNAL;
    switch (e.code()) {
      case ErrorCode::kInvalidArgument:
        code = grpc::StatusCode::INVALID_ARGUMENT;
        break;
      case ErrorCode::kNotFound:
        code = grpc::StatusCode::NOT_FOUND;
        break;
      case ErrorCode::kFailedPrecondition:
        code = grpc::StatusCode::FAILED_PRECONDITION;
        break;
      case ErrorCode::kResourceExhausted:
        code = grpc::StatusCode::RESOURCE_EXHAUSTED;
        break;
      case ErrorCode::kDataLoss:
        code = grpc::StatusCode::DATA_LOSS;
        break;
      case ErrorCode::kUnavailable:
        code = grpc::StatusCode::UNAVAILABLE;
        break;
      case ErrorCode::kCancelled:
        code = grpc::StatusCode::CANCELLED;
        break;
      case ErrorCode::kInternal:
        code = grpc::StatusCode::INTERNAL;
        break;
    }
    return grpc::Status(code, e.what());
  } catch (const StatusError& e) {
    return grpc::Status(e.code(), e.what());
  } catch (const std::bad_alloc&) {
    return grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "out of memory");
  } catch (const std::exception& e) {
    return grpc::Status(grpc::StatusCode::INTERNAL, e.what());
  } catch (...) {
    return grpc::Status(grpc::StatusCode::INTERNAL, "unknown error");
  }
}

}  // namespace ptsil::server
