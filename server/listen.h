#pragma once

// Validation of the server's listen addresses (--listen, and later endpoints).

#include <string>

namespace ptsil::server {

/// A parsed "HOST:PORT".
struct ListenAddress {
  std::string host;       // as given, without the brackets of an IPv6 literal
  int port = 0;           // [0, 65535]; 0 = any free port
  bool loopback = false;  // 127.0.0.0/8, ::1 or "localhost": reachable from this machine only
};

/// Parses `address` as HOST:PORT, where HOST is an IPv4 address, a bracketed IPv6 address
/// ("[::1]"), or a host name (letters, digits, '-', '.'), and PORT a decimal in [0, 65535].
/// Throws Error(kInvalidArgument) saying what is wrong with `address`.
ListenAddress ParseListenAddress(const std::string& address);

}  // namespace ptsil::server
