#include "web_endpoint.h"

#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <map>
#include <mutex>
#include <optional>
#include <set>
#include <thread>
#include <vector>

#include <google/protobuf/util/json_util.h>
#include <spdlog/spdlog.h>
#include <boost/asio/bind_executor.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/post.hpp>
#include <boost/asio/strand.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "connection_cap.h"
#include "listen.h"
#include "ptsil/error.h"
#include "ptsil/status_code_name.h"
#include "service.h"
#include "status.h"
#include "view_session.h"
#include "web_assets.h"

namespace ptsil::server {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

constexpr char kSubprotocol[] = "ptsil.v1";         // offered by the client, echoed by the server
constexpr char kBearerProtocol[] = "bearer.";       // + base64url(token), a second subprotocol
constexpr char kTokenCookie[] = "ptsil_token";      // or the token in this cookie
constexpr std::size_t kMaxRequestBytes = 16 << 10;  // an HTTP request's header and body

// A JSON string literal of `s` (quotes, backslashes and control characters escaped).
std::string JsonString(const std::string& s) {
  std::string out = "\"";
  for (const char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", c);
      out += buf;
    } else {
      out += c;
    }
  }
  return out + "\"";
}

std::string ErrorJson(const grpc::Status& status) {
  return "{\"code\": " + JsonString(StatusCodeName(status.error_code())) +
         ", \"message\": " + JsonString(status.error_message()) + "}\n";
}

// A close reason fits in a control frame (125 bytes with the 2-byte code); cut at a character.
std::string CloseReason(const std::string& message) {
  if (message.size() <= 123) return message;
  std::size_t n = 120;
  while (n > 0 && (static_cast<unsigned char>(message[n]) & 0xC0) == 0x80) --n;
  return message.substr(0, n) + "...";
}

std::string Gzip(const std::string& data) {
  z_stream z{};
  if (deflateInit2(&z, Z_BEST_SPEED, Z_DEFLATED, 15 + 16, 8, Z_DEFAULT_STRATEGY) != Z_OK) {
    throw Error(ErrorCode::kInternal, "deflateInit2 failed");
  }
  std::string out(deflateBound(&z, data.size()) + 32, '\0');
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(data.data()));
  z.avail_in = static_cast<uInt>(data.size());
  z.next_out = reinterpret_cast<Bytef*>(out.data());
  z.avail_out = static_cast<uInt>(out.size());
  const int rc = deflate(&z, Z_FINISH);
  out.resize(z.total_out);
  deflateEnd(&z);
  if (rc != Z_STREAM_END) throw Error(ErrorCode::kInternal, "deflate failed");
  return out;
}

std::optional<std::string> Base64UrlDecode(std::string_view in) {
  auto value = [](char c) -> int {
    if (c >= 'A' && c <= 'Z') return c - 'A';
    if (c >= 'a' && c <= 'z') return c - 'a' + 26;
    if (c >= '0' && c <= '9') return c - '0' + 52;
    if (c == '-' || c == '+') return 62;
    if (c == '_' || c == '/') return 63;
    return -1;
  };
  while (!in.empty() && in.back() == '=') in.remove_suffix(1);
  std::string out;
  unsigned bits = 0;
  int count = 0;
  for (const char c : in) {
    const int v = value(c);
    if (v < 0) return std::nullopt;
    bits = (bits << 6) | static_cast<unsigned>(v);
    count += 6;
    if (count >= 8) {
      count -= 8;
      out += static_cast<char>((bits >> count) & 0xFF);
    }
  }
  return out;
}

