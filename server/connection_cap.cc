#include "connection_cap.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>

#include <chrono>

#include <grpc/support/sync.h>
#include <grpcpp/impl/server_builder_option.h>
#include <grpcpp/support/channel_arguments.h>
#include <grpcpp/version_info.h>
#include <spdlog/spdlog.h>

// gRPC declares grpc_socket_mutator in its public headers but defines it, its vtable and
// grpc_socket_mutator_init (exported by libgrpc) only in src/core/lib/iomgr/socket_mutator.h,
// which Debian does not install. These are that header's definitions in gRPC 1.51; another
// release must be checked against its socket_mutator.h before this compiles.
static_assert(GRPC_CPP_VERSION_MAJOR == 1 && GRPC_CPP_VERSION_MINOR == 51,
              "check grpc_socket_mutator's layout (src/core/lib/iomgr/socket_mutator.h)");

typedef enum {
  GRPC_FD_CLIENT_CONNECTION_USAGE,
  GRPC_FD_SERVER_LISTENER_USAGE,
  GRPC_FD_SERVER_CONNECTION_USAGE,
} grpc_fd_usage;

typedef struct {
  int fd;
  grpc_fd_usage usage;
} grpc_mutate_socket_info;

struct grpc_socket_mutator_vtable {
  bool (*mutate_fd)(int fd, grpc_socket_mutator* mutator);
  int (*compare)(grpc_socket_mutator* a, grpc_socket_mutator* b);
  void (*destroy)(grpc_socket_mutator* mutator);
  bool (*mutate_fd_2)(const grpc_mutate_socket_info* info, grpc_socket_mutator* mutator);
};

struct grpc_socket_mutator {
  const grpc_socket_mutator_vtable* vtable;
  gpr_refcount refcount;
};

void grpc_socket_mutator_init(grpc_socket_mutator* mutator,
                              const grpc_socket_mutator_vtable* vtable);

namespace ptsil::server {
namespace {

// Full scans for closed connections at most this often while a limit is reached, so a flood of
// connection attempts costs a lookup each, not a scan each.
constexpr auto kRescanInterval = std::chrono::milliseconds(50);

// The peer's IP address without the port; IPv4-mapped IPv6 addresses as IPv4.
std::string PeerOf(int fd) {
  sockaddr_storage address{};
  socklen_t length = sizeof address;
  if (::getpeername(fd, reinterpret_cast<sockaddr*>(&address), &length) != 0) return "unknown";
  char text[INET6_ADDRSTRLEN] = {};
  if (address.ss_family == AF_INET) {
    ::inet_ntop(AF_INET, &reinterpret_cast<sockaddr_in*>(&address)->sin_addr, text, sizeof text);
  } else if (address.ss_family == AF_INET6) {
    const in6_addr& a = reinterpret_cast<sockaddr_in6*>(&address)->sin6_addr;
    if (IN6_IS_ADDR_V4MAPPED(&a)) {
      ::inet_ntop(AF_INET, a.s6_addr + 12, text, sizeof text);
    } else {
      ::inet_ntop(AF_INET6, &a, text, sizeof text);
    }
  } else {
    return "local";
  }
  return text;
}

// The socket inode behind `fd`, 0 if `fd` is not an open socket.
std::uint64_t SocketInode(int fd) {
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISSOCK(st.st_mode)) return 0;
  return static_cast<std::uint64_t>(st.st_ino);
}

// The mutator gRPC calls; it owns a reference to the cap.
struct CapMutator : grpc_socket_mutator {
  explicit CapMutator(std::shared_ptr<ConnectionCap> c) : cap(std::move(c)) {
    static const grpc_socket_mutator_vtable vtable = {
        nullptr,
        [](grpc_socket_mutator* a, grpc_socket_mutator* b) { return a == b  ? 0
                                                                    : a < b ? -1
                                                                            : 1; },
        [](grpc_socket_mutator* m) { delete static_cast<CapMutator*>(m); },
        [](const grpc_mutate_socket_info* info, grpc_socket_mutator* m) {
          if (info->usage == GRPC_FD_SERVER_CONNECTION_USAGE &&
              !static_cast<CapMutator*>(m)->cap->Admit(info->fd)) {
            ::shutdown(info->fd, SHUT_RDWR);  // gRPC reads end-of-file and closes it
          }
          return true;  // false would make gRPC stop accepting
        }};
    grpc_socket_mutator_init(this, &vtable);
  }
  std::shared_ptr<ConnectionCap> cap;
};

class CapOption : public grpc::ServerBuilderOption {
 public:
  explicit CapOption(std::shared_ptr<ConnectionCap> cap) : cap_(std::move(cap)) {}
  void UpdateArguments(grpc::ChannelArguments* args) override {
    args->SetSocketMutator(new CapMutator(cap_));  // the arguments own it
  }
  void UpdatePlugins(std::vector<std::unique_ptr<grpc::ServerBuilderPlugin>>*) override {}

