// The per-view boundary option (BOUNDARY_NONE, _FRONT, _ALWAYS) through a real gRPC server on
// 127.0.0.1, on an open surface (a hemisphere, whose rim is a boundary), checked against the core
// engine built locally (brute force under each mode): streams that switch mode resync with the
// right set, GetSilhouette takes the mode, unknown values are refused naming the field.

#include <algorithm>
#include <iterator>

#include <grpcpp/grpcpp.h>

#include "ptsil/v1/ptsil.grpc.pb.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

constexpr BoundaryMode kModes[] = {BoundaryMode::kNone, BoundaryMode::kFrontFacing,
                                   BoundaryMode::kAlwaysOn};

class BoundaryTest : public ServerWithTruthTest<BoundaryTest> {
 public:
  static Points MakePoints() {
    SyntheticOptions o;
    o.n = 2500;
    o.seed = 5;
    return MakeShape("hemisphere", o).points;
  }
  static const char* DirName() { return "boundary"; }

 protected:
  void SetUp() override {
    ServerWithTruthTest::SetUp();
    IngestReady(client(), "half", *points_);
  }
};

v1::ViewRequest View(std::uint64_t seq, const Eigen::Vector3d& eye, BoundaryMode mode) {
  v1::ViewRequest r;
  if (seq == 0) r.set_dataset("half");
  r.set_seq(seq);
  r.mutable_eye()->set_x(eye.x());
  r.mutable_eye()->set_y(eye.y());
  r.mutable_eye()->set_z(eye.z());
  r.set_arcs(true);
  r.set_boundary(BoundaryToProto(mode));
  return r;
}

TEST_F(BoundaryTest, TheModesGiveDifferentSilhouettesOnAnOpenSurface) {
  const std::vector<PointId>& rim = truth().boundary_points();
  ASSERT_GT(rim.size(), 20u);
  for (const Eigen::Vector3d& eye : OrbitEyes(8)) {
    // Always-on is the contour generator and the whole rim, whatever the view.
    const std::vector<PointId> none = truth().BruteForce(eye);
    std::vector<PointId> none_and_rim;
    std::set_union(none.begin(), none.end(), rim.begin(), rim.end(),
                   std::back_inserter(none_and_rim));
    EXPECT_EQ(truth().BruteForce(eye, BoundaryMode::kAlwaysOn), none_and_rim);
    EXPECT_NE(none, none_and_rim);
    for (BoundaryMode mode : kModes) {
      ViewOptions o;
      o.boundary = mode;
      std::vector<Arc> arcs;
      const std::vector<PointId> s = client().GetSilhouette("half", eye, o, &arcs);
      const std::vector<PointId> brute = truth().BruteForce(eye, mode);
      EXPECT_EQ(s, brute) << static_cast<int>(mode);
      EXPECT_EQ(arcs, truth().ConsensusArcs(brute, eye, mode)) << static_cast<int>(mode);
    }
  }
}

TEST_F(BoundaryTest, StreamSwitchingTheModeResyncsWithTheRightSet) {
  auto stub = Stub();
  grpc::ClientContext context;
  auto stream = stub->StreamSilhouettes(&context);
  const std::vector<Eigen::Vector3d> eyes = OrbitEyes(24);
  std::vector<PointId> held;
  std::vector<Arc> held_arcs;
  BoundaryMode previous = BoundaryMode::kNone;
  std::size_t differs_from_none = 0;
  for (std::size_t i = 0; i < eyes.size(); ++i) {
    const BoundaryMode mode = kModes[(i / 3) % 3];  // three views per mode, then the next
    ASSERT_TRUE(stream->Write(View(i, eyes[i], mode)));
    v1::SilhouetteDelta d;
    ASSERT_TRUE(stream->Read(&d));
    EXPECT_EQ(d.seq(), i);
    EXPECT_EQ(d.resync(), i == 0 || mode != previous) << "view " << i;
    ApplyDelta(d, &held, &held_arcs);  // checks that the delta applies exactly
    const std::vector<PointId> brute = truth().BruteForce(eyes[i], mode);
    EXPECT_EQ(held, brute) << "view " << i;
    EXPECT_EQ(held_arcs, truth().ConsensusArcs(brute, eyes[i], mode)) << "view " << i;
    ViewOptions o;
    o.boundary = mode;
    EXPECT_EQ(client().GetSilhouette("half", eyes[i], o), held) << "view " << i;
    differs_from_none += held != truth().BruteForce(eyes[i]);
    previous = mode;
  }
  EXPECT_GT(differs_from_none, 8u);  // the rim really changes the answers
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

TEST_F(BoundaryTest, UnknownBoundaryValuesAreInvalidArgumentNamingTheField) {
  {
    auto stub = Stub();
    grpc::ClientContext context;
    auto stream = stub->StreamSilhouettes(&context);
    v1::ViewRequest r = View(0, Eigen::Vector3d(3, 0, 1), BoundaryMode::kNone);
    stream->Write(r);
    v1::SilhouetteDelta d;
    ASSERT_TRUE(stream->Read(&d));
    r = View(4, Eigen::Vector3d(3, 0.1, 1), BoundaryMode::kNone);
    r.set_boundary(static_cast<v1::Boundary>(7));
    stream->Write(r);
    stream->WritesDone();
    while (stream->Read(&d)) {
    }
    const grpc::Status s = stream->Finish();
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("seq 4"), std::string::npos) << s.error_message();
    EXPECT_NE(s.error_message().find("'boundary'"), std::string::npos) << s.error_message();
    EXPECT_NE(s.error_message().find("7"), std::string::npos) << s.error_message();
  }
  auto stub = Stub();
  grpc::ClientContext context;
  v1::GetSilhouetteRequest request;
  request.set_dataset("half");
  request.mutable_eye()->set_x(3);
  request.set_boundary(static_cast<v1::Boundary>(-1));
  v1::GetSilhouetteResponse response;
  const grpc::Status s = stub->GetSilhouette(&context, request, &response);
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("'boundary'"), std::string::npos) << s.error_message();
  // The server still answers good requests.
  EXPECT_EQ(client().GetSilhouette("half", Eigen::Vector3d(3, 0, 1)),
            truth().BruteForce(Eigen::Vector3d(3, 0, 1)));
}

}  // namespace
}  // namespace ptsil::testing
