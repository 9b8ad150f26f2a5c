// ptsil-server: flags → ServerOptions → Server → wait for SIGINT/SIGTERM → graceful shutdown.

#include <sys/resource.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <string>

#include <spdlog/spdlog.h>

#include "listen.h"
#include "ptsil/error.h"
#include "server.h"

namespace {

constexpr char kUsage[] = R"(usage: ptsil-server [options]

Serves silhouettes of point clouds over gRPC (service ptsil.v1.Silhouettes).

options:
  --listen HOST:PORT   address to listen on (default 127.0.0.1:50051; port 0 = any free port;
                       IPv6 as [::1]:PORT)
  --http-listen HOST:PORT  also serve the web viewer, GET /v1/datasets (JSON),
                       /v1/datasets/NAME/points (binary) and the WebSocket
                       /v1/datasets/NAME/silhouettes on this address (off by default;
                       plaintext HTTP: a non-loopback address needs --insecure)
  --data-dir DIR       where datasets are persisted (default ./ptsil-data); one server per
                       directory (it holds DIR/ptsil.lock)
  --store DIR          instead of --data-dir: a snapshot store shared by replicas (a shared
                       volume): an ingest's replica preprocesses and stores it, the others load
                       it from DIR on its first request; deletes leave DIR/NAME.deleted; a
                       replica ingesting NAME holds DIR/NAME.lock
  --no-demo            do not generate the built-in dataset 'demo'
  --threads N          worker threads for preprocessing and streams (default 0 = all cores)
  --log-level LEVEL    trace, debug, info, warn, error, critical or off (default info)
  --tls-cert FILE      serve TLS only, with this PEM certificate chain ...
  --tls-key FILE       ... and its PEM private key
  --tls-client-ca FILE require client certificates signed by this PEM CA (mutual TLS)
  --auth-tokens FILE   require "authorization: Bearer TOKEN"; FILE has one "ROLE TOKEN" per
                       line, ROLE read, write (+ ingest) or admin (+ delete); mode 600 or
                       stricter; reloaded on SIGHUP
  --reflection         offer gRPC server reflection (off by default)
  --insecure           allow a non-loopback --listen (or --metrics-listen) without TLS and
                       tokens
  --metrics-listen HOST:PORT  serve Prometheus text metrics at http://HOST:PORT/metrics (off by
                       default; loopback only unless --insecure; port 0 = any free port)

limits (RESOURCE_EXHAUSTED names the flag; a client is its token, else its IP address):
  --max-uploads N                Ingest streams in flight (default 8) ...
  --max-uploads-per-client N     ... and per client (default 2)
  --upload-idle-timeout S        cancel an upload that sends nothing for S s (default 30) ...
  --upload-min-rate BYTES        ... or averages fewer bytes/s once older than S (default 1048576)
  --max-streams N                open view streams (default 4096) ...
  --max-streams-per-client N     ... and per client (default 2048)
  --max-streams-per-connection N concurrent calls per HTTP/2 connection (default 256)
  --max-queued-calls N           GetSilhouette calls waiting or running (default 256) ...
  --max-queued-calls-per-client N  ... and per client (default 32)
  --idle-timeout S               close connections without calls after S s (default 300)
  --max-connections N            open gRPC and web connections (default 7/8 of the open-file
                                 limit, raised to its maximum at start, and at least 128 below
                                 it) ...
  --max-connections-per-client N ... and per client IP address (default half of
                                 --max-connections); a connection past either is closed at once
  --silhouette-page N            ids per GetSilhouette answer, [1, 400000] (default 400000,
                                 with arcs below a default client's 4 MiB); larger answers page
  --memory-budget BYTES          resident datasets plus bytes of uploads in flight (default 3/4
                                 of physical memory; 0 = no budget): a chunk past it fails its
                                 upload
  --help               print this help and exit
)";

[[noreturn]] void UsageError(const std::string& message) {
  std::cerr << "ptsil-server: " << message << "\n(see ptsil-server --help)\n";
  std::exit(2);
}

// `text` as a number in [lo, hi], else a usage error naming `flag`.
double Number(const std::string& flag, const std::string& text, double lo, double hi) {
  char* end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !(v >= lo && v <= hi)) {
    UsageError(flag + " must be a number in [" + std::to_string(lo) + ", " + std::to_string(hi) +
               "], got '" + text + "'");
  }
  return v;
}

// `text` if it is a valid HOST:PORT, else a usage error naming `flag` and the problem.
std::string Address(const std::string& flag, const std::string& text) {
  try {
    ptsil::server::ParseListenAddress(text);
  } catch (const ptsil::Error& e) {
    UsageError(flag + ": " + e.what());
  }
  return text;
}

// Connections and files share the descriptor limit; the soft default (often 1024) would let a
// thousand idle sockets lock every new client out.
void RaiseOpenFileLimit() {
  struct rlimit limit {};
  if (::getrlimit(RLIMIT_NOFILE, &limit) != 0 || limit.rlim_cur >= limit.rlim_max) return;
  const rlim_t before = limit.rlim_cur;
  limit.rlim_cur = limit.rlim_max;
  if (::setrlimit(RLIMIT_NOFILE, &limit) == 0) {
    spdlog::info("open-file limit raised from {} to {}", before, limit.rlim_cur);
  }
}

}  // namespace

