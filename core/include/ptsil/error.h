#pragma once

#include <stdexcept>
#include <string>

namespace ptsil {

/// What kind of failure an Error reports; the service maps each to one gRPC status code.
enum class ErrorCode {
  kInvalidArgument,     // malformed input: a file, a parameter, a view
  kNotFound,            // a named thing does not exist (file, dataset)
  kFailedPrecondition,  // the object is not in a state that allows the call
  kResourceExhausted,   // a size or count limit was hit
  kDataLoss,            // stored data failed its checksum or is truncated
  kUnavailable,         // a resource the call needs (the disk) failed; a retry may work
  kCancelled,           // a long computation was cancelled through its progress callback
  kInternal,            // a broken invariant: a bug
};

/// The one exception type core throws. The message names the offending file, line, byte offset,
/// field or index, so that it can be shown to a user as it is.
class Error : public std::runtime_error {
 public:
  Error(ErrorCode code, const std::string& message) : std::runtime_error(message), code_(code) {}
  ErrorCode code() const { return code_; }

 private:
  ErrorCode code_;
};

/// The ErrorCode for a failed file operation's errno: kResourceExhausted for a full disk or quota
/// (ENOSPC, EDQUOT, EFBIG), kFailedPrecondition for a read-only or forbidden path (EROFS, EACCES,
/// EPERM), kNotFound for a missing directory (ENOENT, ENOTDIR), kUnavailable for the rest (EIO,
/// ...): never kInternal, which is for bugs.
ErrorCode ErrorCodeForErrno(int err);

}  // namespace ptsil
