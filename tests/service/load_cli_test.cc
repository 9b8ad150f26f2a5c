// `ptsil-client load` (the real binary): against an in-process server it sends at the asked rate,
// every stream's set matches GetSilhouette, churn replaces streams, bad flags are usage errors;
// against a deliberately wrong server its check fails, so `verified` is not a constant.

#include <fstream>

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

CliRun RunClient(const std::string& server, const std::string& args, const TempDir& dir) {
  return RunClientBinary(server, args, dir.path());
}

// The value after "key": in a one-line JSON object (numbers, true/false, or a {...} object).
std::string JsonValue(const std::string& json, const std::string& key) {
  const std::string tag = "\"" + key + "\": ";
  const std::size_t at = json.find(tag);
  if (at == std::string::npos) {
    ADD_FAILURE() << "no key " << key << " in " << json;
    return "";
  }
  const std::size_t begin = at + tag.size();
  const std::size_t end =
      json[begin] == '{' ? json.find('}', begin) + 1 : json.find_first_of(",}", begin);
  return json.substr(begin, end - begin);
}

double JsonNumber(const std::string& json, const std::string& key) {
  const std::string v = JsonValue(json, key);
  return v.empty() ? -1 : std::stod(v);
}

class LoadCliTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = std::make_unique<TempDir>("load");
    files_ = std::make_unique<TempDir>("load_files");
    server_ = std::make_unique<TestServer>(TestOptions(dir_->path()));
    IngestReady(*server_->client, "t", SmallTorus(3000, 5));
  }
  CliRun Load(const std::string& args) {
    return RunClient(server_->target, "load --dataset t " + args, *files_);
  }
  std::unique_ptr<TempDir> dir_, files_;
  std::unique_ptr<TestServer> server_;
};

TEST_F(LoadCliTest, JsonReportAtTheAskedRateAndVerified) {
  const CliRun r = Load("--viewers 6 --channels 2 --rate 40 --duration 1.5 --json");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  const std::string& j = r.out;
  ASSERT_EQ(std::count(j.begin(), j.end(), '\n'), 1) << "one JSON object: " << j;
  for (const char* key : {"viewers", "rate_hz", "duration_s", "answered", "achieved_hz", "p50_ms",
                          "p95_ms", "p99_ms", "max_ms", "coalesced", "errors", "verified"}) {
    EXPECT_FALSE(JsonValue(j, key).empty()) << key;
  }
  EXPECT_EQ(JsonNumber(j, "viewers"), 6);
  EXPECT_EQ(JsonNumber(j, "rate_hz"), 40);
  EXPECT_EQ(JsonValue(j, "errors"), "{}");
  EXPECT_EQ(JsonValue(j, "verified"), "true");
  EXPECT_EQ(JsonNumber(j, "streams"), 6);
  EXPECT_EQ(JsonNumber(j, "verified_streams"), 6);
  const double duration = JsonNumber(j, "duration_s");
  EXPECT_GE(duration, 1.5);  // the sending time as measured: never short, late only by a wake-up
  EXPECT_LT(duration, 2.5);
  // 6 viewers × 40 Hz × 1.5 s = 360 views; every send is either made or counted as skipped.
  const double sent = JsonNumber(j, "sent"), skipped = JsonNumber(j, "skipped");
  EXPECT_NEAR(sent + skipped, 6 * 40 * duration, 12);
  // Each sent view is answered or coalesced into a later one, never both, never lost.
  EXPECT_EQ(JsonNumber(j, "answered") + JsonNumber(j, "coalesced"), sent);
  EXPECT_NEAR(JsonNumber(j, "achieved_hz"), JsonNumber(j, "answered") / (6 * duration), 0.01);
  const double p50 = JsonNumber(j, "p50_ms"), p95 = JsonNumber(j, "p95_ms");
  const double p99 = JsonNumber(j, "p99_ms"), max = JsonNumber(j, "max_ms");
  EXPECT_GT(p50, 0);
  EXPECT_LE(p50, p95);
  EXPECT_LE(p95, p99);
  EXPECT_LE(p99, max);
  EXPECT_GE(p50, JsonNumber(j, "server_p50_ms")) << "a round trip includes the server's compute";
}

// The deltas' size on the wire: Rice-coded ids by default, plain ones with --plain-ids; the same
// views either way, every stream verified.
TEST_F(LoadCliTest, ReportsBytesPerDeltaAndPerIdForBothEncodings) {
  const CliRun compact = Load("--viewers 2 --rate 30 --duration 1 --json");
  const CliRun plain = Load("--viewers 2 --rate 30 --duration 1 --plain-ids --json");
  ASSERT_EQ(compact.status, 0) << compact.out << compact.err;
  ASSERT_EQ(plain.status, 0) << plain.out << plain.err;
  EXPECT_EQ(JsonValue(compact.out, "compact_ids"), "true");
  EXPECT_EQ(JsonValue(plain.out, "compact_ids"), "false");
  for (const CliRun* r : {&compact, &plain}) {
    const double per_delta = JsonNumber(r->out, "bytes_per_delta");
    const double per_id = JsonNumber(r->out, "bytes_per_id");
    EXPECT_GT(per_delta, 0) << r->out;
    EXPECT_GT(per_id, 0) << r->out;
    EXPECT_NEAR(per_delta * JsonNumber(r->out, "answered"), JsonNumber(r->out, "delta_bytes"),
                1e-3 * JsonNumber(r->out, "delta_bytes") + 1);
  }
  // 3000 points: plain varints take 2 bytes for nearly every id (ids ≥ 128) plus each delta's
  // other fields; Rice-coded gaps take well under that.
  EXPECT_GT(JsonNumber(plain.out, "bytes_per_id"), 2.0) << plain.out;
  EXPECT_LT(JsonNumber(compact.out, "bytes_per_id"), JsonNumber(plain.out, "bytes_per_id"));
  const CliRun text = Load("--viewers 1 --rate 20 --duration 0.5");
  ASSERT_EQ(text.status, 0) << text.out << text.err;
  EXPECT_NE(text.out.find("bytes per id (Rice-coded ids)"), std::string::npos) << text.out;
}