std::string_view View(beast::string_view v) { return {v.data(), v.size()}; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// The items of a comma- or semicolon-separated header value.
std::vector<std::string_view> Split(std::string_view s, char separator) {
  std::vector<std::string_view> out;
  while (!s.empty()) {
    const std::size_t at = s.find(separator);
    out.push_back(Trim(s.substr(0, at)));
    if (at == std::string_view::npos) break;
    s.remove_prefix(at + 1);
  }
  return out;
}

using Request = http::request<http::string_body>;

// The request's token, where a browser can put one: the Authorization header (fetch), the
// bearer.<base64url> subprotocol (WebSocket), or the ptsil_token cookie. `from_cookie` tells
// which, for the Origin check.
std::optional<std::string> TokenOf(const Request& req, bool* from_cookie) {
  *from_cookie = false;
  if (auto it = req.find(http::field::authorization); it != req.end()) {
    const std::string_view v = View(it->value());
    if (v.size() > 7 && beast::iequals(beast::string_view(v.data(), 7), "bearer ")) {
      return std::string(v.substr(7));
    }
    return std::string();  // present but not a bearer token: invalid
  }
  if (auto it = req.find(http::field::sec_websocket_protocol); it != req.end()) {
    for (const std::string_view p : Split(View(it->value()), ',')) {
      if (p.substr(0, sizeof kBearerProtocol - 1) == kBearerProtocol) {
        const auto token = Base64UrlDecode(p.substr(sizeof kBearerProtocol - 1));
        return token ? *token : std::string();
      }
    }
  }
  if (auto it = req.find(http::field::cookie); it != req.end()) {
    for (const std::string_view c : Split(View(it->value()), ';')) {
      const std::size_t eq = c.find('=');
      if (eq != std::string_view::npos && c.substr(0, eq) == kTokenCookie) {
        *from_cookie = true;
        return std::string(c.substr(eq + 1));
      }
    }
  }
  return std::nullopt;
}

// The per-client key, as ClientOf gives the gRPC calls: the token, else the peer's address.
std::string ClientKey(const std::optional<std::string>& token, const tcp::endpoint& peer) {
  if (token) return "token Bearer " + *token;
  return (peer.address().is_v4() ? "ipv4:" : "ipv6:[") + peer.address().to_string() +
         (peer.address().is_v4() ? "" : "]");
}

}  // namespace

int HttpStatusOf(grpc::StatusCode code) {
  switch (code) {
    case grpc::StatusCode::OK:
      return 200;
    case grpc::StatusCode::INVALID_ARGUMENT:
      return 400;
    case grpc::StatusCode::UNAUTHENTICATED:
      return 401;
    case grpc::StatusCode::PERMISSION_DENIED:
      return 403;
    case grpc::StatusCode::NOT_FOUND:
      return 404;
    case grpc::StatusCode::ALREADY_EXISTS:
    case grpc::StatusCode::FAILED_PRECONDITION:
      return 409;
    case grpc::StatusCode::RESOURCE_EXHAUSTED:
      return 429;
    case grpc::StatusCode::CANCELLED:
      return 499;
    case grpc::StatusCode::UNAVAILABLE:
      return 503;
    case grpc::StatusCode::DEADLINE_EXCEEDED:
      return 504;
    default:
      return 500;
  }
}

