// The web endpoint (--http-listen) without a browser: Beast's own HTTP and WebSocket clients
// against a real server on 127.0.0.1. The truth is the gRPC API (GetSilhouette, Export) and the
// core engine built here (brute force).

#include <sys/stat.h>
#include <zlib.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <fstream>
#include <future>
#include <optional>

#include <google/protobuf/util/json_util.h>
#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/http.hpp>
#include <boost/beast/websocket.hpp>

#include "scrape_util.h"
#include "service_test_util.h"
#include "web_endpoint.h"

namespace ptsil::testing {
namespace {

namespace beast = boost::beast;
namespace http = beast::http;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using tcp = net::ip::tcp;

constexpr char kReadToken[] = "read-token-0123456789abcdef";

struct HttpResult {
  int status = 0;
  std::string body;
  http::fields headers;
};

HttpResult Get(int port, const std::string& target, const http::fields& extra = {},
               http::verb verb = http::verb::get) {
  net::io_context ioc;
  beast::tcp_stream stream(ioc);
  stream.connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
  http::request<http::string_body> req(verb, target, 11);
  req.set(http::field::host, "127.0.0.1:" + std::to_string(port));
  for (const auto& f : extra) req.set(f.name_string(), f.value());
  http::write(stream, req);
  beast::flat_buffer buffer;
  http::response_parser<http::string_body> parser;
  parser.body_limit(64 << 20);
  http::read(stream, buffer, parser);
  HttpResult r;
  r.status = static_cast<int>(parser.get().result_int());
  r.body = parser.get().body();
  for (const auto& f : parser.get()) r.headers.set(f.name_string(), f.value());
  return r;
}

std::string Gunzip(const std::string& in) {
  z_stream z{};
  EXPECT_EQ(inflateInit2(&z, 15 + 16), Z_OK);
  std::string out;
  char buf[1 << 16];
  z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(in.data()));
  z.avail_in = static_cast<uInt>(in.size());
  int rc = Z_OK;
  while (rc == Z_OK) {
    z.next_out = reinterpret_cast<Bytef*>(buf);
    z.avail_out = sizeof buf;
    rc = inflate(&z, Z_NO_FLUSH);
    out.append(buf, sizeof buf - z.avail_out);
  }
  EXPECT_EQ(rc, Z_STREAM_END);
  inflateEnd(&z);
  return out;
}

// A WebSocket viewer: synchronous Beast client with the ptsil.v1 subprotocol.
class WsViewer {
 public:
  WsViewer(int port, const std::string& dataset,
           const std::vector<std::string>& protocols = {"ptsil.v1"}, const http::fields& extra = {})
      : ws_(ioc_) {
    ws_.next_layer().connect(tcp::endpoint(net::ip::make_address("127.0.0.1"), port));
    ws_.set_option(
        websocket::stream_base::decorator([protocols, extra](websocket::request_type& r) {
          std::string joined;
          for (const auto& p : protocols) joined += (joined.empty() ? "" : ", ") + p;
          if (!joined.empty()) r.set(http::field::sec_websocket_protocol, joined);
          for (const auto& f : extra) r.set(f.name_string(), f.value());
        }));
    websocket::response_type res;
    ws_.handshake(res, "127.0.0.1:" + std::to_string(port),
                  "/v1/datasets/" + dataset + "/silhouettes");
    protocol_ = std::string(res[http::field::sec_websocket_protocol]);
    ws_.binary(true);
  }

