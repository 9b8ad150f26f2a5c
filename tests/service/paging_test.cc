// GetSilhouette answers in pages, through the real ptsil-server binary on 127.0.0.1 with a small
// page size (--silhouette-page 1000): a plain gRPC stub with the default 4 MiB receive limit
// follows `more` from page to page, and the joined pages are exactly the silhouette and arcs a
// local engine computes; the ptsil client does the same in one call, and so does the ptsil-client
// binary. At the default page size, an answer of over 1.4·10^6 ids (over 4 MiB whole) arrives in
// pages a default client accepts, joined by the library, equal to the points' brute force.

#include <fstream>
#include <sstream>

#include <grpcpp/grpcpp.h>

#include "ptsil/threshold.h"

#include "process_util.h"
#include "service_test_util.h"

namespace ptsil::testing {
namespace {

v1::Vec3 ToVec3(const Eigen::Vector3d& e) {
  v1::Vec3 v;
  v.set_x(e.x());
  v.set_y(e.y());
  v.set_z(e.z());
  return v;
}

// The silhouette arcs (black edges) of a `ptsil-client export --lines FILE.ply`, sorted.
std::vector<Arc> SilhouetteEdges(const std::string& path) {
  std::ifstream in(path);
  std::string line;
  std::size_t vertices = 0;
  while (std::getline(in, line) && line != "end_header") {
    std::istringstream words(line);
    std::string a, b;
    words >> a >> b;
    if (a == "element" && b == "vertex") words >> vertices;
  }
  for (std::size_t i = 0; i < vertices; ++i) std::getline(in, line);
  std::vector<Arc> arcs;
  PointId p = 0, q = 0;
  int r = 0, g = 0, b = 0;
  while (in >> p >> q >> r >> g >> b) {
    if (r == 0 && g == 0 && b == 0) arcs.push_back({std::min(p, q), std::max(p, q)});
  }
  std::sort(arcs.begin(), arcs.end());
  return arcs;
}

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
  *request.mutable_eye() = ToVec3(eye);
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

  // So does the CLI: `export --lines --view` writes the SGS consensus arcs, here on a server that
  // pages them 50 at a time, equal to those of the brute-force silhouette.
  const std::vector<PointId> sgs = truth->BruteForce(eye);
  const std::vector<Arc> sgs_arcs = truth->ConsensusArcs(sgs, eye, BoundaryMode::kNone);
  ASSERT_GT(sgs_arcs.size(), 200u) << "several pages of arcs";
  ServerProcess small_pages(dir.path() + "/data2", dir.path() + "/server2.log",
                            {"--silhouette-page", "100"});
  ASSERT_GT(small_pages.port, 0) << Slurp(small_pages.log);
  Client client2(small_pages.target());
  IngestReady(client2, "sphere", points);
  const std::string lines = dir.path() + "/lines.ply";
  const CliRun run = RunClientBinary(
      small_pages.target(), "export sphere --lines " + lines + " --view \"2.5 1 0.5\"", dir.path());
  ASSERT_EQ(run.status, 0) << run.err;
  EXPECT_NE(run.out.find("(" + std::to_string(sgs_arcs.size()) + " silhouette"), std::string::npos)
      << run.out;
  EXPECT_EQ(SilhouetteEdges(lines), sgs_arcs);
}

// The default page size on an answer a default client could not take whole: the normal
// thresholding band of a 1.5·10^6-point sphere holds over 1.4·10^6 ids, over 4 MiB of varints.
// A plain stub (default 4 MiB receive limit) gets it in pages under that limit; the pages join
// into exactly the points whose exported normals pass IsThresholdSilhouette; the library joins
// them too.
TEST(PagingTest, DefaultPagesKeepALargeAnswerUnderTheDefaultClientLimit) {
  TempDir dir("paging-large");
  ServerProcess server(dir.path() + "/data", dir.path() + "/server.log");
  ASSERT_GT(server.port, 0) << Slurp(server.log);
  const Points points = FibonacciSphere(1500000);
  Client client(server.target());
  IngestReady(client, "big", points);
  const Eigen::Vector3d eye(30, 10, 5);
  const double t = 0.99;

  // The truth, point by point, from the exported normals.
  const ExportedDataset exported = client.Export("big", false);
  ASSERT_EQ(exported.points.size(), points.size());
  std::vector<PointId> truth;
  for (PointId i = 0; i < points.size(); ++i) {
    if (exported.umbrellas.umbrella_count[i] > 0 &&
        IsThresholdSilhouette(points[i], exported.umbrellas.normals[i], eye, t)) {
      truth.push_back(i);
    }
  }
  ASSERT_GT(truth.size(), 1400000u);

  auto stub = v1::Silhouettes::NewStub(
      grpc::CreateChannel(server.target(), grpc::InsecureChannelCredentials()));
  v1::GetSilhouetteRequest request;
  request.set_dataset("big");
  *request.mutable_eye() = ToVec3(eye);
  request.set_method(v1::METHOD_THRESHOLD);
  request.set_threshold(t);
  std::vector<PointId> got;
  std::size_t pages = 0, whole_bytes = 0;
  for (bool more = true; more; ++pages) {
    ASSERT_LT(pages, 10u);
    request.set_ids_offset(static_cast<std::uint32_t>(got.size()));
    grpc::ClientContext context;
    v1::GetSilhouetteResponse page;
    const grpc::Status status = stub->GetSilhouette(&context, request, &page);
    ASSERT_TRUE(status.ok()) << status.error_message();
    EXPECT_LE(page.silhouette_size(), 400000);
    EXPECT_LT(page.ByteSizeLong(), 4u << 20);
    EXPECT_EQ(page.total_ids(), truth.size());
    whole_bytes += page.ByteSizeLong();
    got.insert(got.end(), page.silhouette().begin(), page.silhouette().end());
    more = page.more();
  }
  EXPECT_EQ(pages, (truth.size() + 399999) / 400000);
  EXPECT_GT(whole_bytes, std::size_t{4} << 20) << "one answer would pass the default limit";
  EXPECT_EQ(got, truth);

  ViewOptions options;
  options.method = SilhouetteMethod::kThreshold;
  options.threshold = t;
  EXPECT_EQ(client.GetSilhouette("big", eye, options), truth);
}

}  // namespace
}  // namespace ptsil::testing
