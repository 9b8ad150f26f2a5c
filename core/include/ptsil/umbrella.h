#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/knn.h"

namespace ptsil {

constexpr double kPi = 3.14159265358979323846;

/// Most rounds of jet smoothing (UmbrellaOptions::jet_smoothing, JetSmoothingOptions).
constexpr int kMaxJetSmoothing = 16;

/// Parameters of the umbrella construction (paper §4, Figure 5; defaults from §6).
struct UmbrellaOptions {
  int k = 16;              // |Q_k(p)|: nearest neighbours considered per point
  double omega = kPi / 6;  // ω: largest angle between an edge pq and the reference plane (§4.1)
  double omega_t = kPi / 18;  // ω_t: half-width of the marginal band [ω−ω_t, ω+ω_t] where q is
                              // kept only if |pq| < γ·r_tG (§4.1). The paper gives no value; 10° is
                              // ours, measured (README, section "Umbrellas").
  double phi = kPi - kPi / 6;  // φ: a triangle whose angle at p exceeds φ is a concave boundary
                               // (§4.3); the paper uses φ = π − ω
  double gamma = 2.0;     // γ: triangles with circumradius r_t > γ·r_tG mark a boundary (§4.3)
  int jet_smoothing = 0;  // rounds of JetSmooth (jet_smoothing.h) on the positions before the
                          // reconstruction, for noisy scans (the paper smoothed first, §6); 0:
                          // none. A pipeline step: BuildUmbrellas itself takes the positions given
  int threads = 0;        // worker threads, 0 = all cores
};

/// Throws Error(kInvalidArgument) naming the first out-of-range field.
void ValidateOptions(const UmbrellaOptions& options);

/// Per-point flags of Umbrellas::flags.
enum PointFlag : std::uint8_t {
  kTrusted = 1,        // t_G(p), or the reference plane that replaces a failing one
                       // (ReferencePlane, gabriel.h), passed the trust test (§4.4)
  kBoundary = 2,       // p lies on a surface boundary (after §4.5): it has a boundary edge p–v
                       // (no other umbrella of p shares v) that v confirms by having a boundary
                       // edge too, on a piece of boundary larger than one neighbourhood or with
                       // nothing beyond it (a tiny hole in the cloud is no boundary); or its
                       // Voronoi cell (among its k nearest neighbours and the arc's ends) meets a
                       // boundary arc, as §3 defines the curves a point carries
  kMultiUmbrella = 4,  // p has two or more umbrellas: a sharp feature (partial umbrellas, or
                       // one umbrella and the held fans that follow it, held_faces.h)
};

/// The local reconstruction of every point: zero or more umbrellas (one-ring fans) per point.
///
/// Umbrella u belongs to point owner[u]; its ring is ring[ring_begin[u] .. ring_begin[u+1]), the
/// neighbours in counter-clockwise order about the umbrella's plane. Slot j spans face
/// (owner, ring[j], ring[j+1], cyclically) unless open[j] is set, in which case that face is
/// absent: a complete umbrella has no open slot; a partial one has its open slot(s), the ring
/// rotated so that the last slot is open. The radial edge owner–ring[j] is a boundary edge iff slot
/// j or slot j−1 is open. Faces of one umbrella are oriented alike, and the umbrellas of one point
/// are oriented consistently with each other through the boundary edges they share, so (q_j − p) ×
/// (q_{j+1} − p) is a consistent face normal over all of p's umbrellas. The umbrellas after the
/// first are further partial umbrellas of a sharp feature, or held fans (held_faces.h): faces of
/// the neighbours' umbrellas at p, open after their last vertex and oriented like the first, at
/// points not flagged kBoundary (whose open edges are no boundary edges: IsBoundaryEdge, sgs.h).
///
/// Storage is flat (no per-point allocation); umbrellas are stored in spatial order, so use
/// first_umbrella / umbrella_count to find a point's umbrellas.
struct Umbrellas {
  // Per point, indexed by PointId.
  std::vector<std::uint32_t> first_umbrella;  // index of the point's first (main) umbrella
  std::vector<std::uint8_t> umbrella_count;   // how many umbrellas (0..3)
  std::vector<std::uint8_t> flags;            // PointFlag bits
  std::vector<Eigen::Vector3f> normals;       // unit unoriented normal: the osculating jet's over
                                              // the umbrella's two-ring for a point with one
                                              // umbrella (JetNormals, osculating_jet.h), else the
                                              // main umbrella's ring normal; zero when the point
                                              // has no umbrella
  // Per umbrella.
  std::vector<std::uint32_t> ring_begin;  // size U+1
  std::vector<PointId> owner;             // size U
  // Per ring slot.
  std::vector<PointId> ring;       // neighbour ids
  std::vector<std::uint8_t> open;  // 1 when the face after this slot is absent

