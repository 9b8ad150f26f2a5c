#include "ptsil/connection.h"

#include <cstdlib>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <grpcpp/support/client_interceptor.h>

#include "ptsil/error.h"
#include "ptsil/io.h"

namespace ptsil {
namespace {

// Adds the bearer token to every call's initial metadata, so that no call site can forget it
// (call credentials would do the same but gRPC refuses them on plaintext channels, which a
// loopback server with tokens and --insecure uses).
class TokenInterceptor : public grpc::experimental::Interceptor {
 public:
  explicit TokenInterceptor(const std::string* header) : header_(header) {}
  void Intercept(grpc::experimental::InterceptorBatchMethods* methods) override {
    if (methods->QueryInterceptionHookPoint(
            grpc::experimental::InterceptionHookPoints::PRE_SEND_INITIAL_METADATA)) {
      methods->GetSendInitialMetadata()->emplace("authorization", *header_);
    }
    methods->Proceed();
  }

 private:
  const std::string* header_;
};

class TokenInterceptorFactory : public grpc::experimental::ClientInterceptorFactoryInterface {
 public:
  explicit TokenInterceptorFactory(const std::string& token) : header_("Bearer " + token) {}
  grpc::experimental::Interceptor* CreateClientInterceptor(
      grpc::experimental::ClientRpcInfo*) override {
    return new TokenInterceptor(&header_);
  }

 private:
  const std::string header_;  // lives as long as the channel, which owns the factory
};

// gRPC sends only printable ASCII in metadata values; anything else would fail every call.
void CheckToken(const std::string& token, const std::string& source) {
  for (const char c : token) {
    if (c < 0x21 || c > 0x7e) {
      throw Error(ErrorCode::kInvalidArgument,
                  source + ": the token has a character outside printable ASCII (or a space)");
    }
  }
}

}  // namespace

Connection ConnectionFromFlags(const std::string& tls_ca, const std::string& tls_cert,
                               const std::string& tls_key, const std::string& token_file) {
  Connection c;
  c.tls_ca = tls_ca;
  c.tls_cert = tls_cert;
  c.tls_key = tls_key;
  if (!token_file.empty()) {
    std::string token = ReadWholeFile(token_file, "token file");
    token = token.substr(0, token.find('\n'));
    while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
    if (token.empty()) {
      throw Error(ErrorCode::kInvalidArgument,
                  "token file " + token_file + ": its first line holds no token");
    }
    CheckToken(token, "token file " + token_file);
    c.token = token;
  } else if (const char* env = std::getenv("PTSIL_TOKEN")) {
    c.token = env;
    CheckToken(c.token, "$PTSIL_TOKEN");
  }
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
    ssl.pem_root_certs = ReadWholeFile(connection.tls_ca, "TLS CA file");
    if (!connection.tls_cert.empty()) {
      ssl.pem_cert_chain = ReadWholeFile(connection.tls_cert, "TLS certificate");
      ssl.pem_private_key = ReadWholeFile(connection.tls_key, "TLS key");
    }
    credentials = grpc::SslCredentials(ssl);
  }
  if (connection.token.empty()) return grpc::CreateCustomChannel(target, credentials, args);
  std::vector<std::unique_ptr<grpc::experimental::ClientInterceptorFactoryInterface>> factories;
  factories.push_back(std::make_unique<TokenInterceptorFactory>(connection.token));
  return grpc::experimental::CreateCustomChannelWithInterceptors(target, credentials, args,
                                                                 std::move(factories));
}

}  // namespace ptsil
