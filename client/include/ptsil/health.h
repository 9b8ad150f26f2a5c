#pragma once

// grpc.health.v1.Health/Check from the client side: what `ptsil-client health`, the container's
// HEALTHCHECK and the cluster scripts ask a server (health is open: no token needed).

#include <string>

#include <grpcpp/support/status.h>

#include "ptsil/connection.h"

namespace ptsil {

/// Asks `target` whether `service` ("" = the whole server, or "ptsil.v1.Silhouettes") is
/// SERVING, waiting at most `timeout_s`. Returns the call's status; *serving is true only for a
/// SERVING answer.
grpc::Status CheckHealth(const std::string& target, const Connection& connection,
                         const std::string& service, double timeout_s, bool* serving);

}  // namespace ptsil
