// ptsil-bench-service-web-load: browser-like WebSocket viewers against a running server's web
// endpoint, to compare with `ptsil-client load` (gRPC) at the same load. Each viewer is a thread
// with its own WebSocket that, like the viewer page, keeps at most one view in flight: at every
// tick of --rate (the viewers' ticks spread evenly over one period) it sends the eye of
// ptsil-client load's default orbit (the same phase, distance and elevation per viewer) unless
// the previous view is unanswered (then the tick is skipped).
// Latency is from sending a view to receiving its delta. At the end every viewer's set is checked
// against GetSilhouette at its last answered eye (gRPC, --server).
//
//   ptsil-bench-service-web-load --http 127.0.0.1:8080 --server 127.0.0.1:50051
//       [--dataset demo] [--viewers 32] [--rate 60] [--duration 10] [--orbit-deg-per-s 30]
// Prints one JSON object: viewers rate_hz duration_s sent answered skipped achieved_hz p50_ms
// p95_ms p99_ms max_ms coalesced errors verified.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <boost/asio/ip/tcp.hpp>
#include <boost/beast/core.hpp>
#include <boost/beast/websocket.hpp>

#include "ptsil/client.h"

namespace {

namespace beast = boost::beast;
namespace websocket = beast::websocket;
namespace net = boost::asio;
using Clock = std::chrono::steady_clock;

struct Viewer {
  std::vector<double> latencies_ms;
  std::uint64_t sent = 0, answered = 0, skipped = 0, coalesced = 0;
  std::vector<ptsil::PointId> ids;
  std::vector<ptsil::Arc> arcs;
  Eigen::Vector3d last_eye = Eigen::Vector3d::Zero();
  std::string error;
};

double Percentile(std::vector<double> v, double f) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  const std::size_t i = static_cast<std::size_t>(std::ceil(f * v.size()));
  return v[std::min(v.size() - 1, i == 0 ? 0 : i - 1)];
}

}  // namespace

