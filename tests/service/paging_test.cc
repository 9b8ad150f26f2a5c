// GetSilhouette answers in pages, through the real ptsil-server binary on 127.0.0.1 with a small
// page size (--silhouette-page 1000): a plain gRPC stub with the default 4 MiB receive limit
// follows `more` from page to page, and the joined pages are exactly the silhouette and arcs a
// local engine computes; the ptsil client does the same in one call.

#include <grpcpp/grpcpp.h>

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

TEST(PagingTest, PagesJoinIntoTheWholeSilhouetteAndArcs) {
  TempDir dir("paging");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log",
                       {"--silhouette-page", "1000"});
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  const Points points = FibonacciSphere(20000);
  Client client(server.target());
  IngestReady(client, "sphere", points);
  const Eigen::Vector3d eye(2.5, 1, 0.5);
  const auto truth = LocalEngine(points);
  const std::vector<PointId> ids = truth->Threshold(eye, 0.9);  // a wide band
  const std::vector<Arc> arcs = truth->ConsensusArcs(ids, eye, BoundaryMode::kNone);
  ASSERT_GT(ids.size(), 10000u) << "many pages";
  ASSERT_GT(arcs.size(), 200u);

  // A plain stub, default channel arguments.
  auto stub = v1::Silhouettes::NewStub(
      grpc::CreateChannel(server.target(), grpc::InsecureChannelCredentials()));
  v1::GetSilhouetteRequest request;
  request.set_dataset("sphere");
  *request.mutable_eye() = [&] {
    v1::Vec3 v;
    v.set_x(eye.x());
    v.set_y(eye.y());
    v.set_z(eye.z());
    return v;
  }();
  request.set_method(v1::METHOD_THRESHOLD);
  request.set_threshold(0.9);
  request.set_arcs(true);
  // The server's page size (page_ids 0), then a smaller one that pages the arcs too.
  for (const std::uint32_t page_ids : {0u, 200u}) {
    const std::size_t max_ids = page_ids ? page_ids : 1000;
    request.set_page_ids(page_ids);
    std::vector<PointId> got_ids;
    std::vector<Arc> got_arcs;
    std::size_t pages = 0;
    for (bool more = true; more; ++pages) {
      ASSERT_LT(pages, 200u);
      request.set_ids_offset(static_cast<std::uint32_t>(got_ids.size()));
      request.set_arcs_offset(static_cast<std::uint32_t>(got_arcs.size()));
      grpc::ClientContext context;
      v1::GetSilhouetteResponse page;
      ASSERT_TRUE(stub->GetSilhouette(&context, request, &page).ok());
      EXPECT_LE(static_cast<std::size_t>(page.silhouette_size()), max_ids);
      EXPECT_LE(static_cast<std::size_t>(page.arcs_size()), max_ids) << "half as many pairs";
      EXPECT_EQ(page.total_ids(), ids.size());
      EXPECT_EQ(page.total_arcs(), arcs.size());
      got_ids.insert(got_ids.end(), page.silhouette().begin(), page.silhouette().end());
      for (int i = 0; i + 1 < page.arcs_size(); i += 2) {
        got_arcs.push_back({page.arcs(i), page.arcs(i + 1)});
      }
      more = page.more();
    }
    EXPECT_EQ(pages, std::max((ids.size() + max_ids - 1) / max_ids,
                              (arcs.size() + max_ids / 2 - 1) / (max_ids / 2)))
        << page_ids;
    EXPECT_EQ(got_ids, ids) << page_ids;
    EXPECT_EQ(got_arcs, arcs) << page_ids;
  }

  // Past the end: an empty last page. Above the server's page size: INVALID_ARGUMENT.
  {
    request.set_page_ids(0);
    request.set_ids_offset(static_cast<std::uint32_t>(ids.size() + 5));
    request.set_arcs_offset(static_cast<std::uint32_t>(arcs.size()));
    grpc::ClientContext context;
    v1::GetSilhouetteResponse page;
    ASSERT_TRUE(stub->GetSilhouette(&context, request, &page).ok());
    EXPECT_EQ(page.silhouette_size(), 0);
    EXPECT_FALSE(page.more());
  }
  {
    request.set_page_ids(1001);
    grpc::ClientContext context;
    v1::GetSilhouetteResponse page;
    const grpc::Status s = stub->GetSilhouette(&context, request, &page);
    EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(s.error_message().find("--silhouette-page"), std::string::npos) << s.error_message();
  }

  // The library joins the pages itself.
  ViewOptions options;
  options.method = SilhouetteMethod::kThreshold;
  options.threshold = 0.9;
  std::vector<Arc> lib_arcs;
  EXPECT_EQ(client.GetSilhouette("sphere", eye, options, &lib_arcs), ids);
  EXPECT_EQ(lib_arcs, arcs);
}

}  // namespace
}  // namespace ptsil::testing
