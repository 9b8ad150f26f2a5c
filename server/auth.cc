#include "auth.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <sstream>

#include "ptsil/error.h"

namespace ptsil::server {
namespace {

constexpr std::size_t kMinTokenLength = 16;

// Compares in time independent of where the strings differ, so response times do not reveal
// how much of a guessed token was right.
bool SameToken(const std::string& a, const std::string& b) {
  if (a.size() != b.size()) return false;
  unsigned char diff = 0;
  for (std::size_t i = 0; i < a.size(); ++i) diff |= static_cast<unsigned char>(a[i] ^ b[i]);
  return diff == 0;
}

std::string ReadPrivateFile(const std::string& path) {
  auto fail = [&](const std::string& why) {
    return Error(ErrorCode::kInvalidArgument, "auth tokens file " + path + ": " + why);
  };
  // O_NONBLOCK: a FIFO put there must not hang the server (it is refused below).
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) throw fail(std::strerror(errno));
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw fail("not a regular file");
  }
  if ((st.st_mode & 077) != 0) {
    ::close(fd);
    char mode[8];
    std::snprintf(mode, sizeof mode, "%04o", static_cast<unsigned>(st.st_mode & 07777));
    throw fail(std::string("is accessible by group or others (mode ") + mode +
               "); it holds secrets: chmod 600 " + path);
  }
  std::string text;
  char buf[4096];
  for (;;) {
    const ssize_t n = ::read(fd, buf, sizeof buf);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) {
      const int err = errno;
      ::close(fd);
      throw fail(std::strerror(err));
    }
    if (n == 0) break;
    text.append(buf, static_cast<std::size_t>(n));
    if (text.size() > (1 << 20)) {
      ::close(fd);
      throw fail("larger than 1 MiB");
    }
  }
  ::close(fd);
  return text;
}

}  // namespace

const char* RoleName(Role role) {
  switch (role) {
    case Role::kRead:
      return "read";
    case Role::kWrite:
      return "write";
    case Role::kAdmin:
      return "admin";
  }
  return "unknown";
}

TokenAuth::TokenAuth(std::string path) : path_(std::move(path)) { Reload(); }

void TokenAuth::Reload() {
  std::istringstream in(ReadPrivateFile(path_));
  std::vector<std::pair<std::string, Role>> tokens;
  std::vector<int> lines;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    auto fail = [&](const std::string& why) {
      return Error(ErrorCode::kInvalidArgument,
                   "auth tokens file " + path_ + " line " + std::to_string(number) + ": " + why);
    };
    const std::size_t hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    std::istringstream fields(line);
    std::string role_name, token, extra;
    if (!(fields >> role_name)) continue;  // blank or comment
    if (!(fields >> token) || (fields >> extra)) throw fail("expected 'ROLE TOKEN'");
    Role role;
    if (role_name == "read") {
      role = Role::kRead;
    } else if (role_name == "write") {
      role = Role::kWrite;
    } else if (role_name == "admin") {
      role = Role::kAdmin;
    } else {
      throw fail("unknown role '" + role_name + "' (read, write or admin)");
    }
    if (token.size() < kMinTokenLength) {
      throw fail("the token has " + std::to_string(token.size()) + " characters, at least " +
                 std::to_string(kMinTokenLength) + " are needed");
    }
    for (const char c : token) {
      if (c < 0x21 || c > 0x7e) throw fail("the token has a character outside printable ASCII");
    }
    for (std::size_t i = 0; i < tokens.size(); ++i) {
      if (tokens[i].first == token) {
        throw fail("the same token as line " + std::to_string(lines[i]));
      }
    }
    tokens.emplace_back(token, role);
    lines.push_back(number);
  }
  if (tokens.empty()) {
    throw Error(ErrorCode::kInvalidArgument, "auth tokens file " + path_ + " holds no token");
  }
  std::unique_lock<std::shared_mutex> lock(mu_);
  tokens_ = std::move(tokens);
}

grpc::Status TokenAuth::Check(const grpc::ServerContextBase& context, Role needed,
                              const char* method) const {
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  if (it == metadata.end()) return CheckAuthorization(nullptr, needed, method);
  const std::string value(it->second.data(), it->second.size());
  return CheckAuthorization(&value, needed, method);
}

grpc::Status TokenAuth::CheckAuthorization(const std::string* authorization, Role needed,
                                           const char* method) const {
  if (!authorization) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        std::string(method) +
                            ": no 'authorization: Bearer TOKEN' metadata (ptsil-client "
                            "--token-file FILE or $PTSIL_TOKEN)");
  }
  const std::string& value = *authorization;
  constexpr char kScheme[] = "bearer ";
  bool bearer = value.size() > sizeof kScheme - 1;
  for (std::size_t i = 0; bearer && i < sizeof kScheme - 1; ++i) {
    bearer = std::tolower(static_cast<unsigned char>(value[i])) == kScheme[i];
  }
  if (!bearer) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        std::string(method) + ": the authorization metadata is not 'Bearer TOKEN'");
  }
  const std::string token = value.substr(sizeof kScheme - 1);
  std::shared_lock<std::shared_mutex> lock(mu_);
  const std::pair<std::string, Role>* found = nullptr;
  for (const auto& entry : tokens_) {
    if (SameToken(entry.first, token)) found = &entry;  // no early exit: same time for every token
  }
  if (!found) {
    return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                        std::string(method) + ": the token is not valid");
  }
  if (found->second < needed) {
    return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                        std::string(method) + " needs role " + RoleName(needed) +
                            "; this token has role " + RoleName(found->second));
  }
  return grpc::Status::OK;
}

std::size_t TokenAuth::size() const {
  std::shared_lock<std::shared_mutex> lock(mu_);
  return tokens_.size();
}

}  // namespace ptsil::server
