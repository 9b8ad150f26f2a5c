// The thresholds of issue 10 on the 23 real meshes (deploy/fetch-meshes.sh), clouds A and B, with
// default parameters: one test per mesh and cloud, so that a failure names them, and one test per
// cloud for the means. Registered with ctest (label `meshes`) only when PTSIL_MESH_TESTS is ON.
//
//   (a) boundary: on a closed mesh at most 1 % of the points flagged; with a boundary, missed
//       ≤ 5 % and extra ≤ 10 % of the true boundary points;
//   (b) silhouettes: SGS F1 (exact and tolerant) ≥ naive − 0.01 on every mesh, and the mean over
//       the meshes ≥ the naive mean + 0.05;
//   (c) smooth normals: median error ≤ PCA's on every mesh;
//   (d) features: ROC AUC ≥ PCA surface variation's on every mesh with sharp points, mean ≥ 0.9.
//
// The meshes are read from $PTSIL_MESH_DIR, else <repo>/build/meshes; a missing mesh fails.

#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>
#include <mutex>
#include <ostream>
#include <string>
#include <tuple>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "mesh_quality.h"
#include "ptsil/jet_smoothing.h"

#ifndef PTSIL_DEFAULT_MESH_DIR
#define PTSIL_DEFAULT_MESH_DIR "build/meshes"
#endif