std::string PointsPayload(const SilhouetteEngine& engine) {
  const Points& points = engine.points();
  const Umbrellas& u = engine.umbrellas();
  const auto& feature = engine.feature_weights();
  const std::uint32_t n = static_cast<std::uint32_t>(points.size());
  std::string out(16 + 29 * static_cast<std::size_t>(n), '\0');
  char* base = out.data();
  std::memcpy(base, "PTSP", 4);
  const std::uint32_t header[3] = {1, n, 0};
  std::memcpy(base + 4, header, sizeof header);
  float* xyz = reinterpret_cast<float*>(base + 16);
  float* normal = xyz + 3 * static_cast<std::size_t>(n);
  float* weight = normal + 3 * static_cast<std::size_t>(n);
  auto* flags = reinterpret_cast<std::uint8_t*>(weight + n);
  for (std::uint32_t p = 0; p < n; ++p) {
    for (int a = 0; a < 3; ++a) {
      xyz[3 * p + a] = static_cast<float>(points[p][a]);
      normal[3 * p + a] = static_cast<float>(u.normals[p][a]);
    }
    weight[p] = p < feature.size() ? feature[p] : 0.0f;
    flags[p] = static_cast<std::uint8_t>(u.flags[p]);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------

struct WebEndpoint::Impl {
  WebOptions options;
  const Registry* registry;
  WorkerPool* compute;
  const TokenAuth* auth;
  Slots* streams;
  // Destroyed first (~Impl), so handlers it still holds end their sessions while the rest lives.
  std::unique_ptr<net::io_context> io = std::make_unique<net::io_context>();
  net::io_context& ioc = *io;
  std::optional<tcp::acceptor> acceptor;
  std::vector<std::thread> threads;
  int port = 0;
  std::atomic<bool> stopping{false};
  bool running = false;

  // Open WebSockets, to end them at shutdown.
  std::mutex mu;
  std::condition_variable cv;
  std::map<void*, std::function<void()>> sessions;  // key → "end now" (4503)

  // The points of the engines served last (compressed on demand), built once each.
  struct Points {
    std::weak_ptr<const SilhouetteEngine> engine;
    std::shared_ptr<const std::string> raw, gzip;
  };
  std::mutex points_mu;
  std::vector<Points> points_cache;

  std::shared_ptr<const std::string> PointsFor(const std::shared_ptr<const SilhouetteEngine>& e,
                                               bool gzip) {
    std::lock_guard<std::mutex> lock(points_mu);
    points_cache.erase(std::remove_if(points_cache.begin(), points_cache.end(),
                                      [](const Points& p) { return p.engine.expired(); }),
                       points_cache.end());
    auto it = std::find_if(points_cache.begin(), points_cache.end(),
                           [&](const Points& p) { return p.engine.lock() == e; });
    if (it == points_cache.end()) {
      points_cache.push_back({e, std::make_shared<const std::string>(PointsPayload(*e)), nullptr});
      it = points_cache.end() - 1;
    }
    if (!gzip) return it->raw;
    if (!it->gzip) it->gzip = std::make_shared<const std::string>(Gzip(*it->raw));
    return it->gzip;
  }

  // OK without --auth-tokens, else the verdict for reading `method`.
  grpc::Status Authorize(const Request& req, const char* method,
                         std::optional<std::string>* token) {
    bool from_cookie = false;
    *token = TokenOf(req, &from_cookie);
    if (!auth) return grpc::Status::OK;
    if (!*token) {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          std::string(method) +
                              ": no token (send 'Authorization: Bearer TOKEN', the WebSocket "
                              "subprotocol bearer.BASE64URL(TOKEN), or the cookie ptsil_token)");
    }
    if (from_cookie) {  // a cookie comes along from any site: only from pages of this origin
      const auto origin = req.find(http::field::origin);
      const auto host = req.find(http::field::host);
      if (origin != req.end() &&
          (host == req.end() || (origin->value() != "http://" + std::string(host->value())))) {
        return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                            std::string(method) + ": the ptsil_token cookie is accepted from " +
                                "pages of this server only (Origin differs from Host)");
      }
    }
    const std::string value = "Bearer " + **token;
    return auth->CheckAuthorization(&value, Role::kRead, method);
  }

  void Accept();

  ~Impl() {
    acceptor.reset();
    io.reset();
  }
};

namespace {

using Impl = WebEndpoint::Impl;

// One WebSocket: the transport of a ViewSession. Every Beast call runs on the connection's
// strand; the session's Write and Finish (worker threads) post onto it.
class WebSocketSession : public ViewSink, public std::enable_shared_from_this<WebSocketSession> {
 public:
  WebSocketSession(Impl* endpoint, tcp::socket socket)
      : endpoint_(endpoint), ws_(std::move(socket)), observer_(endpoint->options.observer.get()) {
    if (observer_) observer_->StreamOpened();
  }

  ~WebSocketSession() override {
    if (observer_) observer_->StreamClosed();
    if (dataset_) dataset_->RemoveListener(listener_);
    ReleaseSlot();
    std::lock_guard<std::mutex> lock(endpoint_->mu);
    endpoint_->sessions.erase(this);
    endpoint_->cv.notify_all();
  }

