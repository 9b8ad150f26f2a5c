#pragma once

#include <cmath>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Largest supported k (the one-ring of a point never has more than k vertices).
constexpr int kMaxRing = 64;

/// One umbrella under construction: p's neighbours in counter-clockwise order about `normal`.
/// Slot j spans face (p, ids[j], ids[j+1 mod size]) unless open[j]. After BuildOnering a partial
/// ring has exactly one open slot, the last one.
struct Onering {
  int size = 0;
  PointId ids[kMaxRing] = {};
  std::uint8_t open[kMaxRing] = {};
  Eigen::Vector3d normal = Eigen::Vector3d::Zero();  // the reference normal it was built on

  int NumFaces() const;
  bool IsComplete() const { return size >= 3 && NumFaces() == size; }
  bool empty() const { return size == 0; }
  /// The radial edge p–ids[j] borders an open slot.
  bool IsBoundaryVertex(int j) const { return open[j] || open[(j + size - 1) % size]; }
  /// Slot of `id` in the ring, or -1.
  int Find(PointId id) const;
};

/// Neighbour filtering of §4.1 against the plane with unit normal `normal`: q is kept when the
/// angle between pq and the plane is below ω − ω_t, or within the marginal band [ω − ω_t, ω + ω_t]
/// and |pq| < γ·r_tG. Coincident points are dropped. Writes the kept ids to `out` (capacity k)
/// in input order and returns their number.
int FilterNeighbours(const Points& points, PointId p, const PointId* nbrs, int k,
                     const Eigen::Vector3d& normal, double r_tg, const UmbrellaOptions& options,
                     PointId* out);

/// BuildOnering of Figure 5 (§4.2–4.3) on already filtered candidates: sort counter-clockwise in
/// the plane of `normal`; mark convex (angular gap > π) and concave (angle at p > φ) boundaries;
/// extrinsic Delaunay flips (q_i leaves when the two angles opposite p–q_i sum to more than π;
/// boundary edges never flip; new concave boundaries are marked); then remove triangles whose
/// normals are beyond ω from `normal` (unless the merged triangle would fail too; boundary edges
/// stay) and flip again; boundary at triangles with r_t > γ·max(r_tG, median face circumradius),
/// or > γ·r_tG when tilted beyond ω/2, and its enlargement (samples left between two open slots
/// are dropped). Keeps the largest contiguous fan. Returns an empty ring if no face is left. The
/// order of flips and removal and the γ scale differ from the paper's (README, "What real
/// sampling needed").
///
/// With `estimates` (a unit normal per point id, zero where unknown), triangle removal spares a
/// face whose three vertices' normals agree with each other and with the face within ω: on coarse
/// curved parts faces tilt beyond ω from p's plane without spanning a crease or another sheet.
/// `removed`, when given, tells whether triangle removal removed a vertex. With `holders` (the
/// points whose umbrellas hold p), a face whose two other vertices both hold p is no boundary by
/// the γ test: on coarse mesh vertices faces over sparse sectors are large without being holes;
/// with `estimates` too, triangle removal also spares such a face when the three vertices'
/// normals agree pairwise within 2ω (coarse curvature, not a crease).
Onering BuildOnering(const Points& points, PointId p, const PointId* candidates, int count,
                     const Eigen::Vector3d& normal, double r_tg, const UmbrellaOptions& options,
                     const Eigen::Vector3f* estimates = nullptr, bool* removed = nullptr,
                     const PointId* holders = nullptr, int num_holders = 0);

/// Turns a cyclic ring with open slots into an Onering: a complete ring as it is (needs ≥ 3
/// vertices), otherwise the largest contiguous run of faces, rotated so its open slot is last.
Onering KeepLargestFan(const PointId* ids, const std::uint8_t* open, int m,
                       const Eigen::Vector3d& normal);

/// The candidates sorted counter-clockwise about `normal`, open only at angular gaps over π and
/// where p lies on the segment between two consecutive candidates (a zero-area face, as on a
/// straight rim sampled exactly): no removal, flips, concave or circumradius tests. Used by the
/// boundary-consistency pass (§4.5), which fills spurious boundaries with reciprocal edges where
/// the φ and γ assumptions fail.
Onering SortedFan(const Points& points, PointId p, const PointId* candidates, int count,
                  const Eigen::Vector3d& normal);

/// `ring` after the extrinsic Delaunay flips of §4.2, which open nothing: a vertex leaves when the
/// angles opposite its edge to p sum to more than π. The fills of passes 3 and 4 sort all their
/// candidates into one fan, whose slivers between a near and a far point in similar directions
/// can face away from the others: from nearly every eye such a point showed a front- and a
/// back-facing face. Its open slot, if any, stays where it was.
Onering FlipToDelaunay(const Points& points, PointId p, const Onering& ring);

/// A right-handed orthonormal basis (e1, e2) of the plane with unit normal n (e1 × e2 = n): the
/// angle of a direction grows counter-clockwise about n, the order rings keep. The same n always
/// gives the same basis.
struct TangentFrame {
  explicit TangentFrame(const Eigen::Vector3d& n) {
    const Eigen::Vector3d helper =
        std::abs(n.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
    e1 = n.cross(helper).normalized();
    e2 = n.cross(e1);
  }
  /// The angle of direction d projected on the plane, in (−π, π].
  double Angle(const Eigen::Vector3d& d) const { return std::atan2(d.dot(e2), d.dot(e1)); }
  Eigen::Vector3d e1, e2;
};

/// Circumradius of the triangle (a, b, c); infinity when degenerate.
double Circumradius(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace ptsil