  void Send(const v1::ViewRequest& request) { ws_.write(net::buffer(request.SerializeAsString())); }
  void SendView(const Eigen::Vector3d& eye, std::uint64_t seq, bool resync = false,
                v1::Method method = v1::METHOD_SGS, std::optional<double> threshold = {},
                bool arcs = false) {
    v1::ViewRequest r;
    r.set_seq(seq);
    r.mutable_eye()->set_x(eye.x());
    r.mutable_eye()->set_y(eye.y());
    r.mutable_eye()->set_z(eye.z());
    r.set_method(method);
    if (threshold) r.set_threshold(*threshold);
    r.set_arcs(arcs);
    r.set_resync(resync);
    Send(r);
  }
  // The next delta, applied to ids()/arcs(); nullopt when the server closed (see close()).
  std::optional<v1::SilhouetteDelta> Receive() {
    beast::flat_buffer buffer;
    beast::error_code ec;
    ws_.read(buffer, ec);
    if (ec) {
      close_ = ws_.reason();
      return std::nullopt;
    }
    EXPECT_TRUE(ws_.got_binary());
    v1::SilhouetteDelta delta;
    EXPECT_TRUE(delta.ParseFromString(beast::buffers_to_string(buffer.data())));
    ApplyDelta(delta, &ids_, &arcs_);
    return delta;
  }
  // Reads until the server closes; returns its close code and reason.
  websocket::close_reason WaitClose() {
    for (int i = 0; i < 1000 && Receive(); ++i) {
    }
    return close_;
  }
  void WriteRaw(const std::string& bytes, bool binary) {
    ws_.binary(binary);
    ws_.write(net::buffer(bytes));
    ws_.binary(true);
  }
  void Close() { ws_.close(websocket::close_code::normal); }

  const std::vector<PointId>& ids() const { return ids_; }
  const std::vector<Arc>& arcs() const { return arcs_; }
  const std::string& protocol() const { return protocol_; }