  // Checks the request (token, stream slot, dataset), answers the upgrade, then serves views or
  // closes with the first problem found.
  void Run(Request req, const std::string& dataset) {
    session_ = ViewSession::Create(endpoint_->registry, endpoint_->compute,
                                   endpoint_->options.max_send_bytes, this);
    self_ = shared_from_this();  // until the session has finished: it calls this sink until then
    std::optional<std::string> token;
    grpc::Status status = endpoint_->Authorize(req, "StreamSilhouettes", &token);
    if (status.ok()) {
      beast::error_code ec;
      client_ = ClientKey(token, ws_.next_layer().socket().remote_endpoint(ec));
      status = endpoint_->streams->Acquire(client_);
      slot_ = status.ok();
    }
    if (status.ok()) status = session_->Open(dataset);
    if (status.ok()) {
      status = Guard([&] { dataset_ = endpoint_->registry->Get(dataset); });
    }
    if (status.ok()) {
      std::weak_ptr<WebSocketSession> weak = shared_from_this();
      const std::string name = dataset;
      listener_ = dataset_->AddListener([weak, name] {
        auto self = weak.lock();
        if (self && self->dataset_->status().deleted) {
          self->session_->Cancel(
              grpc::Status(grpc::StatusCode::NOT_FOUND, "dataset '" + name + "' was deleted"));
        }
      });
      if (endpoint_->stopping) {
        status = grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down");
      }
    }
    {
      std::lock_guard<std::mutex> lock(endpoint_->mu);
      std::weak_ptr<WebSocketSession> weak = shared_from_this();
      endpoint_->sessions[this] = [weak] {
        if (auto self = weak.lock()) {
          self->session_->Cancel(
              grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
        }
      };
    }
    bool offered = false;
    if (auto it = req.find(http::field::sec_websocket_protocol); it != req.end()) {
      for (const std::string_view p : Split(View(it->value()), ',')) offered |= p == kSubprotocol;
    }
    ws_.set_option(websocket::stream_base::decorator([offered](websocket::response_type& res) {
      res.set(http::field::server, "ptsil-server");
      if (offered) res.set(http::field::sec_websocket_protocol, kSubprotocol);
    }));
    websocket::stream_base::timeout timeout =
        websocket::stream_base::timeout::suggested(beast::role_type::server);
    timeout.idle_timeout =
        std::chrono::milliseconds(static_cast<long>(endpoint_->options.idle_timeout_s * 1000));
    timeout.keep_alive_pings = true;
    ws_.set_option(timeout);
    ws_.read_message_max(endpoint_->options.max_frame_bytes);
    ws_.binary(true);
    // Beast answers a viewer's close frame inside the read, after this callback: the slot is free
    // before the viewer sees the close, so it may reconnect at once.
    ws_.control_callback([this](websocket::frame_type kind, beast::string_view) {
      if (kind == websocket::frame_type::close) ReleaseSlot();
    });
    ws_.async_accept(req, [self = shared_from_this(), status](beast::error_code ec) {
      if (self->observer_) self->observer_->HttpRequest("silhouettes", ec ? 400 : 101);
      if (ec) {
        self->closed_ = true;
        self->session_->Cancel(grpc::Status(grpc::StatusCode::CANCELLED, "handshake failed"));
        return;
      }
      if (!status.ok()) {
        self->session_->Cancel(status);
        return;
      }
      self->Read();
    });
  }

  void Write(const v1::SilhouetteDelta& delta) override {
    std::string bytes = delta.SerializeAsString();  // on the worker, off the I/O threads
    net::post(ws_.get_executor(), [self = shared_from_this(), bytes = std::move(bytes),
                                   server_ms = delta.server_ms(),
                                   coalesced = delta.coalesced()]() mutable {
      self->out_ = std::move(bytes);
      if (self->closed_) {
        self->session_->WriteDone(false);
        return;
      }
      self->ws_.async_write(net::buffer(self->out_),
                            [self, server_ms, coalesced](beast::error_code ec, std::size_t) {
                              if (ec) self->closed_ = true;
                              if (!ec && self->observer_)
                                self->observer_->DeltaSent(server_ms, coalesced);
                              self->session_->WriteDone(!ec);
                            });
    });
  }

  void Finish(const grpc::Status& status) override {
    if (observer_) observer_->StreamFinished(status.error_code());
    net::post(ws_.get_executor(), [self = shared_from_this(), status] {
      self->self_.reset();
      self->ReleaseSlot();        // before the close goes out, as for gRPC streams
      if (self->closed_) return;  // the viewer closed or vanished: nothing to tell it
      websocket::close_reason reason;
      if (self->close_override_) {
        reason = *self->close_override_;
      } else if (status.ok()) {
        reason = websocket::close_reason(websocket::close_code::normal);
      } else {
        reason = websocket::close_reason(
            static_cast<websocket::close_code>(4000 + HttpStatusOf(status.error_code())),
            CloseReason(status.error_message()));
      }
      self->closed_ = true;
      if (self->observer_) self->observer_->WebSocketClosed(reason.code, true);
      self->ws_.async_close(reason, [self](beast::error_code) {});
    });
  }

 private:
  // Frees the stream slot once: on the strand (a close frame, Finish) or in the destructor.
  void ReleaseSlot() {
    if (!slot_) return;
    slot_ = false;
    endpoint_->streams->Release(client_);
  }

  void Read() {
    ws_.async_read(
        in_, [self = shared_from_this()](beast::error_code ec, std::size_t) { self->OnRead(ec); });
  }

  void OnRead(beast::error_code ec) {
    if (ec) {
      // The viewer closed (or sent a frame above the limit, which Beast answered with 1009),
      // vanished or timed out: no one is left to answer.
      closed_ = true;
      if (observer_) {
        if (ec == websocket::error::closed) {
          observer_->WebSocketClosed(ws_.reason().code, false);
        } else if (ec == websocket::error::message_too_big) {
          observer_->WebSocketClosed(kCloseTooBig, true);  // Beast has sent it
        } else {
          observer_->WebSocketClosed(1006, false);  // no close frame: gone or timed out
        }
      }
      session_->Cancel(grpc::Status(grpc::StatusCode::CANCELLED, ec == websocket::error::closed
                                                                     ? "viewer closed"
                                                                     : ec.message()));
      return;
    }
    ++frames_;
    if (observer_) observer_->FrameReceived();
    const std::string where = "frame " + std::to_string(frames_);
    if (!ws_.got_binary()) {
      Reject(kCloseUnsupported,
             where + " is text: send binary frames, each a serialized ptsil.v1.ViewRequest");
      return;
    }
    const auto data = in_.cdata();
    const bool parsed = request_.ParseFromArray(data.data(), static_cast<int>(data.size()));
    in_.consume(in_.size());
    if (!parsed) {
      Reject(kCloseBadPayload, where + " is not a serialized ptsil.v1.ViewRequest");
      return;
    }
    if (session_->Receive(request_)) Read();
  }

  // A frame the session cannot read: close with `code` once nothing is in flight.
  void Reject(int code, const std::string& why) {
    close_override_ =
        websocket::close_reason(static_cast<websocket::close_code>(code), CloseReason(why));
    session_->Cancel(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, why));
  }

