#include "listen.h"

#include <arpa/inet.h>

#include <cctype>

#include "ptsil/error.h"

namespace ptsil::server {

ListenAddress ParseListenAddress(const std::string& address) {
  auto bad = [&](const std::string& why) -> Error {
    return Error(ErrorCode::kInvalidArgument,
                 "listen address '" + address + "' is not HOST:PORT: " + why);
  };
  const std::size_t colon = address.rfind(':');
  if (colon == std::string::npos) throw bad("no ':' before the port");
  ListenAddress out;
  std::string host = address.substr(0, colon);
  const std::string port = address.substr(colon + 1);
  if (port.empty() || port.size() > 5) throw bad("the port must be a number in [0, 65535]");
  for (const char c : port) {
    if (!std::isdigit(static_cast<unsigned char>(c))) {
      throw bad("the port must be a number in [0, 65535]");
    }
  }
  out.port = std::stoi(port);
  if (out.port > 65535) throw bad("the port " + port + " is above 65535");
  if (host.empty()) throw bad("the host is empty (use 127.0.0.1, [::1] or 0.0.0.0)");

  unsigned char buf[16];
  if (host.front() == '[') {
    if (host.back() != ']') throw bad("an IPv6 address must be enclosed in [ ]");
    host = host.substr(1, host.size() - 2);
    if (inet_pton(AF_INET6, host.c_str(), buf) != 1) {
      throw bad("'" + host + "' is not an IPv6 address");
    }
    out.loopback = host == "::1";
  } else if (host.find(':') != std::string::npos) {
    throw bad("an IPv6 address must be enclosed in [ ], e.g. [::1]:50051");
  } else if (inet_pton(AF_INET, host.c_str(), buf) == 1) {
    out.loopback = buf[0] == 127;
  } else {
    bool digits_and_dots = true;
    for (const char c : host) {
      const bool name_char = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.';
      if (!name_char) throw bad("the host '" + host + "' has a character outside [A-Za-z0-9.-]");
      if (!std::isdigit(static_cast<unsigned char>(c)) && c != '.') digits_and_dots = false;
    }
    // "256.1.1.1" or "1.2.3" would otherwise be taken for a host name.
    if (digits_and_dots) throw bad("'" + host + "' is not an IPv4 address");
    if (host.size() > 253) throw bad("the host name is longer than 253 characters");
    out.loopback = host == "localhost";
  }
  out.host = host;
  return out;
}

}  // namespace ptsil::server