int main(int argc, char** argv) {
  ptsil::server::ServerOptions options;
  std::string log_level = "info";
  bool data_dir_given = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) UsageError("option " + arg + " needs a value");
      return argv[++i];
    };
    if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    } else if (arg == "--listen") {
      options.listen = Address(arg, value());
    } else if (arg == "--http-listen") {
      options.http_listen = Address(arg, value());
    } else if (arg == "--data-dir") {
      options.data_dir = value();
      data_dir_given = true;
    } else if (arg == "--store") {
      options.store = value();
      if (options.store.empty()) UsageError("--store needs a directory");
    } else if (arg == "--no-demo") {
      options.demo = false;
    } else if (arg == "--threads") {
      const std::string v = value();
      char* end = nullptr;
      const long n = std::strtol(v.c_str(), &end, 10);
      if (v.empty() || *end != '\0' || n < 0 || n > 1024) {
        UsageError("--threads must be an integer in [0, 1024], got '" + v + "'");
      }
      options.threads = static_cast<int>(n);
    } else if (arg == "--log-level") {
      log_level = value();
    } else if (arg == "--tls-cert") {
      options.tls_cert = value();
    } else if (arg == "--tls-key") {
      options.tls_key = value();
    } else if (arg == "--tls-client-ca") {
      options.tls_client_ca = value();
    } else if (arg == "--auth-tokens") {
      options.auth_tokens = value();
    } else if (arg == "--reflection") {
      options.reflection = true;
    } else if (arg == "--insecure") {
      options.insecure = true;
    } else if (arg == "--metrics-listen") {
      options.metrics_listen = Address(arg, value());
    } else if (arg == "--max-uploads") {
      options.limits.max_uploads = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--max-uploads-per-client") {
      options.limits.max_uploads_per_client = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--upload-idle-timeout") {
      options.limits.upload_idle_timeout_s = Number(arg, value(), 0.1, 86400);
    } else if (arg == "--upload-min-rate") {
      options.limits.upload_min_rate = Number(arg, value(), 0, 1e12);
    } else if (arg == "--max-streams") {
      options.limits.max_streams = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--max-streams-per-client") {
      options.limits.max_streams_per_client = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--max-streams-per-connection") {
      options.limits.max_streams_per_connection = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--max-queued-calls") {
      options.limits.max_queued_calls = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--max-queued-calls-per-client") {
      options.limits.max_queued_calls_per_client = static_cast<int>(Number(arg, value(), 1, 1e6));
    } else if (arg == "--silhouette-page") {
      options.limits.silhouette_page_ids = static_cast<std::uint32_t>(Number(arg, value(), 1, 4e5));
    } else if (arg == "--memory-budget") {
      options.limits.memory_budget = static_cast<std::uint64_t>(Number(arg, value(), 0, 1e18));
    } else if (arg == "--max-connections") {
      options.limits.max_connections = static_cast<int>(Number(arg, value(), 1, 1 << 30));
    } else if (arg == "--max-connections-per-client") {
      options.limits.max_connections_per_client =
          static_cast<int>(Number(arg, value(), 1, 1 << 30));
    } else if (arg == "--idle-timeout") {
      options.limits.idle_timeout_s = Number(arg, value(), 0.1, 86400 * 24);
    } else {
      UsageError("unknown option '" + arg + "'");
    }
  }
  if (!options.store.empty() && data_dir_given) {
    UsageError(
        "--store and --data-dir exclude each other: with --store every snapshot lives "
        "in the store");
  }
  if (options.tls_cert.empty() != options.tls_key.empty()) {
    UsageError("--tls-cert and --tls-key go together");
  }
  if (!options.tls_client_ca.empty() && options.tls_cert.empty()) {
    UsageError("--tls-client-ca needs --tls-cert and --tls-key");
  }
  const auto level = spdlog::level::from_str(log_level);
  if (level == spdlog::level::off && log_level != "off") {
    UsageError("unknown --log-level '" + log_level + "'");
  }
  spdlog::set_level(level);
  spdlog::set_pattern("[%Y-%m-%d %H:%M:%S.%e] [%^%l%$] %v");
  RaiseOpenFileLimit();

  // Block the signals in every thread (threads inherit the mask), then wait for them here.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &signals, nullptr);

  try {
    ptsil::server::Server server(options);
    server.Start();
    int signal = 0;
    while (sigwait(&signals, &signal) == 0 && signal == SIGHUP) server.ReloadTokens();
    spdlog::info("received {}", signal == SIGINT ? "SIGINT" : "SIGTERM");
    server.Shutdown();
  } catch (const std::exception& e) {
    spdlog::critical("{}", e.what());
    return 1;
  }
  spdlog::info("stopped");
  return 0;
}