 private:
  net::io_context ioc_;
  websocket::stream<beast::tcp_stream> ws_;
  std::string protocol_;
  std::vector<PointId> ids_;
  std::vector<Arc> arcs_;
  websocket::close_reason close_;
};

server::ServerOptions WebOptions(const std::string& dir) {
  server::ServerOptions o = TestOptions(dir);
  o.http_listen = "127.0.0.1:0";
  return o;
}

struct WebSuite {
  static Points MakePoints() { return SmallTorus(); }
  static const char* DirName() { return "web"; }
};

class WebEndpointTest : public ServerWithTruthTest<WebSuite> {
 protected:
  server::ServerOptions Options(const std::string& dir) override { return WebOptions(dir); }
  void SetUp() override {
    ServerWithTruthTest<WebSuite>::SetUp();
    port_ = server_->server->http_port();
    ASSERT_GT(port_, 0);
  }
  // Restarts the server with `options`.
  void Start(server::ServerOptions options) {
    server_.reset();
    server_ = std::make_unique<TestServer>(std::move(options));
    port_ = server_->server->http_port();
    ASSERT_GT(port_, 0);
  }
  // Restarts the server with the limits `set` makes and the torus ready on it.
  void StartWithTorus(const std::function<void(server::Limits&)>& set) {
    auto options = WebOptions(dir_->path());
    set(options.limits);
    Start(options);
    IngestReady(client(), "torus", *points_);
  }
  int port_ = 0;
};

TEST_F(WebEndpointTest, DatasetsAreTheProtoJsonOfListDatasets) {
  IngestReady(client(), "torus", *points_);
  const HttpResult r = Get(port_, "/v1/datasets");
  EXPECT_EQ(r.status, 200);
  EXPECT_EQ(r.headers[http::field::content_type], "application/json");
  v1::ListDatasetsResponse parsed;
  ASSERT_TRUE(google::protobuf::util::JsonStringToMessage(r.body, &parsed).ok()) << r.body;
  const auto expected = client().ListDatasets();
  ASSERT_EQ(parsed.datasets_size(), 1);
  EXPECT_EQ(parsed.datasets(0).name(), "torus");
  EXPECT_EQ(parsed.datasets(0).state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(parsed.datasets(0).stats().points(), points_->size());
  EXPECT_EQ(parsed.datasets(0).stats().faces(), expected[0].stats().faces());
  EXPECT_NE(r.body.find("\"state\":\"DATASET_STATE_READY\""), std::string::npos) << r.body;
}

TEST_F(WebEndpointTest, PointsFollowTheDocumentedLayoutAndMatchExport) {
  IngestReady(client(), "torus", *points_);
  const HttpResult r = Get(port_, "/v1/datasets/torus/points");
  ASSERT_EQ(r.status, 200) << r.body;
  const std::size_t n = points_->size();
  ASSERT_EQ(r.body.size(), 16 + 29 * n);
  EXPECT_EQ(r.headers[http::field::content_length], std::to_string(16 + 29 * n));
  EXPECT_EQ(r.body.substr(0, 4), "PTSP");
  std::uint32_t header[3];
  std::memcpy(header, r.body.data() + 4, sizeof header);
  EXPECT_EQ(header[0], 1u);
  EXPECT_EQ(header[1], n);
  EXPECT_EQ(header[2], 0u);
  const ExportedDataset e = client().Export("torus", false);
  const char* b = r.body.data();
  std::size_t mismatches = 0;
  for (std::size_t p = 0; p < n; ++p) {
    float xyz[3], normal[3], weight;
    std::memcpy(xyz, b + 16 + 12 * p, 12);
    std::memcpy(normal, b + 16 + 12 * n + 12 * p, 12);
    std::memcpy(&weight, b + 16 + 24 * n + 4 * p, 4);
    const std::uint8_t flags = static_cast<std::uint8_t>(b[16 + 28 * n + p]);
    for (int a = 0; a < 3; ++a) {
      mismatches += xyz[a] != static_cast<float>((*points_)[p][a]);  // as uploaded
      mismatches += normal[a] != static_cast<float>(e.umbrellas.normals[p][a]);
    }
    mismatches += weight != e.feature[p];
    mismatches += flags != e.umbrellas.flags[p];
  }
  EXPECT_EQ(mismatches, 0u);
  // Known values: the torus has boundary-free points flagged trusted, unit normals.
  float n0[3];
  std::memcpy(n0, b + 16 + 12 * n, 12);
  EXPECT_NEAR(std::sqrt(n0[0] * n0[0] + n0[1] * n0[1] + n0[2] * n0[2]), 1.0, 1e-5);

  http::fields gzip;
  gzip.set(http::field::accept_encoding, "deflate, gzip;q=0.9");
  const HttpResult z = Get(port_, "/v1/datasets/torus/points", gzip);
  EXPECT_EQ(z.status, 200);
  EXPECT_EQ(z.headers[http::field::content_encoding], "gzip");
  EXPECT_LT(z.body.size(), r.body.size());
  EXPECT_EQ(z.headers[http::field::content_length], std::to_string(z.body.size()));
  EXPECT_EQ(Gunzip(z.body), r.body);
}

TEST_F(WebEndpointTest, WebSocketDeltasEqualGetSilhouetteAndBruteForce) {
  IngestReady(client(), "torus", *points_);
  WsViewer viewer(port_, "torus");
  EXPECT_EQ(viewer.protocol(), "ptsil.v1");
  const auto eyes = OrbitEyes(16);
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    const bool resync = i == 7;
    viewer.SendView(eyes[i], 100 + i, resync, v1::METHOD_SGS, {}, true);
    const auto delta = viewer.Receive();
    ASSERT_TRUE(delta) << viewer.WaitClose().reason;
    EXPECT_EQ(delta->seq(), 100 + i);
    EXPECT_EQ(delta->resync(), i == 0 || resync);
    EXPECT_EQ(delta->size(), viewer.ids().size());
    const std::vector<PointId> brute = truth().BruteForce(eyes[i]);
    ASSERT_FALSE(brute.empty());
    EXPECT_EQ(viewer.ids(), brute) << "view " << i;
    std::vector<Arc> arcs;
    EXPECT_EQ(client().GetSilhouette("torus", eyes[i], {}, &arcs), brute) << "view " << i;
    EXPECT_EQ(viewer.arcs(), arcs) << "view " << i;
  }
  // Rice-coded id lists (ViewRequest.ids) through the same session: no resync, same sets.
  for (std::size_t i = 0; i < 3; ++i) {
    v1::ViewRequest r;
    r.set_seq(150 + i);
    r.mutable_eye()->set_x(eyes[i].x());
    r.mutable_eye()->set_y(eyes[i].y());
    r.mutable_eye()->set_z(eyes[i].z());
    r.set_arcs(true);
    r.set_ids(v1::ID_ENCODING_RICE);
    viewer.Send(r);
    const auto delta = viewer.Receive();
    ASSERT_TRUE(delta);
    EXPECT_FALSE(delta->resync());
    EXPECT_EQ(delta->added_size(), 0);
    EXPECT_FALSE(delta->added_rice().empty() && delta->removed_rice().empty());
    EXPECT_EQ(viewer.ids(), truth().BruteForce(eyes[i])) << "view " << i;
  }
  // Changing the method resyncs; thresholding equals the core baseline.
  for (std::size_t i = 0; i < 4; ++i) {
    viewer.SendView(eyes[i], 200 + i, false, v1::METHOD_THRESHOLD, 0.15);
    const auto delta = viewer.Receive();
    ASSERT_TRUE(delta);
    EXPECT_EQ(delta->resync(), i == 0);
    EXPECT_EQ(viewer.ids(), truth().Threshold(eyes[i], 0.15)) << "view " << i;
  }
  viewer.Close();
}

TEST_F(WebEndpointTest, ViewsSentFasterThanAnsweredAreCoalescedNewestWins) {
  IngestReady(client(), "torus", *points_);
  WsViewer viewer(port_, "torus");
  const auto eyes = OrbitEyes(40);
  for (std::size_t i = 0; i < eyes.size(); ++i) viewer.SendView(eyes[i], i);
  std::uint64_t accounted = 0, last = 0;
  bool first = true;
  while (accounted < eyes.size()) {
    const auto delta = viewer.Receive();
    ASSERT_TRUE(delta);
    if (!first) {
      EXPECT_GT(delta->seq(), last);
    }
    first = false;
    last = delta->seq();
    accounted += 1 + delta->coalesced();
  }
  EXPECT_EQ(accounted, eyes.size());
  EXPECT_EQ(last, eyes.size() - 1);  // the newest view is always answered
  EXPECT_EQ(viewer.ids(), client().GetSilhouette("torus", eyes.back()));
  viewer.Close();
}

TEST_F(WebEndpointTest, BadFramesCloseWithTheDocumentedCodes) {
  IngestReady(client(), "torus", *points_);
  {
    WsViewer viewer(port_, "torus");
    viewer.WriteRaw("{\"seq\": 1}", false);
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, server::kCloseUnsupported);
    EXPECT_NE(std::string(close.reason.c_str()).find("frame 1 is text"), std::string::npos);
  }
  {
    WsViewer viewer(port_, "torus");
    viewer.SendView(Eigen::Vector3d(3, 0, 0), 0);
    ASSERT_TRUE(viewer.Receive());
    viewer.WriteRaw(std::string("\xff\xff\xff\xff", 4), true);
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, server::kCloseBadPayload);
    EXPECT_EQ(std::string(close.reason.c_str()),
              "frame 2 is not a serialized ptsil.v1.ViewRequest");
  }
  {
    WsViewer viewer(port_, "torus");
    viewer.SendView(Eigen::Vector3d(NAN, 0, 0), 3);
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, 4400);
    EXPECT_EQ(std::string(close.reason.c_str()), "view seq 3: field 'eye.x' is not finite");
  }
  {
    WsViewer viewer(port_, "torus");
    v1::ViewRequest r;
    r.set_dataset("other");
    r.mutable_eye()->set_x(3);
    viewer.Send(r);
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, 4400);
    EXPECT_NE(std::string(close.reason.c_str()).find("field 'dataset' is 'other'"),
              std::string::npos);
  }
  // The server is unharmed: a new viewer is served.
  WsViewer viewer(port_, "torus");
  viewer.SendView(Eigen::Vector3d(3, 0, 0), 0);
  ASSERT_TRUE(viewer.Receive());
  EXPECT_EQ(viewer.ids(), truth().BruteForce(Eigen::Vector3d(3, 0, 0)));
}

