#include "ptsil/onering.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Geometry>

#include "ptsil/gabriel.h"

namespace ptsil {
namespace {

// Directions in the reference plane are measured by a pseudo-angle, a monotonic function of the
// angle from e1 that adds 1 per quarter turn (4 for a full one): the ring's order and every
// comparison of a gap with a half turn are those of the angle itself, at a fraction of atan2's
// cost (atan2 was a sixth of the construction's instructions).
constexpr double kTurn = 4, kHalfTurn = 2;
// cos(π − 1e-6): a slot whose vertices lie on a straight line through p, up to rounding, holds
// a zero-area face. Its projected gap is a half turn, which the gap test may round either way.
constexpr double kCosStraightAngle = -1 + 5e-13;
// A cosine no angle's is below: DelaunayFlips never opens a merged face as concave with it.
constexpr double kNeverConcave = -2;

// The pseudo-angle of direction (x, y): y / (|x| + |y|) along each quadrant, in [0, 4).
double PseudoAngle(double y, double x) {
  const double l1 = std::abs(x) + std::abs(y);
  if (!(l1 > 0)) return 0;
  if (y >= 0) return x >= 0 ? y / l1 : 1 - x / l1;
  return x < 0 ? 2 - y / l1 : 3 + x / l1;
}

// Is the angle between a and b larger than the angle whose cosine is cos_limit?
bool AngleExceeds(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double cos_limit) {
  return a.dot(b) < cos_limit * std::sqrt(a.squaredNorm() * b.squaredNorm());
}

// sin(α + β) for α = ∠(u1, v1) and β = ∠(u2, v2), both in [0, π]: negative iff α + β > π.
// (|u1 × v1| (u2·v2) + (u1·v1) |u2 × v2|) / (|u1| |v1| |u2| |v2|), with one division.
double SinOfSum(const Eigen::Vector3d& u1, const Eigen::Vector3d& v1, const Eigen::Vector3d& u2,
                const Eigen::Vector3d& v2) {
  const double norms2 = u1.squaredNorm() * v1.squaredNorm() * u2.squaredNorm() * v2.squaredNorm();
  if (!(norms2 > 0)) return 0;
  return (u1.cross(v1).norm() * u2.dot(v2) + u1.dot(v1) * u2.cross(v2).norm()) / std::sqrt(norms2);
}

// The ring while it is being edited: vertices with their offsets from p and projected angles.
class Fan {
 public:
  Fan(const Points& points, PointId p, const Eigen::Vector3d& normal,
      const Eigen::Vector3f* estimates = nullptr)
      : points_(points), p_(points[p]), normal_(normal), estimates_(estimates) {
    if (estimates_) own_estimate_ = estimates_[p].cast<double>();
    const TangentFrame frame(normal);  // for the counter-clockwise order
    e1_ = frame.e1;
    e2_ = frame.e2;
  }

  // Sorts the candidates by angle; of candidates in the same direction only the nearest stays.
  void Init(const PointId* ids, int count) {
    struct Entry {
      double angle, len2;
      PointId id;
    };
    Entry entries[kMaxRing];
    int n = 0;
    for (int i = 0; i < count && n < kMaxRing; ++i) {
      const Eigen::Vector3d d = points_[ids[i]] - p_;
      entries[n++] = {PseudoAngle(d.dot(e2_), d.dot(e1_)), d.squaredNorm(), ids[i]};
    }
    std::sort(entries, entries + n, [](const Entry& a, const Entry& b) {
      if (a.angle != b.angle) return a.angle < b.angle;
      if (a.len2 != b.len2) return a.len2 < b.len2;
      return a.id < b.id;
    });
    m_ = 0;
    for (int i = 0; i < n; ++i) {
      if (m_ > 0 && entries[i].angle - angle_[m_ - 1] < 1e-12) continue;
      if (m_ > 0 && i == n - 1 && angle_[0] + kTurn - entries[i].angle < 1e-12) continue;
      ids_[m_] = entries[i].id;
      d_[m_] = points_[entries[i].id] - p_;
      angle_[m_] = entries[i].angle;
      open_[m_] = 0;
      ++m_;
    }
  }