  std::size_t num_points() const { return first_umbrella.size(); }
  std::size_t num_umbrellas() const { return owner.size(); }
  std::size_t RingSize(std::size_t u) const { return ring_begin[u + 1] - ring_begin[u]; }
  bool IsComplete(std::size_t u) const;
  /// Whether umbrella u's owner lists it among its umbrellas (an umbrella no point lists is
  /// ignored).
  bool IsListed(std::size_t u) const {
    const PointId p = owner[u];
    return u >= first_umbrella[p] && u < first_umbrella[p] + umbrella_count[p];
  }
  std::size_t NumFaces(std::size_t u) const;
  /// Bytes held by the arrays above.
  std::size_t MemoryBytes() const;
};

/// Calls f(p, a, b) for every face (p, a, b) of umbrella u, in ring order.
template <typename F>
void ForEachFace(const Umbrellas& umbrellas, std::size_t u, F&& f) {
  const std::uint32_t begin = umbrellas.ring_begin[u], end = umbrellas.ring_begin[u + 1];
  const std::uint32_t m = end - begin;
  for (std::uint32_t j = 0; j < m; ++j) {
    if (umbrellas.open[begin + j]) continue;
    f(umbrellas.owner[u], umbrellas.ring[begin + j], umbrellas.ring[begin + (j + 1) % m]);
  }
}

/// Summary counts, as reported by the service.
struct UmbrellaStats {
  std::size_t points = 0;
  std::size_t umbrellas = 0;
  std::size_t faces = 0;
  std::size_t without_umbrella = 0;  // points with no umbrella at all
  std::size_t trusted = 0;
  std::size_t boundary = 0;
  std::size_t multi_umbrella = 0;
};
UmbrellaStats ComputeStats(const Umbrellas& umbrellas);

/// Builds every point's umbrellas in the three passes of Figure 5: one-rings on a reference plane
/// (t_G or a better-supported triangle, gabriel.h) refined on the ring's own normal (§4.1–4.3),
/// rebuilt once every point has such a normal where triangle removal fired, the ring stayed
/// incomplete or the ω filter dropped a neighbour that the two points' normals show on the same
/// curving sheet, which the rebuild keeps (pass 1b, see BuildOnering's `estimates`; with the 2k
/// nearest neighbours where the k nearest lie along a row, umbrella.cc), multi-umbrellas from
/// trusted neighbours' normals or, failing those, from the plane of an open slot's far samples
/// (§4.4), and boundary consistency through reciprocal edges (§4.5; a face between two incoming
/// boundary edges is opened where its circumcentre lies beyond the rim), then single partial
/// umbrellas filled from the points that hold p where the fan closes, open ends bridged with the
/// faces those points hold, and umbrellas open across a crease closed or joined there (pass 4,
/// umbrella.cc), and the rim faces opened once more (pass 4b); then the samples that hold p but
/// that p's ring skips, seen from a face's rim edge under an angle over π/2, are inserted there
/// (pass 5, a second sweep where the first changed who holds p), and fins, faces narrower than ω at
/// p standing more than π/2 − ω on the ring's plane, lose their farther vertex (pass 6,
/// umbrella.cc); then points on a sharp feature whose single ring stays on one side of the bend
/// take the faces their neighbours hold them in as held fans (FindHeldFans,
/// held_faces.h; passes 5 and 6 once more where the fans changed who holds whom); normals are then
/// refined by JetNormals. `knn` must have k ≥ options.k (only the first options.k neighbours are
/// used). Results are identical for any thread count.
Umbrellas BuildUmbrellas(const Points& points, const KnnGraph& knn, const UmbrellaOptions& options,
                         const ProgressFn& progress = {});

}  // namespace ptsil
