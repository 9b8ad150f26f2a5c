// TLS and mutual TLS through the real ptsil-server binary on 127.0.0.1, with certificates made by
// openssl for this test.

#include <signal.h>

#include <cstdlib>
#include <fstream>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

void Run(const std::string& command) {
  ASSERT_EQ(std::system((command + " >/dev/null 2>&1").c_str()), 0) << command;
}

// A CA, a server certificate for 127.0.0.1/localhost and a client certificate signed by it, and
// a second CA with its own client certificate, made once for the whole suite.
class Certificates {
 public:
  Certificates() : dir_("certs") {
    const std::string ec = " -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes";
    for (const std::string ca : {"ca", "other_ca"}) {
      Run("openssl req -x509" + ec + " -days 2 -subj /CN=" + ca + " -keyout " + Path(ca + ".key") +
          " -out " + Path(ca + ".crt"));
    }
    std::ofstream(Path("server.ext")) << "subjectAltName=IP:127.0.0.1,DNS:localhost\n";
    std::ofstream(Path("client.ext")) << "extendedKeyUsage=clientAuth\n";
    auto sign = [&](const std::string& name, const std::string& ca, const std::string& ext) {
      Run("openssl req" + ec + " -subj /CN=" + name + " -keyout " + Path(name + ".key") + " -out " +
          Path(name + ".csr"));
      Run("openssl x509 -req -days 2 -in " + Path(name + ".csr") + " -CA " + Path(ca + ".crt") +
          " -CAkey " + Path(ca + ".key") + " -set_serial " + std::to_string(++serial_) +
          " -extfile " + Path(ext) + " -out " + Path(name + ".crt"));
    };
    sign("server", "ca", "server.ext");
    sign("client", "ca", "client.ext");
    sign("stranger", "other_ca", "client.ext");
  }
  std::string Path(const std::string& file) const { return dir_.path() + "/" + file; }

 private:
  TempDir dir_;
  int serial_ = 0;
};

class SecurityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { certs_ = new Certificates(); }
  static void TearDownTestSuite() {
    delete certs_;
    certs_ = nullptr;
  }
  static std::string Cert(const std::string& file) { return certs_->Path(file); }
  static Connection Tls(const std::string& ca, const std::string& client = "") {
    Connection c;
    c.tls_ca = Cert(ca + ".crt");
    if (!client.empty()) {
      c.tls_cert = Cert(client + ".crt");
      c.tls_key = Cert(client + ".key");
    }
    return c;
  }
  inline static Certificates* certs_ = nullptr;
};

TEST_F(SecurityTest, TlsServerAnswersTlsClientsThatTrustItsCaOnly) {
  TempDir dir("tls");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--tls-cert", Cert("server.crt"), "--tls-key", Cert("server.key")});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client tls(server.target(), Tls("ca"));
  IngestReady(tls, "torus", SmallTorus(600, 1));
  EXPECT_EQ(tls.ListDatasets().size(), 1u);
  auto stream = tls.OpenViewStream("torus");
  EXPECT_FALSE(stream->Update(Eigen::Vector3d(3, 0, 1), 0).added().empty());
  stream->Close();

  Client plaintext(server.target());
  EXPECT_EQ(CodeOf([&] { plaintext.ListDatasets(); }), grpc::StatusCode::UNAVAILABLE);
  Client wrong_ca(server.target(), Tls("other_ca"));
  EXPECT_EQ(CodeOf([&] { wrong_ca.ListDatasets(); }), grpc::StatusCode::UNAVAILABLE);

  // The CLI: --tls-ca works, plaintext fails with a hint.
  const CliRun ok =
      RunClientBinary(server.target(), "--tls-ca " + Cert("ca.crt") + " list", dir.path());
  EXPECT_EQ(ok.status, 0) << ok.err;
  EXPECT_NE(ok.out.find("torus"), std::string::npos) << ok.out;
  const CliRun plain = RunClientBinary(server.target(), "list", dir.path());
  EXPECT_EQ(plain.status, 1);
  EXPECT_NE(plain.err.find("UNAVAILABLE"), std::string::npos) << plain.err;
  EXPECT_NE(plain.err.find("without TLS?"), std::string::npos) << plain.err;
}

TEST_F(SecurityTest, MutualTlsRequiresAClientCertificateFromTheClientCa) {
  TempDir dir("mtls");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--tls-cert", Cert("server.crt"), "--tls-key", Cert("server.key"),
                        "--tls-client-ca", Cert("ca.crt")});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client no_cert(server.target(), Tls("ca"));
  EXPECT_EQ(CodeOf([&] { no_cert.ListDatasets(); }), grpc::StatusCode::UNAVAILABLE);
  Client stranger(server.target(), Tls("ca", "stranger"));
  EXPECT_EQ(CodeOf([&] { stranger.ListDatasets(); }), grpc::StatusCode::UNAVAILABLE);
  Client client(server.target(), Tls("ca", "client"));
  EXPECT_EQ(CodeOf([&] { client.ListDatasets(); }), 0);
  const CliRun cli =
      RunClientBinary(server.target(),
                      "--tls-ca " + Cert("ca.crt") + " --tls-cert " + Cert("client.crt") +
                          " --tls-key " + Cert("client.key") + " list",
                      dir.path());
  EXPECT_EQ(cli.status, 0) << cli.err;
}

TEST_F(SecurityTest, BadTlsFlagsAreRefusedWithTheirReason) {
  TempDir dir("tlsflags");
  const struct {
    std::vector<std::string> args;
    int status;
    const char* says;
  } cases[] = {
      {{"--tls-cert", Cert("server.crt")}, 2, "--tls-key"},
      {{"--tls-key", Cert("server.key")}, 2, "--tls-cert"},
      {{"--tls-client-ca", Cert("ca.crt")}, 2, "--tls-cert"},
      {{"--tls-cert", dir.path() + "/missing.crt", "--tls-key", Cert("server.key")},
       1,
       "missing.crt"},
  };
  for (const auto& c : cases) {
    ServerProcess server(dir.path() + "/data", dir.path() + "/server.log", c.args);
    EXPECT_EQ(server.ExitStatus(20), c.status) << c.says;
    EXPECT_NE(Slurp(server.log).find(c.says), std::string::npos) << Slurp(server.log);
  }
  const CliRun cli = RunClientBinary("127.0.0.1:1", "--tls-cert x list", dir.path());
  EXPECT_EQ(cli.status, 2) << cli.err;
}

}  // namespace
}  // namespace ptsil::testing