TEST_F(WebEndpointTest, UnknownDeletedAndNotReadyDatasets) {
  EXPECT_EQ(Get(port_, "/v1/datasets/nope/points").status, 404);
  const HttpResult missing = Get(port_, "/v1/datasets/nope/points");
  EXPECT_EQ(missing.headers[http::field::content_type], "application/json");
  EXPECT_EQ(missing.body, "{\"code\": \"NOT_FOUND\", \"message\": \"dataset 'nope' not found\"}\n");
  {
    WsViewer viewer(port_, "nope");
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, 4404);
    EXPECT_EQ(std::string(close.reason.c_str()), "dataset 'nope' not found");
  }
  EXPECT_EQ(Get(port_, "/v1/nothing").status, 404);
  EXPECT_EQ(Get(port_, "/v1/datasets/nope/silhouettes").status, 426);  // not an upgrade
  EXPECT_EQ(Get(port_, "/v1/datasets", {}, http::verb::post).status, 405);

  // Deleted mid-stream: the WebSocket closes with 4404 once the delete is done.
  IngestReady(client(), "torus", *points_);
  {
    WsViewer viewer(port_, "torus");
    viewer.SendView(Eigen::Vector3d(3, 0, 0), 0);
    ASSERT_TRUE(viewer.Receive());
    client().DeleteDataset("torus");
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, 4404);
    EXPECT_EQ(std::string(close.reason.c_str()), "dataset 'torus' was deleted");
  }

  // Not READY: 409 for the points, 4409 for the WebSocket.
  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<int> held{0};
  auto options = WebOptions(dir_->path());
  options.before_preprocess = [&](const std::string&) {
    ++held;
    released.wait();
  };
  Start(options);
  client().Ingest("slow", *points_);
  while (held.load() == 0) std::this_thread::sleep_for(std::chrono::milliseconds(5));
  const HttpResult busy = Get(port_, "/v1/datasets/slow/points");
  EXPECT_EQ(busy.status, 409);
  EXPECT_NE(busy.body.find("FAILED_PRECONDITION"), std::string::npos);
  EXPECT_NE(busy.body.find("PREPROCESSING"), std::string::npos);
  {
    WsViewer viewer(port_, "slow");
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, 4409);
    EXPECT_NE(std::string(close.reason.c_str()).find("not READY"), std::string::npos);
  }
  const HttpResult list = Get(port_, "/v1/datasets");
  EXPECT_NE(list.body.find("DATASET_STATE_PREPROCESSING"), std::string::npos) << list.body;
  release.set_value();
  EXPECT_EQ(client().Watch("slow").state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(Get(port_, "/v1/datasets/slow/points").status, 200);
}