 private:
  std::shared_ptr<ConnectionCap> cap_;
};

}  // namespace

int DefaultMaxConnections() {
  struct rlimit limit {};
  if (::getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur == RLIM_INFINITY) return 1 << 20;
  const rlim_t n = limit.rlim_cur;
  const rlim_t reserve = std::max<rlim_t>(n / 8, std::min<rlim_t>(kMinReservedDescriptors, n / 2));
  return static_cast<int>(std::min<rlim_t>(std::max<rlim_t>(n - reserve, 1), 1 << 30));
}

ConnectionCap::ConnectionCap(int total, int per_client) : total_(total), per_client_(per_client) {}

void ConnectionCap::DropClosed() {
  for (auto it = open_.begin(); it != open_.end();) {
    if (SocketInode(it->first) == it->second.inode) {
      ++it;
      continue;
    }
    if (--by_peer_[it->second.peer] == 0) by_peer_.erase(it->second.peer);
    it = open_.erase(it);
  }
}

bool ConnectionCap::Admit(int fd) {
  const std::string peer = PeerOf(fd);
  const std::uint64_t inode = SocketInode(fd);
  std::lock_guard<std::mutex> lock(mu_);
  // The descriptor was free, so whatever was counted under it has been closed.
  if (auto it = open_.find(fd); it != open_.end()) {
    if (--by_peer_[it->second.peer] == 0) by_peer_.erase(it->second.peer);
    open_.erase(it);
  }
  auto full = [&] {
    const auto p = by_peer_.find(peer);
    return static_cast<int>(open_.size()) >= total_ ||
           (p != by_peer_.end() && p->second >= per_client_);
  };
  const auto now = std::chrono::steady_clock::now();
  if (full() && now - last_scan_ >= kRescanInterval) {
    DropClosed();
    last_scan_ = now;
  }
  if (full()) {
    const auto p = by_peer_.find(peer);
    const bool mine = p != by_peer_.end() && p->second >= per_client_;
    ++(mine ? refused_per_client_ : refused_total_);
    auto& last_warning = mine ? last_client_warning_ : last_total_warning_;
    if (now - last_warning >= std::chrono::seconds(1)) {  // one line a second for each cap
      last_warning = now;
      spdlog::warn("connection from {} refused: {} connections open{} ({}); {} refused so far",
                   peer, mine ? p->second : static_cast<int>(open_.size()),
                   mine ? " from " + peer : "",
                   mine ? "--max-connections-per-client " + std::to_string(per_client_)
                        : "--max-connections " + std::to_string(total_),
                   refused_total_ + refused_per_client_);
    }
    return false;
  }
  open_[fd] = {inode, peer};
  ++by_peer_[peer];
  return true;
}

int ConnectionCap::open() {
  std::lock_guard<std::mutex> lock(mu_);
  DropClosed();
  return static_cast<int>(open_.size());
}

std::uint64_t ConnectionCap::refused_total() const {
  std::lock_guard<std::mutex> lock(mu_);
  return refused_total_;
}

std::uint64_t ConnectionCap::refused_per_client() const {
  std::lock_guard<std::mutex> lock(mu_);
  return refused_per_client_;
}

std::unique_ptr<grpc::ServerBuilderOption> ConnectionCap::Option(
    std::shared_ptr<ConnectionCap> cap) {
  return std::make_unique<CapOption>(std::move(cap));
}

}  // namespace ptsil::server
