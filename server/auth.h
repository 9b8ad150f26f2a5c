#pragma once

// Bearer tokens with roles (--auth-tokens FILE): who may call what.

#include <cstddef>
#include <shared_mutex>
#include <string>
#include <utility>
#include <vector>

#include <grpcpp/server_context.h>
#include <grpcpp/support/status.h>

namespace ptsil::server {

/// What a token may do; each role includes the ones below it.
enum class Role {
  kRead = 1,   // ListDatasets, GetDataset, WatchDataset, Export, StreamSilhouettes, GetSilhouette
  kWrite = 2,  // + Ingest
  kAdmin = 3,  // + DeleteDataset
};

/// "read", "write", "admin".
const char* RoleName(Role role);

/// The tokens of one file, one "ROLE TOKEN" per line ('#' starts a comment, blank lines are
/// skipped). Thread-safe; Reload() swaps the whole set at once.
class TokenAuth {
 public:
  /// Loads `path` (see Reload). Throws like Reload.
  explicit TokenAuth(std::string path);

  /// Reads the file again and replaces the tokens. Throws Error(kInvalidArgument) naming the file
  /// (and line) if it cannot be read, is readable or writable by group or others, has a malformed
  /// line, an unknown role, a token shorter than 16 characters or outside printable ASCII, a
  /// token twice, or no token at all; the tokens in force are then kept.
  void Reload();

  /// OK if the call's "authorization: Bearer TOKEN" metadata names a token whose role includes
  /// `needed`; UNAUTHENTICATED if it is missing or unknown; PERMISSION_DENIED naming `method` and
  /// both roles otherwise.
  grpc::Status Check(const grpc::ServerContextBase& context, Role needed, const char* method) const;
  /// The same verdict for an authorization value ("Bearer TOKEN") from another transport (the web
  /// endpoint); null when the request carries none.
  grpc::Status CheckAuthorization(const std::string* authorization, Role needed,
                                  const char* method) const;

  /// How many tokens are in force.
  std::size_t size() const;
  const std::string& path() const { return path_; }

 private:
  const std::string path_;
  mutable std::shared_mutex mu_;
  std::vector<std::pair<std::string, Role>> tokens_;
};

}  // namespace ptsil::server
