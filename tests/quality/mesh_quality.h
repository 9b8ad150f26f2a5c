#pragma once

// The real-data quality harness (issue 10): on a mesh's clouds A and B (mesh_truth.h), SGS on the
// §4 umbrellas, SGS on naive umbrellas and PCA normal thresholding at its best t against the
// contour-generator truth over random eyes; boundary detection; smooth normals against PCA's;
// feature weights against PCA surface variation. Shared by ptsil-bench-meshes and the mesh tests.

#include <cstddef>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "mesh_truth.h"
#include "ptsil/knn.h"
#include "ptsil/umbrella.h"
#include "support.h"

namespace ptsil::quality {

/// Precision / recall counts of predicted against true point sets, summable over views.
struct SetCounts {
  std::size_t predicted = 0;  // predicted points
  std::size_t truth = 0;      // true points
  std::size_t hits = 0;       // exact: predicted and true
  std::size_t correct = 0;    // tolerant: predicted with a true point in its closed 1-ring
  std::size_t found = 0;      // tolerant: true with a predicted point in its closed 1-ring
  SetCounts& operator+=(const SetCounts& o);
};

/// Precision, recall and F1 in [0, 1]. With nothing predicted precision is 1 if nothing is true
/// and 0 otherwise (recall alike); F1 is 0 when precision + recall is 0.
struct Prf {
  double precision = 0, recall = 0, f1 = 0;
};
Prf ExactPrf(const SetCounts& c);     // hits / predicted, hits / truth
Prf TolerantPrf(const SetCounts& c);  // correct / predicted, found / truth

/// Compares sorted predicted ids with 0/1 truth flags; the closed 1-rings are `graph`'s.
SetCounts CompareSets(const PointGraph& graph, const std::vector<std::uint8_t>& truth,
                      const std::vector<PointId>& predicted);

/// Area under the ROC curve of `score` separating positives (nonzero) from the others, exact,
/// ties counted 1/2 (the Mann–Whitney statistic); a NaN score ranks below every other. NaN
/// without positives or without negatives.
double RocAuc(const std::vector<float>& score, const std::vector<std::uint8_t>& positive);

/// The default thresholding grid: t = 0.01, 0.02, ..., 0.50.
std::vector<double> DefaultThresholds();

/// Cloud A: the umbrellas' rings against the mesh's 1-rings (`cloud.one_ring`), summed over the
/// points; a ring vertex counts once per point whatever its umbrellas. Where a mesh neighbour is
/// lost, the step that lost it: not among the k nearest neighbours, or beyond the ω filter
/// (FilterNeighbours, onering.h) against the point's final normal, or (the rest: mesh − held −
/// not_in_knn − filtered) dropped by the rest of the construction (flips, removal, the boundary
/// tests, the later passes) or by a point without umbrella.
struct RingAgreement {
  std::size_t mesh = 0;        // mesh 1-ring vertices
  std::size_t ring = 0;        // ring vertices
  std::size_t held = 0;        // mesh 1-ring vertices the rings hold
  std::size_t equal = 0;       // points whose ring vertices are exactly their mesh 1-ring
  std::size_t not_in_knn = 0;  // lost mesh neighbours not among the k nearest
  std::size_t filtered = 0;    // lost ones the ω filter drops against the point's normal
};
/// Counts RingAgreement for `umbrellas` on `cloud` with the kNN graph and options they were built
/// with (only the first options.k neighbours count).
RingAgreement CompareRings(const CloudTruth& cloud, const KnnGraph& knn, const Umbrellas& umbrellas,
                           const UmbrellaOptions& options);

/// What MeasureCloud runs.
struct HarnessOptions {
  UmbrellaOptions umbrella;  // the SGS umbrellas; umbrella.k is also the naive and PCA k
  std::vector<double> thresholds = DefaultThresholds();  // PCA thresholding sweep
  int eyes = 16;                                         // random eyes per mesh (RandomEyes)
  int threads = 1;                                       // threads for the core calls
  // A scanner's noise: Gaussian offsets of this many spacings along the surface normal (cloud B:
  // the sample's face normal; A: the vertex normal), seeded, added after the truth, which stays
  // that of the clean cloud. Every method then sees the noisy positions.
  double noise = 0;
  int jet_smoothing = 0;  // JetSmooth rounds (jet_smoothing.h) before every method; 0: none
};

/// Every measurement on one cloud of a mesh.
struct CloudQuality {
  CloudKind kind = CloudKind::kVertices;
  std::size_t points = 0;
  std::size_t true_boundary = 0, true_crease = 0, smooth = 0;  // truth counts
  double spacing = 0;                                          // r
  SetCounts sgs, naive, threshold;                             // silhouettes, summed over the eyes
  double threshold_t = 0;                 // the t of `threshold`: best exact F1 over the grid (an
                                          // oracle choice, an upper bound for the baseline)
  BoundaryScore boundary;                 // Umbrellas::flags kBoundary against the true boundary
  double normal_sgs = 0, normal_pca = 0;  // median error (°, unoriented) on smooth points
  double auc_sgs = 0, auc_pca = 0;  // feature weight / surface variation vs crease points; NaN
                                    // without crease points
  // Diagnostics of the SGS umbrellas.
  UmbrellaStats stats;
  std::size_t smooth_one_complete = 0;     // smooth points with exactly one complete umbrella
  std::size_t crease_multi = 0;            // crease points with two or more umbrellas
  std::size_t missed_small_holes = 0;      // cloud A: missed boundary points on small holes
  RingAgreement rings_sgs, rings_naive;    // cloud A: both umbrellas' rings against the mesh's
  std::size_t steady = 0;                  // samples SteadySilhouettes marks
  SetCounts sgs_unsteady, naive_unsteady;  // sgs and naive without them (equal when none)
  double seconds = 0;                      // wall time of MeasureCloud
  double umbrella_seconds = 0;             // of BuildUmbrellas alone
};

/// A mesh's facts and its clouds' measurements.
struct MeshQuality {
  std::string name;  // file name without directory and ".off"
  MeshFacts facts;
  std::vector<CloudQuality> clouds;  // in the order asked for
  double seconds = 0;                // wall time of MeasureMesh
};

/// Sum over the eyes of CompareSets(SGS silhouettes of `umbrellas` with BoundaryMode::kNone,
/// truth) — the contour generator, boundary edges ignored. With `excluded` and `without`, the
/// same sum with the nonzero samples of `excluded` left out of both sets goes to *without, from
/// the same silhouettes.
SetCounts ScoreSgs(const CloudTruth& cloud, const Umbrellas& umbrellas,
                   const std::vector<std::vector<std::uint8_t>>& truth,
                   const std::vector<Eigen::Vector3d>& eyes, int threads = 1,
                   const std::vector<std::uint8_t>* excluded = nullptr,
                   SetCounts* without = nullptr);

/// Per sample, 1 when `truth` (per eye) marks it a silhouette for at least 7/8 of the eyes (14 of
/// 16): the faces beside it face opposite ways from nearly everywhere, as at a triangle folded
/// back onto its neighbour (dihedral near 180°) or a knife edge; a smooth surface has none, since
/// a random eye's contour passes a given point with small probability. All 0 with fewer than 8
/// eyes.
std::vector<std::uint8_t> SteadySilhouettes(const std::vector<std::vector<std::uint8_t>>& truth);

/// Everything on one cloud: kNN (k = umbrella.k), §4 and naive umbrellas, PCA, the eyes' truth.
CloudQuality MeasureCloud(const MeshTruth& truth, const CloudTruth& cloud,
                          const std::vector<Eigen::Vector3d>& eyes, const HarnessOptions& options);

/// Reads and analyses the OFF file at `path` and measures the clouds in `kinds`.
MeshQuality MeasureMesh(const std::string& path, const std::vector<CloudKind>& kinds,
                        const HarnessOptions& options);

/// The 23 CGAL example meshes deploy/fetch-meshes.sh provides, in its order.
const std::vector<std::string>& RealMeshNames();

/// $PTSIL_MESH_DIR when set, else `fallback`.
std::string MeshDir(const std::string& fallback);

/// `name` itself when it names a file (contains '/' or ends in ".off"), else dir/name.off.
std::string MeshPath(const std::string& dir, const std::string& name);

/// "A" or "B".
const char* CloudName(CloudKind kind);

}  // namespace ptsil::quality
