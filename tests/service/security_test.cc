// TLS, mutual TLS, bearer tokens with roles, the exposure rule and reflection, through the real
// ptsil-server binary on 127.0.0.1 with certificates made by openssl for this test.

#include <signal.h>
#include <sys/stat.h>

#include <chrono>
#include <cstdlib>
#include <fstream>
#include <future>
#include <thread>

#include <grpcpp/generic/generic_stub.h>
#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "ptsil/health.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

constexpr char kReadToken[] = "read-token-0123456789abcdef";
constexpr char kWriteToken[] = "write-token-0123456789abcdef";
constexpr char kAdminToken[] = "admin-token-0123456789abcdef";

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

std::string WriteTokens(const std::string& path, const std::string& text, mode_t mode = 0600) {
  std::ofstream(path, std::ios::trunc) << text;
  ::chmod(path.c_str(), mode);
  return path;
}

std::string AllTokens() {
  return std::string("# role token\nread ") + kReadToken + "\nwrite " + kWriteToken +
         "  # uploads\n\nadmin " + kAdminToken + "\n";
}

Connection WithToken(const std::string& token) {
  Connection c;
  c.token = token;
  return c;
}

// grpc.health.v1.Health/Check for `service`: the status and whether the answer is SERVING.
grpc::Status HealthCheck(const std::string& target, const std::string& service, bool* serving) {
  return CheckHealth(target, {}, service, 10, serving);
}