TEST_F(WebEndpointTest, TokensAreRequiredAndCarriedBySubprotocolHeaderOrCookie) {
  const std::string tokens = dir_->path() + "/tokens";
  std::ofstream(tokens) << "read " << kReadToken << "\nadmin admin-token-0123456789abcdef\n";
  ::chmod(tokens.c_str(), 0600);
  auto options = WebOptions(dir_->path() + "/data");
  options.auth_tokens = tokens;
  Start(options);
  Connection admin;
  admin.token = "admin-token-0123456789abcdef";
  Client writer(server_->target, admin);
  IngestReady(writer, "torus", *points_);

  EXPECT_EQ(Get(port_, "/v1/datasets").status, 401);
  EXPECT_EQ(Get(port_, "/v1/datasets/torus/points").status, 401);
  EXPECT_NE(Get(port_, "/").status, 401);  // the page itself is open
  http::fields bearer;
  bearer.set(http::field::authorization, std::string("Bearer ") + kReadToken);
  EXPECT_EQ(Get(port_, "/v1/datasets", bearer).status, 200);
  http::fields forged;
  forged.set(http::field::authorization, "Bearer read-token-0123456789abcdeX");
  EXPECT_EQ(Get(port_, "/v1/datasets", forged).status, 401);
  http::fields cookie;
  cookie.set(http::field::cookie, std::string("theme=dark; ptsil_token=") + kReadToken);
  EXPECT_EQ(Get(port_, "/v1/datasets/torus/points", cookie).status, 200);

  const Eigen::Vector3d eye(3, 0, 0);
  {
    WsViewer viewer(port_, "torus");
    EXPECT_EQ(viewer.WaitClose().code, 4401);
  }
  {
    // base64url("read-token-0123456789abcdef")
    WsViewer viewer(port_, "torus", {"ptsil.v1", "bearer.cmVhZC10b2tlbi0wMTIzNDU2Nzg5YWJjZGVm"});
    EXPECT_EQ(viewer.protocol(), "ptsil.v1");  // the token is never echoed
    viewer.SendView(eye, 0);
    ASSERT_TRUE(viewer.Receive());
    EXPECT_EQ(viewer.ids(), truth().BruteForce(eye));
  }
  {
    WsViewer viewer(port_, "torus", {"ptsil.v1"}, cookie);
    viewer.SendView(eye, 0);
    ASSERT_TRUE(viewer.Receive());
  }
  {
    http::fields foreign = cookie;
    foreign.set(http::field::origin, "http://evil.example");
    WsViewer viewer(port_, "torus", {"ptsil.v1"}, foreign);
    const auto close = viewer.WaitClose();
    EXPECT_EQ(close.code, 4403);
  }
}

