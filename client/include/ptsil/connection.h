#pragma once

// How a client reaches a ptsil-server: plaintext or TLS (optionally with a client certificate),
// and the bearer token sent with every call.

#include <memory>
#include <string>

namespace grpc {
class Channel;
class ChannelArguments;
}  // namespace grpc

namespace ptsil {

/// Transport security and credentials of a connection. Empty fields are off.
struct Connection {
  std::string tls_ca;    // PEM file of the CA that signed the server's certificate; set = TLS
  std::string tls_cert;  // PEM client certificate, for servers that require one (mTLS)
  std::string tls_key;   // PEM private key of tls_cert
  std::string token;     // sent as "authorization: Bearer TOKEN" on every call
};

/// The connection the command line describes: `token_file`'s first line if given, else
/// $PTSIL_TOKEN if set, as the token; the TLS files as given. Throws ptsil::Error
/// (kInvalidArgument) naming the file if the token file cannot be read or holds no token.
Connection ConnectionFromFlags(const std::string& tls_ca, const std::string& tls_cert,
                               const std::string& tls_key, const std::string& token_file);

/// A channel to `target` ("HOST:PORT") with `connection`'s security and token and the given
/// channel arguments. Throws ptsil::Error(kInvalidArgument) naming a TLS file that cannot be
/// read, or for a certificate without its key (or the reverse), or client files without tls_ca.
std::shared_ptr<grpc::Channel> CreateChannel(const std::string& target,
                                             const Connection& connection,
                                             const grpc::ChannelArguments& args);

}  // namespace ptsil
