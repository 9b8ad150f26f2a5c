#pragma once

// The silhouette service's core API: an immutable per-dataset engine shared read-only by every
// viewer, and a small per-viewer tracker that turns eye positions into deltas (paper §3, §5).

#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// How boundary edges of partial umbrellas take part in the silhouette test (§3), chosen per view
/// (see sgs.h).
enum class BoundaryMode : std::uint8_t {
  kNone,         // boundary edges are ignored: only the faces decide (the contour generator; the
                 // default)
  kFrontFacing,  // a boundary edge is a silhouette when its face is front-facing
  kAlwaysOn,     // a boundary edge is always a silhouette (an implied back-facing face)
};

/// Which classifier answers a view.
enum class SilhouetteMethod : std::uint8_t {
  kSgs,        // silhouette-generating sets of the umbrellas (the paper's method)
  kThreshold,  // normal thresholding: |n_p·(e−p)| < t·|e−p| (Zakaria & Seidel, the baseline)
};

struct SilhouetteOptions {
  int threads = 0;  // worker threads for building the index, 0 = all cores
};

struct HoughOctreeStats;

/// A consensus silhouette arc or a boundary arc: an edge between two points, first < second.
using Arc = std::array<PointId, 2>;

/// What changed between two views.
struct SilhouetteDelta {
  std::vector<PointId> added;    // sorted ids that entered the silhouette
  std::vector<PointId> removed;  // sorted ids that left it
  std::vector<Arc> arcs_added;   // sorted consensus arcs that appeared (when arcs are tracked)
  std::vector<Arc> arcs_removed;
};

/// Per-dataset, immutable after construction, shared by all viewers: points, umbrellas, the
/// Hough-space octree over the umbrella faces, boundary points, boundary arcs and feature weights.
/// Every query takes the BoundaryMode: one index answers kNone (the contour generator, sil_none),
/// and the engine adds the sorted boundary points B (those with a boundary edge, HasBoundaryEdge
/// in sgs.h): kAlwaysOn is sil_none ∪ B, kFrontFacing is sil_none ∪ {b ∈ B with a front-facing
/// face on a boundary edge}, evaluated per view over B's boundary faces with the exact predicate
/// (BoundaryFaces in sgs.h). All answers equal BruteForceSilhouette with the same mode.
class SilhouetteEngine {
 public:
  /// Validates the points and umbrellas (Error(kInvalidArgument) naming the first problem) and
  /// builds the Hough index, feature weights and boundary arcs on options.threads threads.
  SilhouetteEngine(Points points, Umbrellas umbrellas, const SilhouetteOptions& options = {});
  ~SilhouetteEngine();
  SilhouetteEngine(const SilhouetteEngine&) = delete;
  SilhouetteEngine& operator=(const SilhouetteEngine&) = delete;

  const Points& points() const;
  const Umbrellas& umbrellas() const;
  const std::vector<float>& feature_weights() const;    // per point, [0, 1] (§5)
  const std::vector<Arc>& boundary_arcs() const;        // sorted
  const std::vector<PointId>& boundary_points() const;  // B, sorted
  /// Bytes of the Hough index and the boundary points' faces.
  std::size_t IndexBytes() const;
  std::size_t points_without_umbrella() const;  // never silhouettes
  const HoughOctreeStats& index_stats() const;  // see hough_octree.h

