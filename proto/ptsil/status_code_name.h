#pragma once

// The names of gRPC status codes, for messages and JSON bodies (server and client alike).

namespace ptsil {

/// Name of a grpc::StatusCode value, e.g. "INVALID_ARGUMENT"; "UNKNOWN_CODE" for other values.
const char* StatusCodeName(int code);

}  // namespace ptsil