  Impl* endpoint_;
  websocket::stream<beast::tcp_stream> ws_;
  WebObserver* observer_;  // the endpoint's options hold it
  std::shared_ptr<ViewSession> session_;
  beast::flat_buffer in_;
  std::string out_;
  v1::ViewRequest request_;
  std::uint64_t frames_ = 0;
  std::optional<websocket::close_reason> close_override_;
  bool closed_ = false;  // no more frames can be sent
  std::shared_ptr<WebSocketSession> self_;
  std::string client_;
  bool slot_ = false;  // holds a stream slot; read and written on the connection's strand
  std::shared_ptr<Dataset> dataset_;
  int listener_ = -1;
};

// One HTTP connection: requests in turn (keep-alive) until one upgrades to a WebSocket.
class HttpSession : public std::enable_shared_from_this<HttpSession> {
 public:
  HttpSession(Impl* endpoint, tcp::socket socket)
      : endpoint_(endpoint), stream_(std::move(socket)) {}

  void Read() {
    path_class_ = "other";
    parser_.emplace();
    parser_->header_limit(kMaxRequestBytes);
    parser_->body_limit(kMaxRequestBytes);
    stream_.expires_after(std::chrono::milliseconds(
        static_cast<long>(std::min(endpoint_->options.idle_timeout_s, 30.0) * 1000)));
    http::async_read(
        stream_, buffer_, *parser_,
        [self = shared_from_this()](beast::error_code ec, std::size_t) { self->OnRead(ec); });
  }

