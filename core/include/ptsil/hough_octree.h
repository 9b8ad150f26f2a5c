#pragma once

// The Hough-space index over umbrella faces (paper §5, after Olson & Zhang 2006; the geometry is
// worked out in design/silhouettes-in-hough-space.md).
//
// With the origin o moved to the index's origin, the plane n·x = d (|n| = 1) of a face maps to its
// dual point h = d·n, and the planes through an eye v (relative to o) map onto the sphere with
// diameter [0, v]: h is strictly inside the ball B(v) iff f_v(h) = h·v − |h|² > 0. A face is
// front-facing iff inside XOR σ, σ = [d < 0], and it changes facing between v and v′ iff h lies in
// B(v) Δ B(v′). Duals are grouped per point and split by σ, so a group whose box lies entirely
// inside or outside a ball has uniform facing; the groups live in a linear octree (Morton order
// of the groups' mean dual, tight per-node boxes). Float duals and float boxes only prune and
// decide, with a margin that bounds every rounding error; anything within the margin, near the
// origin, ill-conditioned or with mixed σ goes to the exact predicate of sgs.h. Results therefore
// equal the brute-force classifier by construction.
//
// The index answers BoundaryMode::kNone only (faces decide; boundary edges are ignored): the
// silhouette engine (silhouette.h) adds the boundary points of the other modes per view, so one
// index serves every mode.

#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/silhouette.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Options of the Hough index.
struct HoughOctreeOptions {
  int leaf_size = 8;  // groups per octree leaf at most (unless the Morton codes are equal)
  int threads = 0;    // worker threads for the build, 0 = all cores
};

/// Sizes of the built index.
struct HoughOctreeStats {
  std::size_t groups = 0;            // σ-homogeneous face groups in the octree
  std::size_t faces = 0;             // face duals stored
  std::size_t nodes = 0;             // octree nodes
  std::size_t always_exact = 0;      // points tested exactly on every query (near-origin or
                                     // ill-conditioned faces)
  std::size_t exact_on_visit = 0;    // points decided from both their groups (mixed σ) when one
                                     // is reached, tested exactly when a dual is within a margin
  std::size_t without_umbrella = 0;  // points with no umbrella (never silhouettes)
};

/// What changed between two eyes (all sorted).
struct HoughChange {
  std::vector<PointId> entered;  // silhouette at `to`, not at `from`
  std::vector<PointId> left;     // silhouette at `from`, not at `to`
  std::vector<PointId> touched;  // points whose silhouette edges may change: a face may change
                                 // facing and the point may be a silhouette at either eye (no
                                 // edge of a point with uniform facing at both is one); on request
  std::size_t work = 0;          // octree nodes and face duals evaluated, exact tests weighted
                                 // by their cost (for cost models)
};

/// The index. Keeps pointers to `points` and `umbrellas`, which must outlive it; immutable after
/// construction, so any number of threads may query it at once.
class HoughOctree {
 public:
  /// Builds the index (parallel over points). Throws Error(kInvalidArgument) for inconsistent
  /// umbrellas and Error(kResourceExhausted) for more than 2^29 points.
  HoughOctree(const Points& points, const Umbrellas& umbrellas,
              const HoughOctreeOptions& options = {});

  /// Sorted silhouette for `eye` (equal to BruteForceSilhouette with BoundaryMode::kNone).
  std::vector<PointId> Extract(const Eigen::Vector3d& eye) const;
  /// The same, adding the work done (as in HoughChange::work) to *work.
  std::vector<PointId> Extract(const Eigen::Vector3d& eye, std::size_t* work) const;

  /// Exactly the points whose status differs between `from` and `to`, found through
  /// B(from) Δ B(to); with `want_touched`, also the touched points (for arc updates). Only nodes
  /// that straddle one of the two spheres are visited: a group strictly between them has uniform
  /// inside-ness at both eyes, hence uniform facing, so its point is a silhouette at neither
  /// (unless it is tested exactly, which the nodes record).
  HoughChange Update(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                     bool want_touched = false) const;

  /// Sorted points whose status may differ between `from` and `to` (a superset of those that do).
  std::vector<PointId> Candidates(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const;

  /// The origin of Hough space: the cloud's bounding-box centre, unless many umbrella planes pass
  /// near it (a planar cloud through its centre), then the best of six shifted candidates.
  const Eigen::Vector3d& origin() const { return origin_; }
  const HoughOctreeStats& stats() const { return stats_; }
  /// Bytes held by the index (duals, groups, nodes, lists), excluding points and umbrellas.
  std::size_t MemoryBytes() const;

 private:
  struct Group {
    std::uint32_t point_flags;  // point id in the low 29 bits, then kSigma, kExact
    std::uint32_t face_begin;   // first dual in faces_; the next group's face_begin ends it
  };
  struct Node {
    float lo[3], hi[3];   // tight box of the duals below
    std::uint32_t begin;  // first child (inner node) or first group (leaf)
    std::uint32_t count;  // children or groups in the low 30 bits, then kHasExact, kLeaf
  };
  struct Query;

  template <typename Visit>
  void Traverse(const Query& q0, const Query* q1, std::size_t* work, Visit&& visit) const;
  Query MakeQuery(const Eigen::Vector3d& eye) const;
  int DecideExact(std::size_t e, const Query& q) const;  // 1, 0, or −1: needs the exact test
  void Build(const HoughOctreeOptions& options);

  const Points* points_;
  const Umbrellas* umbrellas_;
  Eigen::Vector3d origin_ = Eigen::Vector3d::Zero();
  double max_h_ = 0;    // largest |h| over the stored duals
  double delta_h_ = 0;  // bound on |stored dual − exact dual|
  std::vector<Eigen::Vector3f> faces_;
  std::vector<Group> groups_;  // plus a sentinel holding faces_.size()
  std::vector<Node> nodes_;    // nodes_[0] is the root; children are contiguous
  std::vector<PointId> always_exact_, exact_on_visit_;  // sorted
  std::vector<std::uint32_t>
      exact_groups_;  // per exact_on_visit_ point: its σ = 0 and σ = 1 groups
  HoughOctreeStats stats_;
};

}  // namespace ptsil