namespace ptsil::quality {
namespace {

constexpr double kClosedExtraPercent = 1;  // (a), % of all points
constexpr double kMissedPercent = 5;       // (a), % of true boundary points
constexpr double kExtraPercent = 10;       // (a), % of true boundary points
constexpr double kF1Slack = 0.01;          // (b) per mesh
constexpr double kMeanF1Gain = 0.05;       // (b) mean
constexpr double kMeanAuc = 0.9;           // (d) mean
constexpr double kScanNoise = 0.1;         // RealMeshNoise: × spacing, along the normals

// The measurement of one mesh and cloud, computed once per process; fails the calling test (and
// returns null) when the mesh is missing or cannot be measured. `noise` and `jet_smoothing` as in
// HarnessOptions (the thresholds take neither).
const CloudQuality* Measure(const std::string& mesh, CloudKind kind, double noise = 0,
                            int jet_smoothing = 0) {
  static std::mutex mutex;
  static std::map<std::tuple<std::string, CloudKind, double, int>, CloudQuality> cache;
  const std::lock_guard<std::mutex> lock(mutex);
  const auto key = std::make_tuple(mesh, kind, noise, jet_smoothing);
  auto it = cache.find(key);
  if (it != cache.end()) return &it->second;
  const std::string path = MeshPath(MeshDir(PTSIL_DEFAULT_MESH_DIR), mesh);
  if (!std::filesystem::is_regular_file(path)) {
    ADD_FAILURE() << path << " is missing: run `bash deploy/fetch-meshes.sh [DIR]` (as root; DIR "
                  << "defaults to $PTSIL_MESH_DIR or <repo>/build/meshes) and set PTSIL_MESH_DIR "
                  << "to DIR";
    return nullptr;
  }
  try {
    HarnessOptions options;
    options.threads = 2;
    options.noise = noise;
    options.jet_smoothing = jet_smoothing;
    MeshQuality q = MeasureMesh(path, {kind}, options);
    return &cache.emplace(key, q.clouds.at(0)).first->second;
  } catch (const std::exception& e) {
    ADD_FAILURE() << path << ": " << e.what();
    return nullptr;
  }
}

struct Case {
  std::string mesh;
  CloudKind kind;
};

void PrintTo(const Case& c, std::ostream* out) {
  *out << c.mesh << ", cloud " << CloudName(c.kind);
}

std::vector<Case> AllCases() {
  std::vector<Case> cases;
  for (const std::string& mesh : RealMeshNames()) {
    for (CloudKind kind : {CloudKind::kVertices, CloudKind::kResampled})
      cases.push_back({mesh, kind});
  }
  return cases;
}

std::string CaseName(const ::testing::TestParamInfo<Case>& info) {
  std::string name = info.param.mesh + "_" + CloudName(info.param.kind);
  for (char& c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return name;
}

class RealMesh : public ::testing::TestWithParam<Case> {};

TEST_P(RealMesh, MeetsTheThresholds) {
  const CloudQuality* q = Measure(GetParam().mesh, GetParam().kind);
  if (q == nullptr) return;
  const BoundaryScore& b = q->boundary;
  if (q->true_boundary == 0) {
    EXPECT_LE(100.0 * b.extra / q->points, kClosedExtraPercent)
        << "(a) closed mesh: " << b.extra << " of " << q->points << " points flagged as boundary";
  } else {
    EXPECT_LE(b.MissedPercent(), kMissedPercent)
        << "(a) " << b.missed << " of " << b.truth << " true boundary points missed";
    EXPECT_LE(b.ExtraPercent(), kExtraPercent)
        << "(a) " << b.extra << " extra boundary points for " << b.truth << " true ones";
  }
  EXPECT_GE(ExactPrf(q->sgs).f1, ExactPrf(q->naive).f1 - kF1Slack) << "(b) exact F1, SGS vs naive";
  EXPECT_GE(TolerantPrf(q->sgs).f1, TolerantPrf(q->naive).f1 - kF1Slack)
      << "(b) tolerant F1, SGS vs naive";
  EXPECT_LE(q->normal_sgs, q->normal_pca) << "(c) median smooth normal error (°), SGS vs PCA";
  if (q->true_crease > 0) {
    EXPECT_GE(q->auc_sgs, q->auc_pca) << "(d) feature AUC, SGS weights vs PCA surface variation";
  }
}

INSTANTIATE_TEST_SUITE_P(Meshes, RealMesh, ::testing::ValuesIn(AllCases()), CaseName);

}  // namespace

void PrintTo(CloudKind kind, std::ostream* out) { *out << "cloud " << CloudName(kind); }

namespace {

class RealMeshMeans : public ::testing::TestWithParam<CloudKind> {};

TEST_P(RealMeshMeans, BeatNaiveAndSeparateFeatures) {
  double sgs_exact = 0, sgs_tolerant = 0, naive_exact = 0, naive_tolerant = 0, auc = 0;
  std::size_t meshes = 0, with_features = 0;
  for (const std::string& mesh : RealMeshNames()) {
    const CloudQuality* q = Measure(mesh, GetParam());
    if (q == nullptr) continue;
    ++meshes;
    sgs_exact += ExactPrf(q->sgs).f1;
    sgs_tolerant += TolerantPrf(q->sgs).f1;
    naive_exact += ExactPrf(q->naive).f1;
    naive_tolerant += TolerantPrf(q->naive).f1;
    if (q->true_crease > 0) {
      auc += q->auc_sgs;
      ++with_features;
    }
  }
  ASSERT_EQ(meshes, RealMeshNames().size());
  const double n = static_cast<double>(meshes);
  EXPECT_GE(sgs_exact / n, naive_exact / n + kMeanF1Gain) << "(b) mean exact F1, SGS vs naive";
  EXPECT_GE(sgs_tolerant / n, naive_tolerant / n + kMeanF1Gain)
      << "(b) mean tolerant F1, SGS vs naive";
  ASSERT_GT(with_features, 0u);
  EXPECT_GE(auc / static_cast<double>(with_features), kMeanAuc)
      << "(d) mean feature AUC over the " << with_features << " meshes with sharp points";
}

// Noisy scans (cloud B + 0.1 × spacing of noise): denoised with JetSmooth's defaults, SGS gains
// on both F1s and beats PCA thresholding at its best t, which it does not on the raw noisy cloud
// (tolerant F1). Not one of the thresholds: the evidence for the opt-in denoising.
TEST(RealMeshNoise, JetSmoothingRestoresSgsOnNoisyScans) {
  const int rounds = JetSmoothingOptions{}.iterations;
  double raw_exact = 0, raw_tolerant = 0, exact = 0, tolerant = 0, thr_exact = 0, thr_tolerant = 0;
  std::size_t meshes = 0;
  for (const std::string& mesh : RealMeshNames()) {
    const CloudQuality* raw = Measure(mesh, CloudKind::kResampled, kScanNoise);
    const CloudQuality* smoothed = Measure(mesh, CloudKind::kResampled, kScanNoise, rounds);
    if (raw == nullptr || smoothed == nullptr) continue;
    ++meshes;
    raw_exact += ExactPrf(raw->sgs).f1;
    raw_tolerant += TolerantPrf(raw->sgs).f1;
    exact += ExactPrf(smoothed->sgs).f1;
    tolerant += TolerantPrf(smoothed->sgs).f1;
    thr_exact += ExactPrf(smoothed->threshold).f1;
    thr_tolerant += TolerantPrf(smoothed->threshold).f1;
  }
  ASSERT_EQ(meshes, RealMeshNames().size());
  EXPECT_GT(exact, raw_exact) << "mean exact F1, smoothed vs raw";
  EXPECT_GT(tolerant, raw_tolerant) << "mean tolerant F1, smoothed vs raw";
  EXPECT_GT(exact, thr_exact) << "mean exact F1, SGS vs PCA thresholding, both smoothed";
  EXPECT_GT(tolerant, thr_tolerant) << "mean tolerant F1, SGS vs PCA thresholding, both smoothed";
}

INSTANTIATE_TEST_SUITE_P(Meshes, RealMeshMeans,
                         ::testing::Values(CloudKind::kVertices, CloudKind::kResampled),
                         [](const ::testing::TestParamInfo<CloudKind>& info) {
                           return std::string(CloudName(info.param));
                         });

}  // namespace
}  // namespace ptsil::quality