TEST_F(WebEndpointTest, WebSocketsCountAgainstTheStreamLimits) {
  StartWithTorus([](server::Limits& l) { l.max_streams = 2; });
  const Eigen::Vector3d eye(3, 0, 0);
  auto grpc_stream = client().OpenViewStream("torus");
  grpc_stream->Update(eye, 0);  // one slot
  WsViewer first(port_, "torus");
  first.SendView(eye, 0);
  ASSERT_TRUE(first.Receive());  // the second
  {
    WsViewer third(port_, "torus");
    const auto close = third.WaitClose();
    EXPECT_EQ(close.code, 4429);
    EXPECT_NE(std::string(close.reason.c_str()).find("--max-streams"), std::string::npos);
  }
  EXPECT_EQ(CodeOf([&] { client().OpenViewStream("torus")->Update(eye, 0); }),
            grpc::StatusCode::RESOURCE_EXHAUSTED);
  first.Close();  // its slot is free before the close handshake ends: no wait needed
  WsViewer again(port_, "torus");
  again.SendView(eye, 1);
  ASSERT_TRUE(again.Receive());
  grpc_stream->Close();
}

// A viewer at its limit of one stream that closes its WebSocket and opens the next as soon as the
// close handshake is done is served every time: the slot is free before the server answers the
// close.
TEST_F(WebEndpointTest, AViewerReconnectingAtOnceIsNotRefusedForItsClosedWebSocket) {
  StartWithTorus([](server::Limits& l) { l.max_streams_per_client = 1; });
  const Eigen::Vector3d eye(3, 0, 0);
  for (int i = 0; i < 50; ++i) {
    WsViewer viewer(port_, "torus");
    viewer.SendView(eye, 0);
    ASSERT_TRUE(viewer.Receive()) << "viewer " << i << " refused, close code "
                                  << viewer.WaitClose().code;
    viewer.Close();
  }
}

