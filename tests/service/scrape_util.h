#pragma once

// Prometheus text as scraped from --metrics-listen, parsed for the tests that check it.

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

namespace ptsil::testing {

// One scrape: every sample line as name, labels and value.
class Scrape {
 public:
  explicit Scrape(const std::string& text) : text_(text) {
    static const std::regex sample(R"(^([a-zA-Z_:][a-zA-Z0-9_:]*)(\{(.*)\})? (\S+)$)");
    static const std::regex label(R"re(([a-zA-Z_][a-zA-Z0-9_]*)="([^"]*)")re");
    std::istringstream lines(text);
    std::string line;
    while (std::getline(lines, line)) {
      std::smatch m;
      if (line.empty() || line[0] == '#' || !std::regex_match(line, m, sample)) continue;
      Sample s;
      s.name = m[1];
      s.value = std::stod(m[4]);
      const std::string labels = m[3];
      for (std::sregex_iterator it(labels.begin(), labels.end(), label), end; it != end; ++it) {
        s.labels[(*it)[1]] = (*it)[2];
      }
      samples_.push_back(std::move(s));
    }
  }
  /// The sum over the samples named `name` whose labels include `labels`; nullopt if none.
  std::optional<double> Get(const std::string& name,
                            const std::map<std::string, std::string>& labels = {}) const {
    std::optional<double> sum;
    for (const Sample& s : samples_) {
      if (s.name != name) continue;
      bool match = true;
      for (const auto& [k, v] : labels) {
        auto it = s.labels.find(k);
        match = match && it != s.labels.end() && it->second == v;
      }
      if (match) sum = sum.value_or(0) + s.value;
    }
    return sum;
  }
  double operator()(const std::string& name,
                    const std::map<std::string, std::string>& labels = {}) const {
    return Get(name, labels).value_or(-1);
  }
  const std::string& text() const { return text_; }

 private:
  struct Sample {
    std::string name;
    std::map<std::string, std::string> labels;
    double value = 0;
  };
  std::string text_;
  std::vector<Sample> samples_;
};

/// The body of an HTTP/1.0 GET of `path` on 127.0.0.1:`port`, or "" on any failure (waiting at
/// most `timeout_s` for each read).
inline std::string HttpGet(int port, const std::string& path, std::string* status_line = nullptr,
                           int timeout_s = 10) {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  if (fd < 0) return "";
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<std::uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval timeout{timeout_s, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &timeout, sizeof timeout);
  std::string reply;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) {
    const std::string request = "GET " + path + " HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
    // MSG_NOSIGNAL: a server that closed the connection at once must not kill the test.
    if (::send(fd, request.data(), request.size(), MSG_NOSIGNAL) ==
        static_cast<ssize_t>(request.size())) {
      char buffer[65536];
      ssize_t n;
      while ((n = ::recv(fd, buffer, sizeof buffer, 0)) > 0) reply.append(buffer, n);
    }
  }
  ::close(fd);
  const std::size_t body = reply.find("\r\n\r\n");
  if (status_line) *status_line = reply.substr(0, reply.find("\r\n"));
  return body == std::string::npos ? "" : reply.substr(body + 4);
}

/// Polls `condition` every 20 ms until it holds (true) or `seconds` have passed (false).
inline bool Eventually(const std::function<bool()>& condition, double seconds = 10) {
  const auto t0 = std::chrono::steady_clock::now();
  while (!condition()) {
    if (std::chrono::steady_clock::now() - t0 > std::chrono::duration<double>(seconds)) {
      return false;
    }
    ::usleep(20000);
  }
  return true;
}

}  // namespace ptsil::testing
