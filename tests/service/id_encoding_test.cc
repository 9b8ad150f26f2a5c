// The two id encodings of SilhouetteDelta through a real server on 127.0.0.1: a client that asks
// for nothing gets the plain repeated fields, one that asks for ID_ENCODING_RICE gets the bytes
// fields, either can switch within a stream without a resync, and both reproduce brute force at
// every view; an unknown encoding is INVALID_ARGUMENT naming the field.

#include <grpcpp/grpcpp.h>

#include "ptsil/id_codec.h"
#include "ptsil/v1/ptsil.grpc.pb.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

class IdEncodingTest : public ServerWithTruthTest<IdEncodingTest> {
 public:
  static Points MakePoints() { return SmallTorus(3000, 9); }
  static const char* DirName() { return "id_encoding"; }
};

bool HasPlain(const v1::SilhouetteDelta& d) {
  return !d.added().empty() || !d.removed().empty() || !d.arcs_added().empty() ||
         !d.arcs_removed().empty();
}
bool HasRice(const v1::SilhouetteDelta& d) {
  return !d.added_rice().empty() || !d.removed_rice().empty() || !d.arcs_added_rice().empty() ||
         !d.arcs_removed_rice().empty();
}

TEST_F(IdEncodingTest, BothEncodingsReproduceBruteForceAndSwitchWithoutResync) {
  IngestReady(client(), "torus", *points_);
  auto stub = Stub();
  grpc::ClientContext context;
  auto stream = stub->StreamSilhouettes(&context);
  const auto eyes = OrbitEyes(24);
  std::vector<PointId> held;
  std::vector<Arc> arcs;
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    // Plain for the first view (nothing asked), then alternating in runs of three.
    const bool rice = i > 0 && (i / 3) % 2 == 0;
    v1::ViewRequest r;
    if (i == 0) r.set_dataset("torus");
    r.set_seq(i);
    r.mutable_eye()->set_x(eyes[i].x());
    r.mutable_eye()->set_y(eyes[i].y());
    r.mutable_eye()->set_z(eyes[i].z());
    r.set_arcs(true);
    if (rice) r.set_ids(v1::ID_ENCODING_RICE);
    ASSERT_TRUE(stream->Write(r));
    v1::SilhouetteDelta d;
    ASSERT_TRUE(stream->Read(&d));
    EXPECT_EQ(d.resync(), i == 0) << "view " << i << ": the encoding is not part of the config";
    ASSERT_TRUE(
        d.added().size() + d.removed().size() + d.added_rice().size() + d.removed_rice().size() > 0)
        << "view " << i << " changed nothing: the test would not tell the encodings apart";
    EXPECT_FALSE(rice ? HasPlain(d) : HasRice(d)) << "view " << i;
    if (rice) {
      // The bytes decode on their own, by the documented layout, to sorted lists.
      std::vector<PointId> added;
      DecodeSortedIds(d.added_rice(), "added_rice", &added);
      EXPECT_TRUE(std::is_sorted(added.begin(), added.end()));
    }
    ApplyDelta(d, &held, &arcs);
    const std::vector<PointId> brute = truth().BruteForce(eyes[i]);
    EXPECT_EQ(held, brute) << "view " << i;
    EXPECT_EQ(arcs, truth().ConsensusArcs(brute, eyes[i])) << "view " << i;
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

// The same views on two streams, one per encoding: the same sets, and the Rice-coded deltas are
// smaller on the wire than the plain ones.
TEST_F(IdEncodingTest, RiceCodedDeltasAreSmallerThanPlainOnes) {
  IngestReady(client(), "torus", *points_);
  std::size_t bytes[2] = {0, 0}, ids[2] = {0, 0};
  std::vector<PointId> final_set[2];
  for (const bool compact : {false, true}) {
    ViewOptions options;
    options.compact_ids = compact;
    auto stream = client().OpenViewStream("torus", options);
    const auto eyes = OrbitEyes(40);
    for (std::size_t i = 0; i < eyes.size(); ++i) {
      const v1::SilhouetteDelta d = stream->Update(eyes[i], i);
      EXPECT_FALSE(compact ? HasPlain(d) : HasRice(d)) << "view " << i;
      bytes[compact] += d.ByteSizeLong();
      const DeltaLists lists = DecodeDelta(d);
      ids[compact] += lists.added.size() + lists.removed.size();
      EXPECT_EQ(stream->silhouette(), truth().BruteForce(eyes[i])) << "view " << i;
    }
    final_set[compact] = stream->silhouette();
    stream->Close();
  }
  EXPECT_EQ(ids[0], ids[1]);
  EXPECT_EQ(final_set[0], final_set[1]);
  EXPECT_LT(bytes[1], bytes[0]) << "plain " << bytes[0] << " B, Rice " << bytes[1] << " B";
}

TEST_F(IdEncodingTest, TheLibraryAsksForRiceByDefault) {
  IngestReady(client(), "torus", *points_);
  auto stream = client().OpenViewStream("torus");
  const v1::SilhouetteDelta d = stream->Update(OrbitEyes(4)[0], 1);
  EXPECT_TRUE(d.added().empty());
  EXPECT_FALSE(d.added_rice().empty());
  EXPECT_EQ(stream->silhouette(), truth().BruteForce(OrbitEyes(4)[0]));
  stream->Close();
}

TEST_F(IdEncodingTest, UnknownEncodingIsInvalidArgumentNamingTheField) {
  IngestReady(client(), "torus", *points_);
  auto stub = Stub();
  grpc::ClientContext context;
  auto stream = stub->StreamSilhouettes(&context);
  v1::ViewRequest r;
  r.set_dataset("torus");
  r.set_seq(3);
  r.mutable_eye()->set_x(3);
  r.set_ids(static_cast<v1::IdEncoding>(7));
  stream->Write(r);
  stream->WritesDone();
  v1::SilhouetteDelta d;
  while (stream->Read(&d)) {
  }
  const grpc::Status s = stream->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("'ids'"), std::string::npos) << s.error_message();
  EXPECT_NE(s.error_message().find("seq 3"), std::string::npos) << s.error_message();
}

// A delta whose Rice bytes are malformed, or that fills both kinds of field, is refused by the
// library rather than applied.
TEST(IdEncodingLibraryTest, MalformedOrMixedDeltasAreRefused) {
  std::vector<PointId> held;
  std::vector<Arc> arcs;
  v1::SilhouetteDelta bad;
  bad.set_added_rice(std::string("\x03\x01\x65", 3));  // truncated
  bad.set_size(3);
  EXPECT_EQ(CodeOf([&] { ApplyDelta(bad, &held, &arcs); }), grpc::StatusCode::INTERNAL);
  EXPECT_NE(MessageOf([&] { ApplyDelta(bad, &held, &arcs); }).find("added_rice"),
            std::string::npos);
  v1::SilhouetteDelta mixed;
  const std::vector<PointId> ids = {3, 4, 10};
  mixed.set_added_rice(EncodeSortedIds(ids.data(), ids.size()));
  mixed.add_removed(1);
  EXPECT_EQ(CodeOf([&] { ApplyDelta(mixed, &held, &arcs); }), grpc::StatusCode::INTERNAL);
  v1::SilhouetteDelta good;
  good.set_added_rice(EncodeSortedIds(ids.data(), ids.size()));
  good.set_size(3);
  EXPECT_EQ(ApplyDelta(good, &held, &arcs), 3u);
  EXPECT_EQ(held, ids);
}

}  // namespace
}  // namespace ptsil::testing
