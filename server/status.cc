#include "status.h"

#include <cerrno>
#include <cstring>
#include <new>

#include "ptsil/error.h"

namespace ptsil::server {

grpc::StatusCode CodeForErrno(int err) {
  if (err == ENOSPC || err == EDQUOT || err == EFBIG) return grpc::StatusCode::RESOURCE_EXHAUSTED;
  if (err == EROFS || err == EACCES || err == EPERM) return grpc::StatusCode::FAILED_PRECONDITION;
  return grpc::StatusCode::UNAVAILABLE;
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