TEST_F(LoadCliTest, TextReportChurnViewsFileAndThreshold) {
  // Streams replaced every 0.4 s: more streams than viewers, each checked when it closes.
  CliRun r = Load("--viewers 4 --rate 30 --duration 1.6 --churn 0.4 --json");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_GE(JsonNumber(r.out, "streams"), 4 * 3);
  EXPECT_EQ(JsonNumber(r.out, "verified_streams"), JsonNumber(r.out, "streams"));

  const std::string views = files_->path() + "/views.txt";
  std::ofstream(views) << "# three eyes\n3 0 0\n0 3 0.5 0 0 0\n\n-3 0.2 1\n";
  r = Load("--viewers 3 --rate 20 --duration 1 --views " + views +
           " --method threshold --threshold 0.2");
  ASSERT_EQ(r.status, 0) << r.out << r.err;
  EXPECT_NE(r.out.find("3 viewers"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("3 opened, 3 verified"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("result      verified"), std::string::npos) << r.out;
}

TEST_F(LoadCliTest, UsageAndServerErrors) {
  for (const char* bad : {"--viewers 0", "--viewers 2.5", "--rate 0", "--rate fast",
                          "--duration -1", "--viewers 2 --channels 3", "--method magic",
                          "--threshold 1.5", "--churn -2", "--bogus", "extra"}) {
    const CliRun r = Load(bad);
    EXPECT_EQ(r.status, 2) << bad << ": " << r.err;
    EXPECT_NE(r.err.find("ptsil-client: "), std::string::npos) << bad;
  }
  CliRun r = RunClient(server_->target, "load --dataset nope --duration 1", *files_);
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("NOT_FOUND"), std::string::npos) << r.err;
  r = Load("--views " + files_->path() + "/missing.txt");
  EXPECT_EQ(r.status, 1);
  EXPECT_NE(r.err.find("missing.txt"), std::string::npos) << r.err;
}

// A server whose deltas are wrong in a chosen way, and whose GetSilhouette says the set is {}.
class WrongServer final : public v1::Silhouettes::Service {
 public:
  enum class Fault { kExtraId, kWrongSize };
  explicit WrongServer(Fault fault) : fault_(fault) {}

  grpc::Status GetDataset(grpc::ServerContext*, const v1::GetDatasetRequest* request,
                          v1::Dataset* response) override {
    response->set_name(request->name());
    response->set_state(v1::DATASET_STATE_READY);
    response->mutable_stats()->mutable_bounds_max()->set_x(1);
    return grpc::Status::OK;
  }
  grpc::Status GetSilhouette(grpc::ServerContext*, const v1::GetSilhouetteRequest*,
                             v1::GetSilhouetteResponse*) override {
    return grpc::Status::OK;
  }
  grpc::Status StreamSilhouettes(
      grpc::ServerContext*,
      grpc::ServerReaderWriter<v1::SilhouetteDelta, v1::ViewRequest>* stream) override {
    v1::ViewRequest view;
    for (bool first = true; stream->Read(&view); first = false) {
      v1::SilhouetteDelta delta;
      delta.set_seq(view.seq());
      if (first) delta.add_added(7);  // kExtraId: a consistent delta, but 7 is not silhouette
      delta.set_size(fault_ == Fault::kWrongSize ? 2 : 1);
      if (!stream->Write(delta)) break;
    }
    return grpc::Status::OK;
  }

 private:
  Fault fault_;
};

TEST(LoadCheckTest, WrongDeltasAreCaught) {
  for (const auto fault : {WrongServer::Fault::kExtraId, WrongServer::Fault::kWrongSize}) {
    WrongServer service(fault);
    int port = 0;
    grpc::ServerBuilder builder;
    builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
    builder.RegisterService(&service);
    const std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
    ASSERT_GT(port, 0);
    TempDir files("load_wrong");
    const CliRun r =
        RunClient("127.0.0.1:" + std::to_string(port),
                  "load --dataset x --viewers 2 --rate 20 --duration 0.5 --json", files);
    EXPECT_EQ(r.status, 1) << r.out << r.err;
    EXPECT_EQ(JsonValue(r.out, "verified"), "false") << r.out;
    // A stream whose delta does not apply is cancelled and replaced: all of them mismatch.
    EXPECT_GE(JsonNumber(r.out, "mismatched_streams"), 2) << r.out;
    EXPECT_EQ(JsonNumber(r.out, "mismatched_streams"), JsonNumber(r.out, "streams")) << r.out;
    EXPECT_EQ(JsonNumber(r.out, "verified_streams"), 0) << r.out;
    server->Shutdown();
  }
}

}  // namespace
}  // namespace ptsil::testing