// One ServerReflectionInfo exchange asking for the service list; the answer's bytes.
grpc::Status ListServicesByReflection(const std::string& target, std::string* answer) {
  auto channel = grpc::CreateChannel(target, grpc::InsecureChannelCredentials());
  grpc::GenericStub stub(channel);
  grpc::CompletionQueue cq;
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
  auto call = stub.PrepareCall(
      &context, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
  void* tag = nullptr;
  bool ok = false;
  auto step = [&](int id) {
    EXPECT_TRUE(cq.Next(&tag, &ok));
    EXPECT_EQ(tag, reinterpret_cast<void*>(id));
    return ok;
  };
  call->StartCall(reinterpret_cast<void*>(1));
  step(1);
  const std::string list_services("\x3a\x01*", 3);  // field 7 list_services = "*"
  grpc::Slice slice(list_services);
  grpc::ByteBuffer request(&slice, 1), response;
  call->Write(request, reinterpret_cast<void*>(2));
  step(2);
  call->WritesDone(reinterpret_cast<void*>(3));
  step(3);
  answer->clear();
  call->Read(&response, reinterpret_cast<void*>(4));
  if (step(4)) {
    std::vector<grpc::Slice> slices;
    if (response.Dump(&slices).ok()) {
      for (const auto& s : slices)
        answer->append(reinterpret_cast<const char*>(s.begin()), s.size());
    }
  }
  grpc::Status status;
  call->Finish(&status, reinterpret_cast<void*>(5));
  step(5);
  cq.Shutdown();
  while (cq.Next(&tag, &ok)) {
  }
  return status;
}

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
  stream->Update(Eigen::Vector3d(3, 0, 1), 0);
  EXPECT_FALSE(stream->silhouette().empty());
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

TEST_F(SecurityTest, TokensGrantTheirRolesAndNothingMore) {
  TempDir dir("tokens");
  const std::string tokens = WriteTokens(dir.path() + "/tokens", AllTokens());
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log", {"--auth-tokens", tokens});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  const Points points = SmallTorus(600, 2);
  const Eigen::Vector3d eye(3, 0, 1);

  Client anonymous(server.target());
  EXPECT_EQ(CodeOf([&] { anonymous.ListDatasets(); }), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(CodeOf([&] { anonymous.Ingest("x", points); }), grpc::StatusCode::UNAUTHENTICATED);
  Client forged(server.target(), WithToken("read-token-0123456789abcdeX"));
  EXPECT_EQ(CodeOf([&] { forged.ListDatasets(); }), grpc::StatusCode::UNAUTHENTICATED);

  Client reader(server.target(), WithToken(kReadToken));
  Client writer(server.target(), WithToken(kWriteToken));
  Client admin(server.target(), WithToken(kAdminToken));
  EXPECT_EQ(CodeOf([&] { reader.Ingest("torus", points); }), grpc::StatusCode::PERMISSION_DENIED);
  IngestReady(writer, "torus", points);
  // Every read call works with the read token, and is refused without one.
  EXPECT_EQ(reader.ListDatasets().size(), 1u);
  EXPECT_EQ(reader.GetDataset("torus").state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(reader.Watch("torus").state(), v1::DATASET_STATE_READY);
  EXPECT_EQ(reader.Export("torus", false).points.size(), points.size());
  const auto silhouette = reader.GetSilhouette("torus", eye);
  EXPECT_FALSE(silhouette.empty());
  auto stream = reader.OpenViewStream("torus");
  stream->Update(eye, 0);
  EXPECT_EQ(stream->silhouette(), silhouette);
  stream->Close();
  EXPECT_EQ(CodeOf([&] { anonymous.GetDataset("torus"); }), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(CodeOf([&] { anonymous.Watch("torus"); }), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(CodeOf([&] { anonymous.Export("torus", false); }), grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(CodeOf([&] { anonymous.GetSilhouette("torus", eye); }),
            grpc::StatusCode::UNAUTHENTICATED);
  EXPECT_EQ(CodeOf([&] { anonymous.OpenViewStream("torus")->Update(eye, 0); }),
            grpc::StatusCode::UNAUTHENTICATED);
  // Deleting needs admin.
  EXPECT_EQ(CodeOf([&] { reader.DeleteDataset("torus"); }), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(CodeOf([&] { writer.DeleteDataset("torus"); }), grpc::StatusCode::PERMISSION_DENIED);
  EXPECT_EQ(reader.ListDatasets().size(), 1u);
  admin.DeleteDataset("torus");
  EXPECT_EQ(reader.ListDatasets().size(), 0u);

  // Health stays open.
  bool serving = false;
  EXPECT_TRUE(HealthCheck(server.target(), "ptsil.v1.Silhouettes", &serving).ok());
  EXPECT_TRUE(serving);

  // The CLI: --token-file and $PTSIL_TOKEN; the denial names the role.
  const std::string token_file =
      WriteTokens(dir.path() + "/my.token", std::string(kReadToken) + "\n");
  CliRun cli = RunClientBinary(server.target(), "--token-file " + token_file + " list", dir.path());
  EXPECT_EQ(cli.status, 0) << cli.err;
  cli = RunClientBinary(server.target(), "--token-file " + token_file + " delete x", dir.path());
  EXPECT_EQ(cli.status, 1);
  EXPECT_NE(
      cli.err.find("PERMISSION_DENIED: DeleteDataset needs role admin; this token has role read"),
      std::string::npos)
      << cli.err;
  ::setenv("PTSIL_TOKEN", kReadToken, 1);
  cli = RunClientBinary(server.target(), "list", dir.path());
  ::unsetenv("PTSIL_TOKEN");
  EXPECT_EQ(cli.status, 0) << cli.err;
  cli = RunClientBinary(server.target(), "list", dir.path());
  EXPECT_EQ(cli.status, 1);
  EXPECT_NE(cli.err.find("UNAUTHENTICATED"), std::string::npos) << cli.err;
}

TEST_F(SecurityTest, SighupReloadsTokensAndKeepsThemWhenTheNewFileIsBad) {
  TempDir dir("reload");
  const std::string tokens = WriteTokens(dir.path() + "/tokens", AllTokens());
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log", {"--auth-tokens", tokens});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  Client old_reader(server.target(), WithToken(kReadToken));
  EXPECT_EQ(CodeOf([&] { old_reader.ListDatasets(); }), 0);
  auto wait_log = [&](const std::string& text, int count) {
    for (int i = 0; i < 1000; ++i) {
      const std::string log = Slurp(server.log);
      int found = 0;
      for (std::size_t at = log.find(text); at != std::string::npos; at = log.find(text, at + 1)) {
        ++found;
      }
      if (found >= count) return true;
      ::usleep(10000);
    }
    return false;
  };

  const std::string fresh = "fresh-token-0123456789abcdef";
  WriteTokens(tokens, "read " + fresh + "\n");
  ASSERT_EQ(::kill(server.pid, SIGHUP), 0);
  ASSERT_TRUE(wait_log("auth tokens reloaded", 1)) << Slurp(server.log);
  Client new_reader(server.target(), WithToken(fresh));
  EXPECT_EQ(CodeOf([&] { new_reader.ListDatasets(); }), 0);
  EXPECT_EQ(CodeOf([&] { old_reader.ListDatasets(); }), grpc::StatusCode::UNAUTHENTICATED);

  // A file that became world-readable, or malformed, is refused and the tokens stay.
  ::chmod(tokens.c_str(), 0644);
  ASSERT_EQ(::kill(server.pid, SIGHUP), 0);
  ASSERT_TRUE(wait_log("keeping the 1 token(s) in force", 1)) << Slurp(server.log);
  EXPECT_NE(Slurp(server.log).find("chmod 600"), std::string::npos);
  WriteTokens(tokens, "reader " + fresh + "\n");
  ASSERT_EQ(::kill(server.pid, SIGHUP), 0);
  ASSERT_TRUE(wait_log("keeping the 1 token(s) in force", 2)) << Slurp(server.log);
  EXPECT_NE(Slurp(server.log).find("line 1: unknown role 'reader'"), std::string::npos);
  EXPECT_EQ(CodeOf([&] { new_reader.ListDatasets(); }), 0);
  EXPECT_EQ(::kill(server.pid, SIGTERM), 0);
  EXPECT_EQ(server.ExitStatus(20), 0);
}

TEST_F(SecurityTest, UnsafeOrMalformedTokenFilesStopTheServerAtStart) {
  TempDir dir("badtokens");
  const struct {
    std::string text;
    mode_t mode;
    const char* says;
  } cases[] = {
      {AllTokens(), 0644, "accessible by group or others (mode 0644)"},
      {AllTokens(), 0640, "chmod 600"},
      {"read short\n", 0600, "line 1: the token has 5 characters, at least 16"},
      {"# nothing\n", 0600, "holds no token"},
      {std::string("read ") + kReadToken + "\nadmin " + kReadToken + "\n", 0600,
       "line 2: the same token as line 1"},
      {std::string("read ") + kReadToken + " extra\n", 0600, "line 1: expected 'ROLE TOKEN'"},
  };
  for (const auto& c : cases) {
    const std::string tokens = WriteTokens(dir.path() + "/tokens", c.text, c.mode);
    ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                         {"--auth-tokens", tokens});
    EXPECT_EQ(server.ExitStatus(20), 1) << c.says;
    EXPECT_NE(Slurp(server.log).find(c.says), std::string::npos) << Slurp(server.log);
    EXPECT_EQ(Slurp(server.log).find("listening on"), std::string::npos);
  }
}

TEST_F(SecurityTest, NonLoopbackListenNeedsTlsAndTokensOrInsecure) {
  TempDir dir("exposure");
  const std::string tokens = WriteTokens(dir.path() + "/tokens", AllTokens());
  const std::vector<std::string> tls = {"--tls-cert", Cert("server.crt"), "--tls-key",
                                        Cert("server.key")};
  std::vector<std::string> tls_only = {"--listen", "0.0.0.0:0"};
  tls_only.insert(tls_only.end(), tls.begin(), tls.end());
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"--listen", "0.0.0.0:0"},
           {"--listen", "[::]:0", "--auth-tokens", tokens},
           tls_only,
       }) {
    ServerProcess server(dir.path() + "/data", dir.path() + "/server.log", args);
    EXPECT_EQ(server.ExitStatus(20), 1) << args[1];
    const std::string log = Slurp(server.log);
    EXPECT_NE(log.find("refusing to listen on " + args[1] + " without TLS and tokens"),
              std::string::npos)
        << log;
    EXPECT_NE(log.find("--insecure"), std::string::npos) << log;
  }
  // With --insecure the rule lets the server go on to bind. 192.0.2.1 (TEST-NET-1) is no address
  // of this machine, so the bind itself fails: no socket is ever opened beyond loopback.
  ServerProcess insecure(dir.path() + "/data", dir.path() + "/insecure.log",
                         {"--listen", "192.0.2.1:0", "--insecure"});
  EXPECT_EQ(insecure.ExitStatus(20), 1);
  EXPECT_NE(Slurp(insecure.log).find("cannot listen on 192.0.2.1:0"), std::string::npos)
      << Slurp(insecure.log);
  EXPECT_NE(Slurp(insecure.log).find("--insecure"), std::string::npos) << Slurp(insecure.log);
}

TEST_F(SecurityTest, ReflectionOnlyWithTheFlag) {
  TempDir dir("reflection");
  std::string answer;
  {
    ServerProcess server(dir.path() + "/data", dir.path() + "/plain.log");
    ASSERT_GT(server.port, 0) << Slurp(server.log);
    EXPECT_EQ(ListServicesByReflection(server.target(), &answer).error_code(),
              grpc::StatusCode::UNIMPLEMENTED);
  }
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log", {"--reflection"});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  EXPECT_TRUE(ListServicesByReflection(server.target(), &answer).ok());
  EXPECT_NE(answer.find("ptsil.v1.Silhouettes"), std::string::npos);
}

}  // namespace
}  // namespace ptsil::testing