// --metrics-listen counts the web endpoint too: HTTP answers by path class and status, the
// WebSocket view streams open and how they ended, frames each way, one delta-time sample per
// delta and the coalesced views the deltas report (transport "websocket"), close codes by side.
TEST_F(WebEndpointTest, MetricsCountRequestsStreamsFramesAndCloses) {
  auto options = WebOptions(dir_->path());
  options.metrics_listen = "127.0.0.1:0";
  Start(options);
  const int metrics = server_->server->metrics_port();
  ASSERT_GT(metrics, 0);
  auto scrape = [&] { return Scrape(Get(metrics, "/metrics").body); };
  const Scrape s0 = scrape();
  EXPECT_EQ(s0("ptsil_open_streams", {{"transport", "websocket"}}), 0) << s0.text();
  EXPECT_EQ(s0("ptsil_delta_seconds_count", {{"transport", "websocket"}}), 0) << s0.text();
  EXPECT_EQ(s0("ptsil_websocket_frames_total"), 0) << s0.text();
  EXPECT_FALSE(s0.Get("ptsil_http_requests_total").has_value()) << s0.text();

  IngestReady(client(), "torus", *points_);
  auto http = [](const std::string& path, int code) {
    return std::map<std::string, std::string>{{"path", path}, {"code", std::to_string(code)}};
  };
  EXPECT_EQ(Get(port_, "/v1/datasets").status, 200);
  EXPECT_EQ(Get(port_, "/v1/datasets/").status, 200);
  EXPECT_EQ(Get(port_, "/v1/datasets/torus/points").status, 200);
  EXPECT_EQ(Get(port_, "/v1/datasets/nope/points").status, 404);
  EXPECT_EQ(Get(port_, "/v1/datasets/torus/silhouettes").status, 426);
  EXPECT_EQ(Get(port_, "/nothing-here").status, 404);
  EXPECT_EQ(Get(port_, "/v1/datasets", {}, http::verb::post).status, 405);
  Scrape s = scrape();
  EXPECT_EQ(s("ptsil_http_requests_total", http("datasets", 200)), 2) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("points", 200)), 1) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("points", 404)), 1) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("silhouettes", 426)), 1) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("other", 404)), 1) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("datasets", 405)), 1) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total"), 7) << s.text();

  // A view stream: 6 views answered in turn, then a burst of 10 the server may coalesce; every
  // frame and delta counted, as the viewer counts them.
  const std::map<std::string, std::string> web = {{"transport", "websocket"}};
  const std::string method = "ptsil.v1.Silhouettes/StreamSilhouettes";
  std::uint64_t sent = 0, deltas = 0, coalesced = 0;
  {
    WsViewer viewer(port_, "torus");
    const auto eyes = OrbitEyes(16);
    for (std::size_t i = 0; i < 6; ++i) {
      viewer.SendView(eyes[i], i);
      ++sent;
      const auto d = viewer.Receive();
      ASSERT_TRUE(d);
      ++deltas;
      coalesced += d->coalesced();
    }
    s = scrape();
    EXPECT_EQ(s("ptsil_open_streams", {{"method", method}, {"transport", "websocket"}}), 1)
        << s.text();
    EXPECT_EQ(s.Get("ptsil_open_streams", {{"method", method}, {"transport", "grpc"}}).value_or(0),
              0);
    for (std::size_t i = 6; i < eyes.size(); ++i) {
      viewer.SendView(eyes[i], i);
      ++sent;
    }
    for (;;) {
      const auto d = viewer.Receive();
      ASSERT_TRUE(d);
      ++deltas;
      coalesced += d->coalesced();
      if (d->seq() == eyes.size() - 1) break;
    }
    viewer.Close();
  }
  ASSERT_TRUE(Eventually([&] { return scrape()("ptsil_open_streams", web) == 0; }))
      << scrape().text();
  ASSERT_TRUE(Eventually([&] {
    return scrape()("ptsil_websocket_frames_total", {{"direction", "sent"}}) ==
           static_cast<double>(deltas);
  })) << scrape().text();
  s = scrape();
  EXPECT_EQ(s("ptsil_websocket_frames_total", {{"direction", "received"}}),
            static_cast<double>(sent))
      << s.text();
  EXPECT_EQ(s("ptsil_delta_seconds_count", web), static_cast<double>(deltas)) << s.text();
  EXPECT_EQ(s("ptsil_delta_seconds_bucket", {{"le", "+Inf"}, {"transport", "websocket"}}),
            static_cast<double>(deltas));
  EXPECT_GT(s("ptsil_delta_seconds_sum", web), 0) << s.text();
  EXPECT_EQ(s("ptsil_delta_seconds_count", {{"transport", "grpc"}}), 0) << s.text();
  EXPECT_EQ(s("ptsil_coalesced_views_total", web), static_cast<double>(coalesced)) << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("silhouettes", 101)), 1) << s.text();
  EXPECT_EQ(s("ptsil_websocket_closes_total", {{"code", "1000"}, {"by", "viewer"}}), 1) << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total",
              {{"method", method}, {"code", "CANCELLED"}, {"transport", "websocket"}}),
            1)
      << s.text();

  // Closed by the server: an unknown dataset (4404) and a text frame (1003).
  EXPECT_EQ(WsViewer(port_, "nope").WaitClose().code, 4404);
  {
    WsViewer viewer(port_, "torus");
    viewer.WriteRaw("hello", false);
    EXPECT_EQ(viewer.WaitClose().code, 1003);
  }
  ASSERT_TRUE(Eventually([&] { return scrape()("ptsil_open_streams", web) == 0; }))
      << scrape().text();
  s = scrape();
  EXPECT_EQ(s("ptsil_websocket_closes_total", {{"code", "4404"}, {"by", "server"}}), 1) << s.text();
  EXPECT_EQ(s("ptsil_websocket_closes_total", {{"code", "1003"}, {"by", "server"}}), 1) << s.text();
  EXPECT_EQ(s("ptsil_websocket_closes_total"), 3) << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total",
              {{"method", method}, {"code", "NOT_FOUND"}, {"transport", "websocket"}}),
            1)
      << s.text();
  EXPECT_EQ(s("ptsil_rpcs_total",
              {{"method", method}, {"code", "INVALID_ARGUMENT"}, {"transport", "websocket"}}),
            1)
      << s.text();
  EXPECT_EQ(s("ptsil_http_requests_total", http("silhouettes", 101)), 3) << s.text();
  EXPECT_EQ(s("ptsil_websocket_frames_total", {{"direction", "received"}}),
            static_cast<double>(sent + 1))
      << "the text frame counts as received";
}

}  // namespace
}  // namespace ptsil::testing
