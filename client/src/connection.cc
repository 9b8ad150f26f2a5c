#include "ptsil/connection.h"

#include <cerrno>
#include <cstring>
#include <fstream>
#include <sstream>

#include <grpcpp/grpcpp.h>

#include "ptsil/error.h"

namespace ptsil {
namespace {

std::string ReadFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  if (in) s << in.rdbuf();
  if (!in || in.bad()) {
    throw Error(ErrorCode::kInvalidArgument,
                std::string("cannot read ") + what + " " + path + ": " + std::strerror(errno));
  }
  return s.str();
}

}  // namespace

Connection ConnectionFromFlags(const std::string& tls_ca, const std::string& tls_cert,
                               const std::string& tls_key) {
  Connection c;
  c.tls_ca = tls_ca;
  c.tls_cert = tls_cert;
  c.tls_key = tls_key;
  return c;
}

std::shared_ptr<grpc::Channel> CreateChannel(const std::string& target,
                                             const Connection& connection,
                                             const grpc::ChannelArguments& args) {
  if (connection.tls_cert.empty() != connection.tls_key.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                "a TLS client certificate needs its key and the reverse (--tls-cert with "
                "--tls-key)");
  }
  if (connection.tls_ca.empty() && !connection.tls_cert.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                "a TLS client certificate needs TLS: give the server's CA (--tls-ca)");
  }
  std::shared_ptr<grpc::ChannelCredentials> credentials = grpc::InsecureChannelCredentials();
  if (!connection.tls_ca.empty()) {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = ReadFile(connection.tls_ca, "TLS CA file");
    if (!connection.tls_cert.empty()) {
      ssl.pem_cert_chain = ReadFile(connection.tls_cert, "TLS certificate");
      ssl.pem_private_key = ReadFile(connection.tls_key, "TLS key");
    }
    credentials = grpc::SslCredentials(ssl);
  }
  return grpc::CreateCustomChannel(target, credentials, args);
}

}  // namespace ptsil