 private:
  void OnRead(beast::error_code ec) {
    if (ec == http::error::end_of_stream || ec == beast::error::timeout) {
      beast::error_code ignored;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
      return;
    }
    if (ec) {
      if (ec == http::error::header_limit || ec == http::error::body_limit) {
        Request dummy;
        Send(ErrorResponse(dummy, http::status::payload_too_large,
                           grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                                        "the request is above " + std::to_string(kMaxRequestBytes) +
                                            " bytes")),
             false);
      }
      return;
    }
    Request req = parser_->release();
    Route(std::move(req));
  }

  http::response<http::string_body> ErrorResponse(const Request& req, http::status code,
                                                  const grpc::Status& status) {
    http::response<http::string_body> res(code, req.version() ? req.version() : 11);
    res.set(http::field::content_type, "application/json");
    res.body() = ErrorJson(status);
    return res;
  }

  http::response<http::string_body> StatusResponse(const Request& req, const grpc::Status& status) {
    return ErrorResponse(req, static_cast<http::status>(HttpStatusOf(status.error_code())), status);
  }

  void Route(Request req) {
    const std::string target(req.target());
    const std::string path = target.substr(0, target.find('?'));
    constexpr std::string_view kDatasets = "/v1/datasets";
    const bool api = path.rfind(kDatasets, 0) == 0;
    std::string name, leaf;
    if (api && path.size() > kDatasets.size() + 1 && path[kDatasets.size()] == '/') {
      const std::string rest = path.substr(kDatasets.size() + 1);
      const std::size_t slash = rest.find('/');
      name = rest.substr(0, slash);
      if (slash != std::string::npos) leaf = rest.substr(slash + 1);
    }
    if (api && leaf == "silhouettes" && !name.empty()) {
      path_class_ = "silhouettes";
      if (!websocket::is_upgrade(req)) {
        auto res = ErrorResponse(req, http::status::upgrade_required,
                                 grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                              path + " is a WebSocket: send an Upgrade request"));
        res.set(http::field::upgrade, "websocket");
        Send(std::move(res), req.keep_alive());
        return;
      }
      stream_.expires_never();
      path_class_ = nullptr;  // the WebSocket counts its own answer (101)
      auto ws = std::make_shared<WebSocketSession>(endpoint_, stream_.release_socket());
      ws->Run(std::move(req), name);
      return;
    }
    const bool list = path == kDatasets || path == std::string(kDatasets) + "/";
    const bool points = api && leaf == "points" && !name.empty();
    if (list) {
      path_class_ = "datasets";
    } else if (points) {
      path_class_ = "points";
    } else if (!api && FindWebAsset(path)) {
      path_class_ = "viewer";
    }
    if (req.method() != http::verb::get && req.method() != http::verb::head) {
      auto res = ErrorResponse(
          req, http::status::method_not_allowed,
          grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                       std::string(req.method_string()) + " " + path + ": only GET is served"));
      res.set(http::field::allow, "GET, HEAD");
      Send(std::move(res), req.keep_alive());
      return;
    }
    if (!api) {
      const WebAsset* asset = FindWebAsset(path);
      if (!asset) {
        Send(ErrorResponse(req, http::status::not_found,
                           grpc::Status(grpc::StatusCode::NOT_FOUND,
                                        path == "/" ? "the viewer was not built into this server "
                                                      "(configured with -DPTSIL_BUILD_WEB=OFF)"
                                                    : "no such page: " + path)),
             req.keep_alive());
        return;
      }
      http::response<http::string_body> res(http::status::ok, req.version());
      res.set(http::field::content_type, asset->content_type);
      res.set(http::field::cache_control, "no-cache");
      res.body().assign(reinterpret_cast<const char*>(asset->data), asset->size);
      Send(std::move(res), req.keep_alive(), req.method() == http::verb::head);
      return;
    }
    std::optional<std::string> token;
    if (list) {
      grpc::Status status = endpoint_->Authorize(req, "ListDatasets", &token);
      std::string json;
      if (status.ok()) {
        status = Guard([&] {
          v1::ListDatasetsResponse list;
          for (const auto& d : endpoint_->registry->List())
            *list.add_datasets() = DatasetToProto(*d);
          google::protobuf::util::JsonPrintOptions o;
          o.always_print_primitive_fields = true;
          o.add_whitespace = false;
          if (!google::protobuf::util::MessageToJsonString(list, &json, o).ok()) {
            throw Error(ErrorCode::kInternal, "ListDatasetsResponse to JSON failed");
          }
        });
      }
      if (!status.ok()) {
        Send(StatusResponse(req, status), req.keep_alive());
        return;
      }
      http::response<http::string_body> res(http::status::ok, req.version());
      res.set(http::field::content_type, "application/json");
      res.set(http::field::cache_control, "no-store");
      res.body() = std::move(json);
      Send(std::move(res), req.keep_alive(), req.method() == http::verb::head);
      return;
    }
    if (points) {
      grpc::Status status = endpoint_->Authorize(req, "Export", &token);
      bool gzip = false;
      if (auto it = req.find(http::field::accept_encoding); it != req.end()) {
        for (const std::string_view e : Split(View(it->value()), ',')) {
          gzip |= e.substr(0, e.find(';')) == "gzip";
        }
      }
      std::shared_ptr<const std::string> body;
      if (status.ok()) {
        status = Guard(
            [&] { body = endpoint_->PointsFor(ReadyEngine(*endpoint_->registry, name), gzip); });
      }
      if (!status.ok()) {
        Send(StatusResponse(req, status), req.keep_alive());
        return;
      }
      http::response<http::string_body> res(http::status::ok, req.version());
      res.set(http::field::content_type, "application/octet-stream");
      res.set(http::field::vary, "Accept-Encoding");
      if (gzip) res.set(http::field::content_encoding, "gzip");
      res.body() = *body;
      Send(std::move(res), req.keep_alive(), req.method() == http::verb::head);
      return;
    }
    Send(ErrorResponse(req, http::status::not_found,
                       grpc::Status(grpc::StatusCode::NOT_FOUND,
                                    "no such resource: " + path +
                                        " (GET /v1/datasets, /v1/datasets/NAME/points, "
                                        "WebSocket /v1/datasets/NAME/silhouettes)")),
         req.keep_alive());
  }

  void Send(http::response<http::string_body> res, bool keep_alive, bool head = false) {
    if (auto* observer = endpoint_->options.observer.get(); observer && path_class_) {
      observer->HttpRequest(path_class_, static_cast<int>(res.result_int()));
    }
    res.set(http::field::server, "ptsil-server");
    res.keep_alive(keep_alive);
    res.prepare_payload();  // Content-Length
    if (head) res.body().clear();
    auto sp = std::make_shared<http::response<http::string_body>>(std::move(res));
    if (head) {
      auto ser = std::make_shared<http::response_serializer<http::string_body>>(*sp);
      http::async_write_header(
          stream_, *ser, [self = shared_from_this(), sp, ser](beast::error_code ec, std::size_t) {
            self->AfterWrite(ec, sp->keep_alive());
          });
      return;
    }
    http::async_write(stream_, *sp,
                      [self = shared_from_this(), sp](beast::error_code ec, std::size_t) {
                        self->AfterWrite(ec, sp->keep_alive());
                      });
  }

  void AfterWrite(beast::error_code ec, bool keep_alive) {
    if (ec) return;
    if (!keep_alive || endpoint_->stopping) {
      beast::error_code ignored;
      stream_.socket().shutdown(tcp::socket::shutdown_send, ignored);
      return;
    }
    Read();
  }

  Impl* endpoint_;
  beast::tcp_stream stream_;
  beast::flat_buffer buffer_;
  std::optional<http::request_parser<http::string_body>> parser_;
  const char* path_class_ = "other";  // of the request being answered, for the observer
};

}  // namespace