int main(int argc, char** argv) {
  std::string http = "127.0.0.1:8080", server = "127.0.0.1:50051", dataset = "demo";
  int viewers = 32;
  double rate = 60, duration = 10, orbit_deg_per_s = 30;
  for (int i = 1; i + 1 < argc; i += 2) {
    const std::string a = argv[i], v = argv[i + 1];
    if (a == "--http")
      http = v;
    else if (a == "--server")
      server = v;
    else if (a == "--dataset")
      dataset = v;
    else if (a == "--viewers")
      viewers = std::stoi(v);
    else if (a == "--rate")
      rate = std::stod(v);
    else if (a == "--duration")
      duration = std::stod(v);
    else if (a == "--orbit-deg-per-s")
      orbit_deg_per_s = std::stod(v);
    else {
      std::cerr << "unknown option " << a << "\n";
      return 2;
    }
  }
  ptsil::Client client(server);
  const ptsil::v1::Dataset d = client.GetDataset(dataset);
  const auto &lo = d.stats().bounds_min(), &hi = d.stats().bounds_max();
  const Eigen::Vector3d a(lo.x(), lo.y(), lo.z()), b(hi.x(), hi.y(), hi.z());
  const Eigen::Vector3d centre = 0.5 * (a + b);
  const double half_diagonal = std::max(0.5 * (b - a).norm(), 1e-9);
  const double golden = 0.5 * (std::sqrt(5.0) - 1);
  auto eye_of = [&](int i, std::uint64_t tick) {
    const double frac = std::fmod(i * golden, 1.0);
    const double distance = half_diagonal * (2 + 2 * frac);
    const double elevation =
        (ptsil::kPi / 4) * std::sin(2 * ptsil::kPi * std::fmod(i * (1 - golden), 1.0));
    const double azimuth =
        2 * ptsil::kPi * i / viewers + orbit_deg_per_s * (ptsil::kPi / 180) * (tick / rate);
    return Eigen::Vector3d(centre +
                           distance * Eigen::Vector3d(std::cos(azimuth) * std::cos(elevation),
                                                      std::sin(azimuth) * std::cos(elevation),
                                                      std::sin(elevation)));
  };
  const std::size_t colon = http.rfind(':');
  const std::string host = http.substr(0, colon), port = http.substr(colon + 1);

  std::vector<Viewer> results(viewers);
  const Clock::time_point start = Clock::now() + std::chrono::milliseconds(200);
  const Clock::time_point stop =
      start + std::chrono::microseconds(static_cast<long>(duration * 1e6));
  std::vector<std::thread> threads;
  for (int i = 0; i < viewers; ++i) {
    threads.emplace_back([&, i] {
      Viewer& r = results[i];
      try {
        net::io_context ioc;
        websocket::stream<beast::tcp_stream> ws(ioc);
        net::ip::tcp::resolver resolver(ioc);
        ws.next_layer().connect(*resolver.resolve(host, port).begin());
        ws.next_layer().socket().set_option(net::ip::tcp::no_delay(true));  // as browsers do
        ws.set_option(websocket::stream_base::decorator([](websocket::request_type& req) {
          req.set(beast::http::field::sec_websocket_protocol, "ptsil.v1");
        }));
        ws.handshake(http, "/v1/datasets/" + dataset + "/silhouettes");
        ws.binary(true);
        beast::flat_buffer buffer;
        std::uint64_t tick = 0;
        const auto period = std::chrono::microseconds(static_cast<long>(1e6 / rate));
        // The viewers spread evenly over one period, as ptsil-client load's.
        const Clock::time_point first = start + period * i / viewers;
        for (Clock::time_point t = first; t < stop; t += period, ++tick) {
          std::this_thread::sleep_until(t);
          if (Clock::now() > t + period) {  // the previous view took this tick: skipped
            ++r.skipped;
            continue;
          }
          const Eigen::Vector3d eye = eye_of(i, tick);
          ptsil::v1::ViewRequest view;
          view.set_seq(tick);
          view.mutable_eye()->set_x(eye.x());
          view.mutable_eye()->set_y(eye.y());
          view.mutable_eye()->set_z(eye.z());
          const Clock::time_point sent = Clock::now();
          ws.write(net::buffer(view.SerializeAsString()));
          ++r.sent;
          buffer.clear();
          ws.read(buffer);
          r.latencies_ms.push_back(
              std::chrono::duration<double, std::milli>(Clock::now() - sent).count());
          ptsil::v1::SilhouetteDelta delta;
          if (!delta.ParseFromString(beast::buffers_to_string(buffer.data()))) {
            throw std::runtime_error("a frame that is not a SilhouetteDelta");
          }
          ptsil::ApplyDelta(delta, &r.ids, &r.arcs);
          r.coalesced += delta.coalesced();
          ++r.answered;
          r.last_eye = eye;
        }
        ws.close(websocket::close_code::normal);
      } catch (const std::exception& e) {
        r.error = e.what();
      }
    });
  }
  for (auto& t : threads) t.join();
  std::vector<double> all;
  std::uint64_t sent = 0, answered = 0, skipped = 0, coalesced = 0, errors = 0, mismatched = 0;
  for (const Viewer& r : results) {
    all.insert(all.end(), r.latencies_ms.begin(), r.latencies_ms.end());
    sent += r.sent;
    answered += r.answered;
    skipped += r.skipped;
    coalesced += r.coalesced;
    if (!r.error.empty()) {
      ++errors;
      std::cerr << "viewer: " << r.error << "\n";
      continue;
    }
    if (r.answered && client.GetSilhouette(dataset, r.last_eye) != r.ids) ++mismatched;
  }
  std::printf(
      "{\"transport\": \"websocket\", \"viewers\": %d, \"rate_hz\": %g, \"duration_s\": %g, "
      "\"sent\": %llu, \"answered\": %llu, \"skipped\": %llu, \"achieved_hz\": %.2f, "
      "\"p50_ms\": %.3f, \"p95_ms\": %.3f, \"p99_ms\": %.3f, \"max_ms\": %.3f, \"coalesced\": "
      "%llu, "
      "\"errors\": %llu, \"verified\": %s}\n",
      viewers, rate, duration, static_cast<unsigned long long>(sent),
      static_cast<unsigned long long>(answered), static_cast<unsigned long long>(skipped),
      answered / (duration * viewers), Percentile(all, 0.5), Percentile(all, 0.95),
      Percentile(all, 0.99), Percentile(all, 1.0), static_cast<unsigned long long>(coalesced),
      static_cast<unsigned long long>(errors), errors == 0 && mismatched == 0 ? "true" : "false");
  return errors == 0 && mismatched == 0 ? 0 : 1;
}
