#include "ptsil/error.h"

#include <cerrno>

namespace ptsil {

ErrorCode ErrorCodeForErrno(int err) {
  switch (err) {
    case ENOSPC:
    case EDQUOT:
    case EFBIG:
      return ErrorCode::kResourceExhausted;
    case EROFS:
    case EACCES:
    case EPERM:
      return ErrorCode::kFailedPrecondition;
    case ENOENT:
    case ENOTDIR:
      return ErrorCode::kNotFound;
    default:
      return ErrorCode::kUnavailable;
  }
}

}  // namespace ptsil