  /// The exact SGS predicate for one point (IsSgsSilhouette; the reference).
  bool IsSilhouette(PointId p, const Eigen::Vector3d& eye,
                    BoundaryMode mode = BoundaryMode::kNone) const;
  /// Sorted silhouette ids for `eye` by testing every point (the reference implementation).
  std::vector<PointId> BruteForce(const Eigen::Vector3d& eye,
                                  BoundaryMode mode = BoundaryMode::kNone) const;
  /// Sorted silhouette ids for `eye` through the Hough index and B (equal to BruteForce); adds
  /// the work done (octree nodes and face duals evaluated, boundary faces tested) to *work.
  std::vector<PointId> Extract(const Eigen::Vector3d& eye, BoundaryMode mode = BoundaryMode::kNone,
                               std::size_t* work = nullptr) const;
  /// Sorted ids of points whose status may differ between eyes `from` and `to` (a superset of
  /// the points that do change), found through B(from) Δ B(to) in the index (and B itself under
  /// kFrontFacing).
  std::vector<PointId> Candidates(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                                  BoundaryMode mode = BoundaryMode::kNone) const;
  /// Exactly the points whose status under `mode` differs between `from` and `to` (sorted
  /// `entered`, `left`), through the index and B; with `touched`, also the sorted points whose
  /// silhouette edges under `mode` (hence consensus arcs) may change; adds the work done to *work.
  /// Eyes must be finite (Error(kInvalidArgument)).
  void Changes(const Eigen::Vector3d& from, const Eigen::Vector3d& to, BoundaryMode mode,
               std::vector<PointId>* entered, std::vector<PointId>* left,
               std::vector<PointId>* touched = nullptr, std::size_t* work = nullptr) const;
  /// The origin of the Hough index (eye steps are measured relative to the eye's distance to it).
  const Eigen::Vector3d& index_origin() const;
  /// Whether moving the eye from `from` to `to` is a long jump, for which extracting afresh and
  /// diffing is cheaper than the incremental update: seen from the index origin, the eye turns by
  /// more than 4° or its distance changes by more than 10%.
  bool IsLongJump(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;
  /// Sorted normal-thresholding silhouette for `eye` with threshold t in [0, 1], on the umbrella
  /// normals (points without umbrellas are never on it).
  std::vector<PointId> Threshold(const Eigen::Vector3d& eye, double t) const;
  /// Sorted consensus silhouette arcs among the given sorted silhouette ids (§5), which must be
  /// the silhouette for `eye` under `mode` (arcs.h).
  std::vector<Arc> ConsensusArcs(const std::vector<PointId>& silhouette, const Eigen::Vector3d& eye,
                                 BoundaryMode mode = BoundaryMode::kNone) const;
  /// The consensus arcs with an endpoint in the sorted set `at` (silhouette as above).
  std::vector<Arc> ConsensusArcsAt(const std::vector<PointId>& at,
                                   const std::vector<PointId>& silhouette,
                                   const Eigen::Vector3d& eye,
                                   BoundaryMode mode = BoundaryMode::kNone) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// One viewer's state: the set it last reported and the eye it was computed for. Small (the set
/// plus a few words), so one server holds many. Not thread-safe; one per stream.
class SilhouetteTracker {
 public:
  /// `threshold` (in [0, 1]) is used by kThreshold only, `boundary` by kSgs only. With
  /// `track_arcs`, deltas carry arcs: consensus arcs for kSgs, mutual umbrella edges between
  /// silhouette points for kThreshold. Throws Error(kInvalidArgument) for a null engine or a
  /// threshold outside [0, 1].
  SilhouetteTracker(std::shared_ptr<const SilhouetteEngine> engine, SilhouetteMethod method,
                    double threshold, bool track_arcs, BoundaryMode boundary = BoundaryMode::kNone);
  /// Moves the eye and returns what changed relative to the previous call (the first call: all).
  /// SGS updates take the cheaper of two exact paths: the incremental update through the Hough
  /// index (nodes straddling ∂B(e) or ∂B(e′)) or a fresh extraction and a sorted diff. Long jumps
  /// (SilhouetteEngine::IsLongJump) always extract; otherwise a cost model in units of index work
  /// predicts both from the previous frames (see incremental_updates()). Throws
  /// Error(kInvalidArgument) for a non-finite eye (the state is then unchanged).
  SilhouetteDelta Update(const Eigen::Vector3d& eye);
  /// Forgets the reported set, so the next Update returns everything (a full resync).
  void Reset();
  const std::vector<PointId>& silhouette() const { return silhouette_; }  // sorted
  const std::vector<Arc>& arcs() const { return arcs_; }                  // sorted
  std::size_t MemoryBytes() const;
  /// How many SGS updates took the incremental path and how many extracted afresh.
  std::size_t incremental_updates() const { return incremental_; }
  std::size_t extractions() const { return extractions_; }

 private:
  double RelativeStep(const Eigen::Vector3d& eye) const;  // |eye − eye_| / |eye_ − origin|
  bool PreferIncremental(const Eigen::Vector3d& eye) const;

  std::shared_ptr<const SilhouetteEngine> engine_;
  SilhouetteMethod method_;
  double threshold_;
  bool track_arcs_;
  BoundaryMode boundary_;
  bool has_eye_ = false;
  Eigen::Vector3d eye_ = Eigen::Vector3d::Zero();
  std::vector<PointId> silhouette_;
  std::vector<Arc> arcs_;
  // Cost model (index work units): the last extraction's work, and what an incremental update
  // cost beyond that per unit of relative eye displacement, averaged over the incremental ones and
  // decayed on every extraction so the incremental path is tried again now and then.
  double extract_work_ = 0;
  double band_cost_ = 0;
  std::size_t incremental_ = 0, extractions_ = 0;
};

}  // namespace ptsil