  int size() const { return m_; }
  int Next(int j) const { return j + 1 == m_ ? 0 : j + 1; }
  int Prev(int j) const { return j == 0 ? m_ - 1 : j - 1; }

  // Counter-clockwise angular gap of slot j in the reference plane, in (0, 2π].
  double Gap(int j) const {
    if (m_ == 1) return kTurn;
    double g = angle_[Next(j)] - angle_[j];
    if (g <= 0) g += kTurn;
    return g;
  }
  // Is the triangle's angle at p for slot j (3-D) larger than acos(cos_limit)?
  bool AngleAtPExceeds(int j, double cos_limit) const {
    return AngleExceeds(d_[j], d_[Next(j)], cos_limit);
  }
  Eigen::Vector3d FaceNormal(int j) const { return d_[j].cross(d_[Next(j)]); }
  bool FacePasses(int j, double cos_omega) const { return MergedPasses(j, Next(j), cos_omega); }
  double FaceCircumradius(int j) const {
    return Circumradius(Eigen::Vector3d::Zero(), d_[j], d_[Next(j)]);
  }
  // Would the slot replacing slots a..b (a run ending at vertex after b) be a boundary?
  bool MergedIsBoundary(int from, int to, double cos_phi) const {
    double gap = angle_[to] - angle_[from];
    if (gap <= 0) gap += kTurn;
    return gap > kHalfTurn || AngleExceeds(d_[from], d_[to], cos_phi);
  }
  bool MergedPasses(int from, int to, double cos_omega) const {
    const Eigen::Vector3d f = d_[from].cross(d_[to]);
    const double len = f.norm();
    return len > 0 && (f.dot(normal_) > cos_omega * len ||
                       OnOnePatch(f / len, from, to, cos_omega) || IsHeld(f, from, to));
  }
  // Whether face (p, ids[a], ids[b]) with normal f (not a fold-over) is held: both other vertices
  // hold p, and the three vertices' own normals agree pairwise within 2ω. On coarse mesh vertices
  // the faces of a curved patch tilt beyond ω and their vertices' normals differ by as much; a
  // face across a crease departs by more, and the vertices across it rarely hold p.
  bool IsHeld(const Eigen::Vector3d& f, int a, int b) const {
    if (!estimates_ || !(f.dot(normal_) > 0) || !BothHold(a, b)) return false;
    const Eigen::Vector3d& np = own_estimate_;
    const Eigen::Vector3d na = estimates_[ids_[a]].cast<double>();
    const Eigen::Vector3d nb = estimates_[ids_[b]].cast<double>();
    if (np.squaredNorm() == 0 || na.squaredNorm() == 0 || nb.squaredNorm() == 0) return false;
    return std::abs(np.dot(na)) > cos_two_omega_ && std::abs(np.dot(nb)) > cos_two_omega_ &&
           std::abs(na.dot(nb)) > cos_two_omega_;
  }
  // Whether ids[a] and ids[b] both hold p.
  bool BothHold(int a, int b) const {
    const PointId* end = holders_ + num_holders_;
    return holders_ && std::find(holders_, end, ids_[a]) != end &&
           std::find(holders_, end, ids_[b]) != end;
  }
  const PointId* holders_ = nullptr;  // the points whose umbrellas hold p (pass 1b), or null
  int num_holders_ = 0;
  double cos_two_omega_ = 1;
  // Whether face (p, ids[a], ids[b]) with unit normal f lies on one smooth patch by the normals
  // its three vertices estimated for themselves: they agree pairwise within ω, f is within ω of
  // their mean, and the face is no larger than the γ bound. Curvature tilts such a face away from
  // p's plane along with its vertices' normals; a face spanning a crease departs from them, and
  // one spanning two close sheets is large.
  bool OnOnePatch(const Eigen::Vector3d& f, int a, int b, double cos_omega) const {
    if (!estimates_ || f.dot(normal_) <= 0) return false;  // a fold-over never passes
    // Unoriented estimates, oriented here along the reference normal.
    auto oriented = [&](const Eigen::Vector3d& n) {
      return n.dot(normal_) < 0 ? Eigen::Vector3d(-n) : n;
    };
    const Eigen::Vector3d np = oriented(own_estimate_);
    const Eigen::Vector3d na = oriented(estimates_[ids_[a]].cast<double>());
    const Eigen::Vector3d nb = oriented(estimates_[ids_[b]].cast<double>());
    if (np.squaredNorm() == 0 || na.squaredNorm() == 0 || nb.squaredNorm() == 0) return false;
    if (!(np.dot(na) > cos_omega && np.dot(nb) > cos_omega && na.dot(nb) > cos_omega)) return false;
    return f.dot((np + na + nb).normalized()) > cos_omega &&
           Circumradius(Eigen::Vector3d::Zero(), d_[a], d_[b]) <= spare_radius_;
  }
  double spare_radius_ = 0;  // faces spared by OnOnePatch are no larger (the γ bound)