void WebEndpoint::Impl::Accept() {
  acceptor->async_accept(net::make_strand(ioc), [this](beast::error_code ec, tcp::socket socket) {
    if (stopping) return;
    if (!ec && options.cap && !options.cap->Admit(socket.native_handle())) {
      beast::error_code ignored;  // past a connection cap: closed before anything is read
      socket.close(ignored);
    } else if (!ec) {
      beast::error_code ignored;  // small frames go out at once, as gRPC's do (no Nagle delay)
      socket.set_option(tcp::no_delay(true), ignored);
      std::make_shared<HttpSession>(this, std::move(socket))->Read();
    } else if (ec == net::error::no_descriptors) {  // out of files: let some close first
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    Accept();
  });
}

WebEndpoint::WebEndpoint(WebOptions options, const Registry* registry, WorkerPool* compute,
                         const TokenAuth* auth, Slots* streams)
    : impl_(new Impl) {
  impl_->options = std::move(options);
  impl_->registry = registry;
  impl_->compute = compute;
  impl_->auth = auth;
  impl_->streams = streams;
}

WebEndpoint::~WebEndpoint() { Shutdown(); }

int WebEndpoint::port() const { return impl_->port; }

void WebEndpoint::Start() {
  const ListenAddress address = ParseListenAddress(impl_->options.listen);
  if (!address.loopback && !impl_->options.insecure) {
    throw Error(ErrorCode::kFailedPrecondition,
                "refusing --http-listen " + impl_->options.listen +
                    ": the web endpoint speaks plaintext HTTP; serve it on a loopback address "
                    "behind a TLS proxy, or give --insecure if the network is trusted");
  }
  beast::error_code ec;
  std::string host = address.host == "localhost" ? "127.0.0.1" : address.host;
  const auto ip = net::ip::make_address(host, ec);
  std::vector<tcp::endpoint> endpoints;
  if (!ec) {
    endpoints.emplace_back(ip, static_cast<unsigned short>(address.port));
  } else {
    tcp::resolver resolver(impl_->ioc);
    for (const auto& r : resolver.resolve(host, std::to_string(address.port), ec)) {
      endpoints.push_back(r.endpoint());
    }
  }
  if (endpoints.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                "--http-listen " + impl_->options.listen + ": cannot resolve '" + host + "'");
  }
  tcp::acceptor acceptor(impl_->ioc);
  const tcp::endpoint endpoint = endpoints.front();
  acceptor.open(endpoint.protocol(), ec);
  if (!ec) acceptor.bind(endpoint, ec);
  if (!ec) acceptor.listen(net::socket_base::max_listen_connections, ec);
  if (ec) {
    throw Error(ErrorCode::kFailedPrecondition,
                "cannot listen on " + impl_->options.listen + " (--http-listen): " + ec.message());
  }
  impl_->port = acceptor.local_endpoint().port();
  impl_->acceptor.emplace(std::move(acceptor));
  impl_->Accept();
  for (int i = 0; i < std::max(1, impl_->options.threads); ++i) {
    impl_->threads.emplace_back([this] { impl_->ioc.run(); });
  }
  impl_->running = true;
  spdlog::info(
      "web viewer on http://{}:{}/ (--http-listen)",
      address.host.find(':') != std::string::npos ? "[" + address.host + "]" : address.host,
      impl_->port);
}

void WebEndpoint::Shutdown(double grace_seconds) {
  if (!impl_->running) return;
  impl_->running = false;
  impl_->stopping = true;
  net::post(impl_->ioc, [this] {
    beast::error_code ignored;
    impl_->acceptor->close(ignored);
  });
  std::vector<std::function<void()>> end;
  {
    std::lock_guard<std::mutex> lock(impl_->mu);
    for (auto& [key, f] : impl_->sessions) end.push_back(f);
  }
  for (auto& f : end) f();
  {
    std::unique_lock<std::mutex> lock(impl_->mu);
    impl_->cv.wait_for(lock, std::chrono::milliseconds(static_cast<long>(grace_seconds * 1000)),
                       [this] { return impl_->sessions.empty(); });
  }
  impl_->ioc.stop();
  for (auto& t : impl_->threads) t.join();
  impl_->threads.clear();
}

}  // namespace ptsil::server