  // Removes vertex j; the slots before and after it merge into slot Prev(j), open if either was.
  void Remove(int j) {
    const int prev = Prev(j);
    const std::uint8_t merged_open = open_[prev] | open_[j];
    for (int i = j; i + 1 < m_; ++i) {
      ids_[i] = ids_[i + 1];
      d_[i] = d_[i + 1];
      angle_[i] = angle_[i + 1];
      open_[i] = open_[i + 1];
    }
    --m_;
    if (m_ > 0) open_[prev < j ? prev : prev - 1] = merged_open;
  }

  PointId ids_[kMaxRing];
  Eigen::Vector3d d_[kMaxRing];
  double angle_[kMaxRing];
  std::uint8_t open_[kMaxRing];

 private:
  const Points& points_;
  const Eigen::Vector3d p_;
  const Eigen::Vector3d normal_;
  const Eigen::Vector3f* estimates_;
  Eigen::Vector3d own_estimate_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d e1_, e2_;
  int m_ = 0;
};

// §4.2 triangle removal: vertex j goes when the faces on both sides fail the ω test, unless the
// merged face would fail too (a merged slot that becomes a boundary is accepted). Runs of failing
// faces are removed whole when their merged face passes, which handles clusters of samples from
// the other patch. Returns true if something was removed.
bool RemoveFailingTriangles(Fan& fan, double cos_omega, double cos_phi) {
  const int m = fan.size();
  if (m <= 2) return false;
  bool fail[kMaxRing];
  int failing = 0;
  for (int j = 0; j < m; ++j) {
    fail[j] = !fan.open_[j] && !fan.FacePasses(j, cos_omega);
    failing += fail[j];
  }
  if (failing < 2 || failing == m) return false;
  // Start scanning after a non-failing slot so that runs do not wrap around the start.
  int start = 0;
  while (fail[start]) ++start;
  for (int step = 1; step <= m; ++step) {
    const int s = (start + step) % m;
    if (!fail[s] || fail[fan.Prev(s)]) continue;  // s begins a maximal failing run
    int len = 0;
    while (len < m && fail[(s + len) % m]) ++len;
    if (len < 2) continue;
    // The run covers slots s..s+len-1; its interior vertices are s+1..s+len-1.
    const int from = s, to = (s + len) % m;
    if (m - (len - 1) >= 2 &&
        (fan.MergedPasses(from, to, cos_omega) || fan.MergedIsBoundary(from, to, cos_phi))) {
      PointId doomed[kMaxRing];
      for (int r = 1; r < len; ++r) doomed[r - 1] = fan.ids_[(s + r) % m];
      for (int r = 0; r < len - 1; ++r) {
        for (int v = 0; v < fan.size(); ++v) {
          if (fan.ids_[v] == doomed[r]) {
            fan.Remove(v);
            break;
          }
        }
      }
      return true;
    }
    // Otherwise try single vertices inside the run.
    for (int r = 1; r < len; ++r) {
      const int v = (s + r) % m;
      const int a = fan.Prev(v), b = fan.Next(v);
      if (fan.MergedPasses(a, b, cos_omega) || fan.MergedIsBoundary(a, b, cos_phi)) {
        fan.Remove(v);
        return true;
      }
    }
  }
  return false;
}

// Median circumradius of the fan's faces (0 with fewer than three).
double MedianFaceCircumradius(const Fan& fan) {
  double radii[kMaxRing];
  int count = 0;
  for (int j = 0; j < fan.size(); ++j)
    if (!fan.open_[j]) radii[count++] = fan.FaceCircumradius(j);
  if (count < 3) return 0;
  std::nth_element(radii, radii + count / 2, radii + count);
  return radii[count / 2];
}

// Extrinsic Delaunay flips in the one-ring (§4.2): the edge p–q_j flips (q_j leaves) when the
// angles opposite it, at q_{j-1} and q_{j+1}, sum to more than π. The most violating edge goes
// first, which makes the result independent of the starting vertex.
void DelaunayFlips(Fan& fan, double cos_phi) {
  // score[j] = sin(α + β) of edge p–q_j, or +inf when it may not flip; negative means flip.
  // Only the neighbours of a removed vertex change, so scores are updated locally.
  constexpr double kNoFlip = std::numeric_limits<double>::infinity();
  double score[kMaxRing];
  auto rescore = [&](int j) {
    const int a = fan.Prev(j), b = fan.Next(j);
    if (fan.open_[a] || fan.open_[j] || fan.Gap(a) + fan.Gap(j) >= kHalfTurn) return kNoFlip;
    const Eigen::Vector3d& qa = fan.d_[a];
    const Eigen::Vector3d& qj = fan.d_[j];
    const Eigen::Vector3d& qb = fan.d_[b];
    return SinOfSum(-qa, qj - qa, -qb, qj - qb);
  };
  for (int j = 0; j < fan.size(); ++j) score[j] = rescore(j);
  // A complete ring needs three vertices; a partial one keeps flipping down to a single face. At
  // a corner sampled along its edges, the fan of one face holds the nearest sample of each of its
  // two edges and a far face sample between them, which the circle through p and the edge samples
  // does not hold: stopping at three vertices kept that sample, and the γ test then opened both of
  // its large faces, leaving the corner with no umbrella (anisotropic cube: all 8 corners).
  bool partial = false;
  for (int j = 0; j < fan.size(); ++j) partial |= fan.open_[j] != 0;
  while (fan.size() > (partial ? 2 : 3)) {
    const int m = fan.size();
    int best = -1;
    double best_score = -1e-12;
    for (int j = 0; j < m; ++j) {
      if (score[j] < best_score) {
        best_score = score[j];
        best = j;
      }
    }
    if (best < 0) return;
    const int a = fan.Prev(best);
    const bool concave = AngleExceeds(fan.d_[a], fan.d_[fan.Next(best)], cos_phi);
    fan.Remove(best);
    for (int j = best; j + 1 < m; ++j) score[j] = score[j + 1];
    const int merged = best == 0 ? fan.size() - 1 : best - 1;
    if (concave) fan.open_[merged] = 1;
    score[merged] = rescore(merged);
    score[fan.Next(merged)] = rescore(fan.Next(merged));
    score[fan.Prev(merged)] = rescore(fan.Prev(merged));
  }
}

}  // namespace

int Onering::NumFaces() const {
  int faces = 0;
  for (int j = 0; j < size; ++j) faces += !open[j];
  return size >= 2 ? faces : 0;
}

int Onering::Find(PointId id) const {
  for (int j = 0; j < size; ++j)
    if (ids[j] == id) return j;
  return -1;
}

double Circumradius(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c) {
  const Eigen::Vector3d ab = b - a, ac = c - a;
  const double cross = ab.cross(ac).norm();
  if (cross <= 0) return std::numeric_limits<double>::infinity();
  return ab.norm() * ac.norm() * (c - b).norm() / (2 * cross);
}

int FilterNeighbours(const Points& points, PointId p, const PointId* nbrs, int k,
                     const Eigen::Vector3d& normal, double r_tg, const UmbrellaOptions& options,
                     PointId* out) {
  const Eigen::Vector3d& P = points[p];
  const double far2 = k > 0 ? (points[nbrs[k - 1]] - P).squaredNorm() : 0;
  const double eps2 = far2 * kCoincidentFraction * kCoincidentFraction;
  const double sin_lo = std::sin(std::max(0.0, options.omega - options.omega_t));
  const double sin_hi = std::sin(std::min(kPi / 2, options.omega + options.omega_t));
  const double marginal_len = options.gamma * r_tg;
  int n = 0;
  for (int i = 0; i < k; ++i) {
    const Eigen::Vector3d d = points[nbrs[i]] - P;
    const double len2 = d.squaredNorm();
    if (len2 <= eps2) continue;
    const double len = std::sqrt(len2);
    const double s = std::abs(normal.dot(d));  // |pq|·sin(angle to the plane)
    if (s < sin_lo * len || (s <= sin_hi * len && len < marginal_len)) out[n++] = nbrs[i];
  }
  return n;
}

Onering BuildOnering(const Points& points, PointId p, const PointId* candidates, int count,
                     const Eigen::Vector3d& normal, double r_tg, const UmbrellaOptions& options,
                     const Eigen::Vector3f* estimates, bool* removed, const PointId* holders,
                     int num_holders) {
  Onering result;
  result.normal = normal;
  Fan fan(points, p, normal, estimates);
  fan.holders_ = holders;
  fan.num_holders_ = num_holders;
  fan.cos_two_omega_ = std::cos(std::min(kPi / 2, 2 * options.omega));
  fan.Init(candidates, count);
  if (fan.size() < 2) return result;
  const double cos_omega = std::cos(options.omega);
  const double cos_phi = std::cos(options.phi);

  // Convex boundaries: angular gaps over π hold no triangle (Figure 8b); concave ones: angles
  // at p over φ (§4.3, Figure 8c).
  auto mark_boundaries = [&] {
    for (int j = 0; j < fan.size(); ++j) {
      if (fan.Gap(j) > kHalfTurn || fan.AngleAtPExceeds(j, cos_phi)) fan.open_[j] = 1;
    }
  };
  mark_boundaries();
  // Extrinsic Delaunay flips (Figure 9c) come before triangle removal (Figure 9a), unlike the
  // paper's order: the star of all candidates sorted by angle is full of slivers between a near
  // and a far neighbour in similar directions, whose normals are arbitrary, and removal then drops
  // true one-ring neighbours (on mesh vertices, where rings are coarse). Removal judges the
  // Delaunay faces; its merged faces are flipped once more.
  DelaunayFlips(fan, cos_phi);
  fan.spare_radius_ = options.gamma * std::max(r_tg, MedianFaceCircumradius(fan));
  bool any_removed = false;
  while (RemoveFailingTriangles(fan, cos_omega, cos_phi)) {
    any_removed = true;
    for (int j = 0; j < fan.size(); ++j) fan.open_[j] |= fan.Gap(j) > kHalfTurn;
  }
  if (removed) *removed = any_removed;
  if (any_removed) {
    mark_boundaries();
    DelaunayFlips(fan, cos_phi);
  }
  // Large circumradii mark boundaries, and boundaries are enlarged through them (Figure 9d).
  // The scale of the γ test: r_tG, or the median circumradius of the ring's faces when larger.
  // r_tG is set by p's nearest neighbour alone, so wherever two samples happen to be close
  // (uniform-random clouds) or sampling is anisotropic (mesh vertices along feature lines), every
  // ordinary face exceeds γ·r_tG; a hole's face still stands out against the median. Faces
  // tilted beyond ω/2 from the reference plane keep the plain γ·r_tG bound: those span a crease
  // or two sheets more often than they lie on a smooth patch.
  const double max_radius = options.gamma * std::max(r_tg, MedianFaceCircumradius(fan));
  const double cos_half = std::cos(options.omega / 2);
  for (int j = 0; j < fan.size(); ++j) {
    if (fan.open_[j]) continue;
    const double r = fan.FaceCircumradius(j);
    if (r > max_radius || (r > options.gamma * r_tg && !fan.FacePasses(j, cos_half))) {
      if (!fan.BothHold(j, fan.Next(j))) fan.open_[j] = 1;
    }
  }
  for (bool changed = true; changed && fan.size() > 0;) {
    changed = false;
    for (int j = 0; j < fan.size(); ++j) {
      if (fan.open_[j] && fan.open_[fan.Prev(j)] && fan.size() > 1) {
        fan.Remove(j);
        changed = true;
        break;
      }
    }
  }
  return KeepLargestFan(fan.ids_, fan.open_, fan.size(), normal);
}

Onering KeepLargestFan(const PointId* ids, const std::uint8_t* open, int m,
                       const Eigen::Vector3d& normal) {
  Onering result;
  result.normal = normal;
  if (m < 2) return result;
  int open_slots = 0;
  for (int j = 0; j < m; ++j) open_slots += open[j] != 0;
  if (open_slots == 0) {
    if (m < 3) return result;
    result.size = m;
    for (int j = 0; j < m; ++j) {
      result.ids[j] = ids[j];
      result.open[j] = 0;
    }
    return result;
  }
  int best_start = -1, best_len = 0;
  for (int s = 0; s < m; ++s) {
    if (open[s] || !open[s == 0 ? m - 1 : s - 1]) continue;  // s starts a run of faces
    int len = 0;
    while (!open[(s + len) % m]) ++len;
    if (len > best_len) {
      best_len = len;
      best_start = s;
    }
  }
  if (best_len == 0) return result;
  result.size = best_len + 1;
  for (int r = 0; r <= best_len; ++r) {
    result.ids[r] = ids[(best_start + r) % m];
    result.open[r] = r == best_len;
  }
  return result;
}

Onering SortedFan(const Points& points, PointId p, const PointId* candidates, int count,
                  const Eigen::Vector3d& normal) {
  Fan fan(points, p, normal);
  fan.Init(candidates, count);
  for (int j = 0; j < fan.size(); ++j) {
    fan.open_[j] =
        fan.size() < 2 || fan.Gap(j) > kHalfTurn || fan.AngleAtPExceeds(j, kCosStraightAngle);
  }
  return KeepLargestFan(fan.ids_, fan.open_, fan.size(), normal);
}

Onering FlipToDelaunay(const Points& points, PointId p, const Onering& ring) {
  if (ring.size < 4) return ring;
  Fan fan(points, p, ring.normal);
  fan.Init(ring.ids, ring.size);
  if (fan.size() != ring.size) return ring;
  if (!ring.IsComplete()) {
    for (int j = 0; j < fan.size(); ++j) fan.open_[j] = fan.ids_[j] == ring.ids[ring.size - 1];
  }
  DelaunayFlips(fan, kNeverConcave);
  return KeepLargestFan(fan.ids_, fan.open_, fan.size(), ring.normal);
}

}  // namespace ptsil
