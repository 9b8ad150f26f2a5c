#include "ptsil/umbrella.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <mutex>
#include <string>

#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "ptsil/error.h"
#include "ptsil/gabriel.h"
#include "ptsil/held_faces.h"
#include "ptsil/layers.h"
#include "ptsil/onering.h"
#include "ptsil/osculating_jet.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

constexpr int kMaxUmbrellas = 3;     // a manifold point lies on at most three smooth patches here
constexpr std::size_t kGrain = 512;  // points per block of work, in spatial order
// Pass 1 rebuilds a ring on its own normal at most this often, when that normal is more than
// acos(kRefineConverged) (2°) from the plane the ring was built on; more rounds or a 0.5° limit
// changed no figure of the synthetic suite or the real meshes, only the time.
constexpr int kRefineRounds = 1;
constexpr double kRefineConverged = 0.99939082702;
constexpr int kFillRounds = 2;  // rounds of pass 4 (BuildInSpatialOrder)
// Pass 5 (InsertHiddenNeighbours): a sample sees a rim edge under an angle over π/2 when the
// cosine is below −kGabrielSlack, so that cocircular samples (mesh vertices on a grid) are not
// decided by rounding.
constexpr double kGabrielSlack = 1e-9;
constexpr PointId kNoPoint = std::numeric_limits<PointId>::max();
constexpr int kFinRounds = 3;  // rounds of passes 6 and 5 on a point (BuildInSpatialOrder)
// Pass 1b (Elongated): Q_k is a row when it is this many times longer than wide (principal
// spreads); 3 or 4 in place of 2 kept only part of the gain on the meshes' rows (cloud A).
constexpr double kRowAspect = 2;
constexpr std::size_t kSlotSlack = 32;  // RunPass reserves 1/kSlotSlack more slots than it writes
// Pass 2 (FindSlotReach): an open slot with no sample off the umbrella's plane among the k
// nearest neighbours looks for its face among the kSlotReach·k nearest. On CAD tessellations a
// face between two creases carries no vertex inside, so the crease across it can lie 30 and more
// neighbours away along dense rows; on isotropic sampling 4k neighbours reach about 4.5 spacings,
// short of the gaps between the parts of an assembly (b9_mesh B, gaps of about 9 spacings: with
// 8k, 63 more of its true boundary samples went unflagged, with 4k none).
constexpr int kSlotReach = 4;

// A point's umbrellas while a pass builds them.
struct LocalUmbrellas {
  int count = 0;
  Onering rings[kMaxUmbrellas];
};

// Umbrellas of all points after one pass, plus what later passes need from it.
struct Stage {
  Umbrellas u;
  std::vector<Eigen::Vector3f> reference;  // per umbrella: the normal its ring was sorted about
};

// Unit normal of a ring: its face normals (all facing along the reference normal) weighted by
// their angle at p, which unlike area weighting does not let one large triangle dominate.
Eigen::Vector3d RingNormal(const Points& points, PointId p, const Onering& ring) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  const Eigen::Vector3d& P = points[p];
  for (int j = 0; j < ring.size; ++j) {
    if (ring.open[j]) continue;
    const Eigen::Vector3d a = points[ring.ids[j]] - P,
                          b = points[ring.ids[(j + 1) % ring.size]] - P;
    const Eigen::Vector3d c = a.cross(b);
    const double len = c.norm();
    if (len > 0) sum += std::atan2(len, a.dot(b)) / len * c;
  }
  const double len = sum.norm();
  return len > 0 ? Eigen::Vector3d(sum / len) : ring.normal;
}

// Largest angle between consecutive vertices of a complete ring, projected on the plane of
// `normal` (the ring is in counter-clockwise order about it).
double MaxAngularGap(const Points& points, PointId p, const Onering& ring,
                     const Eigen::Vector3d& normal) {
  const TangentFrame frame(normal);
  double largest = 0;
  for (int j = 0; j < ring.size; ++j) {
    const Eigen::Vector3d a = points[ring.ids[j]] - points[p];
    const Eigen::Vector3d b = points[ring.ids[(j + 1) % ring.size]] - points[p];
    double gap = frame.Angle(b) - frame.Angle(a);
    if (gap <= 0) gap += 2 * kPi;
    largest = std::max(largest, gap);
  }
  return largest;
}

// Whether every face of `ring` has its normal within acos(cos_omega) of `normal`: the ring lies
// on one plane, not across a crease or a strongly curved patch.
bool IsFlatFan(const Points& points, PointId p, const Onering& ring, const Eigen::Vector3d& normal,
               double cos_omega) {
  const Eigen::Vector3d& P = points[p];
  for (int j = 0; j < ring.size; ++j) {
    if (ring.open[j]) continue;
    const Eigen::Vector3d c =
        (points[ring.ids[j]] - P).cross(points[ring.ids[(j + 1) % ring.size]] - P);
    if (std::abs(c.dot(normal)) <= cos_omega * c.norm()) return false;
  }
  return true;
}

// Whether the face (p, p + a, p + b) is narrower at p than the angle whose cosine is cos_omega.
bool IsNarrow(const Eigen::Vector3d& a, const Eigen::Vector3d& b, double cos_omega) {
  const double dot = a.dot(b);
  return dot > 0 && dot * dot > cos_omega * cos_omega * a.squaredNorm() * b.squaredNorm();
}

// |cos| of the angle between the face (p, p + a, p + b) and the plane of the unit `normal`
// (1 for a face in that plane, 0 for one standing on it); 1 for a degenerate face.
double TiltCos(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& normal) {
  const Eigen::Vector3d f = a.cross(b);
  const double len = f.norm();
  return len > 0 ? std::abs(f.dot(normal)) / len : 1;
}

// Whether the face (p, p + a, p + b) is a fin (pass 6): narrower than ω at p, and standing on the
// plane of `normal` at more than π/2 − ω.
bool IsFin(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& normal,
           double cos_omega, double sin_omega) {
  return IsNarrow(a, b, cos_omega) && TiltCos(a, b, normal) < sin_omega;
}

// Boundary vertices of a partial ring: its first and last vertex (the open slot is last).
bool IsEnd(const Onering& r, PointId v) {
  return !r.IsComplete() && r.size >= 2 && (r.ids[0] == v || r.ids[r.size - 1] == v);
}

// Whether umbrella `a` of l has v as an open end: a boundary vertex no other umbrella shares.
bool IsOpenEndOf(const LocalUmbrellas& l, int a, PointId v) {
  if (!IsEnd(l.rings[a], v)) return false;
  for (int b = 0; b < l.count; ++b)
    if (b != a && IsEnd(l.rings[b], v)) return false;
  return true;
}

// An open boundary: a boundary vertex of one umbrella that no other umbrella of p shares.
bool HasOpenBoundary(const LocalUmbrellas& l) {
  for (int a = 0; a < l.count; ++a) {
    const Onering& r = l.rings[a];
    if (r.IsComplete()) continue;
    if (IsOpenEndOf(l, a, r.ids[0]) || IsOpenEndOf(l, a, r.ids[r.size - 1])) return true;
  }
  return false;
}

// Runs `build(p, local)` for every point, in blocks of the spatial order, and stitches the
// blocks' umbrellas in block order: the layout depends on the block size only, never on threads.
// When `build` returns false the point keeps its umbrellas of `previous`, copied as they are.
// The result is written into the arrays of `recycled` (a spent stage), whose pages are already
// mapped: on this machine a first touch of fresh memory costs about 3.5 ms per MB.
template <typename Build>
Stage RunPass(const Points& points, const KnnGraph& knn, const Stage* previous, int threads,
              std::atomic<bool>& cancelled, const std::function<void(std::size_t)>& report,
              Stage recycled, Build&& build) {
  const std::size_t n = points.size();
  const std::size_t blocks = (n + kGrain - 1) / kGrain;
  struct Block {
    std::vector<PointId> owner;
    std::vector<std::uint32_t> sizes;
    std::vector<PointId> ring;
    std::vector<std::uint8_t> open;
    std::vector<Eigen::Vector3f> reference;
  };
  std::vector<Block> out(blocks);
  ParallelFor(blocks, threads, 1, [&](std::size_t b0, std::size_t b1) {
    for (std::size_t b = b0; b < b1; ++b) {
      if (cancelled.load(std::memory_order_relaxed)) return;
      Block& block = out[b];
      LocalUmbrellas local;
      const std::size_t end = std::min(n, (b + 1) * kGrain);
      for (std::size_t i = b * kGrain; i < end; ++i) {
        const PointId p = knn.spatial_order[i];
        local.count = 0;
        if (!build(p, local)) {
          const Umbrellas& u = previous->u;
          const std::uint32_t first = u.first_umbrella[p], count = u.umbrella_count[p];
          for (std::uint32_t a = first; a < first + count; ++a) {
            const std::uint32_t b = u.ring_begin[a], e = u.ring_begin[a + 1];
            block.owner.push_back(p);
            block.sizes.push_back(e - b);
            block.ring.insert(block.ring.end(), u.ring.begin() + b, u.ring.begin() + e);
            block.open.insert(block.open.end(), u.open.begin() + b, u.open.begin() + e);
            block.reference.push_back(previous->reference[a]);
          }
          continue;
        }
        for (int a = 0; a < local.count; ++a) {
          const Onering& r = local.rings[a];
          block.owner.push_back(p);
          block.sizes.push_back(r.size);
          block.ring.insert(block.ring.end(), r.ids, r.ids + r.size);
          block.open.insert(block.open.end(), r.open, r.open + r.size);
          block.reference.push_back(r.normal.cast<float>());
        }
      }
      report(end - b * kGrain);
    }
  });
  if (cancelled) throw Error(ErrorCode::kCancelled, "umbrella construction cancelled");

  Stage stage = std::move(recycled);
  Umbrellas& u = stage.u;
  u.owner.clear();
  u.ring_begin.clear();
  u.ring.clear();
  u.open.clear();
  stage.reference.clear();
  std::size_t total_umbrellas = 0, total_slots = 0;
  for (const Block& block : out) {
    total_umbrellas += block.owner.size();
    total_slots += block.ring.size();
  }
  u.first_umbrella.assign(n, 0);
  u.umbrella_count.assign(n, 0);
  u.owner.reserve(total_umbrellas);
  u.ring_begin.reserve(total_umbrellas + 1);
  // Slack for pass 5, which adds slots to these arrays in place (RunSparsePass): reserved pages
  // cost nothing until touched, a reallocation costs first touches.
  u.ring.reserve(total_slots + total_slots / kSlotSlack);
  u.open.reserve(total_slots + total_slots / kSlotSlack);
  stage.reference.reserve(total_umbrellas);
  u.ring_begin.push_back(0);
  for (Block& block : out) {
    for (std::size_t a = 0; a < block.owner.size(); ++a) {
      const PointId p = block.owner[a];
      if (u.umbrella_count[p] == 0)
        u.first_umbrella[p] = static_cast<std::uint32_t>(u.owner.size());
      ++u.umbrella_count[p];
      u.owner.push_back(p);
      u.ring_begin.push_back(u.ring_begin.back() + block.sizes[a]);
    }
    u.ring.insert(u.ring.end(), block.ring.begin(), block.ring.end());
    u.open.insert(u.open.end(), block.open.begin(), block.open.end());
    stage.reference.insert(stage.reference.end(), block.reference.begin(), block.reference.end());
    block = Block();
  }
  return stage;
}

// RunPass for a pass that changes few points and keeps every point's number of umbrellas:
// `build(p, local)` returns true when it changed p's umbrellas (as `local` then holds them). Only
// the changed points are kept aside; then `stage` is updated in place: the unchanged runs of
// umbrellas between changed ones move by the slots gained or lost before them, those moving
// towards the start first and in order, then those moving towards the end from the last down, so
// that no run is overwritten before it has moved (RunPass leaves slack in the arrays for growth,
// so that this touches no fresh memory).
template <typename Build>
void RunSparsePass(const Points& points, Stage& stage, int threads, std::atomic<bool>& cancelled,
                   const std::function<void(std::size_t)>& report, Build&& build) {
  const std::size_t n = points.size();
  const std::size_t blocks = (n + kGrain - 1) / kGrain;
  struct Block {
    std::vector<PointId> changed;      // in id order
    std::vector<std::uint32_t> sizes;  // per umbrella of the changed points
    std::vector<PointId> ring;
    std::vector<std::uint8_t> open;
  };
  Umbrellas& u = stage.u;
  std::vector<Block> out(blocks);
  ParallelFor(blocks, threads, 1, [&](std::size_t b0, std::size_t b1) {
    LocalUmbrellas local;
    for (std::size_t b = b0; b < b1; ++b) {
      if (cancelled.load(std::memory_order_relaxed)) return;
      Block& block = out[b];
      const std::size_t end = std::min(n, (b + 1) * kGrain);
      for (std::size_t p = b * kGrain; p < end; ++p) {
        local.count = 0;
        if (!build(static_cast<PointId>(p), local)) continue;
        if (local.count != static_cast<int>(u.umbrella_count[p]))
          throw Error(ErrorCode::kInternal,
                      "umbrellas: a sparse pass changed a point's number of umbrellas");
        block.changed.push_back(static_cast<PointId>(p));
        for (int a = 0; a < local.count; ++a) {
          const Onering& r = local.rings[a];
          block.sizes.push_back(r.size);
          block.ring.insert(block.ring.end(), r.ids, r.ids + r.size);
          block.open.insert(block.open.end(), r.open, r.open + r.size);
        }
      }
      report(end - b * kGrain);
    }
  });
  if (cancelled) throw Error(ErrorCode::kCancelled, "umbrella construction cancelled");

  // The changed umbrellas in order, and shift[i]: the slots gained before the run of unchanged
  // umbrellas that ends at change i (run i; the last run ends with the last umbrella).
  struct Change {
    std::uint32_t umbrella, size;
    const Block* block;
    std::size_t slot;  // in the block's arrays
  };
  std::vector<Change> changes;
  for (const Block& block : out) {
    std::size_t a = 0, slot = 0;
    for (const PointId p : block.changed) {
      for (std::uint32_t c = 0; c < u.umbrella_count[p]; ++c, ++a) {
        changes.push_back({u.first_umbrella[p] + c, block.sizes[a], &block, slot});
        slot += block.sizes[a];
      }
    }
  }
  if (changes.empty()) return;
  std::vector<std::ptrdiff_t> shift(changes.size() + 1, 0);
  for (std::size_t i = 0; i < changes.size(); ++i) {
    const std::uint32_t a = changes[i].umbrella;
    shift[i + 1] = shift[i] + static_cast<std::ptrdiff_t>(changes[i].size) -
                   static_cast<std::ptrdiff_t>(u.ring_begin[a + 1] - u.ring_begin[a]);
  }
  const std::uint32_t num_umbrellas = static_cast<std::uint32_t>(u.num_umbrellas());
  auto run_slots = [&](std::size_t i) {  // old slot range of run i
    const std::uint32_t begin = i == 0 ? 0 : changes[i - 1].umbrella + 1;
    const std::uint32_t end = i < changes.size() ? changes[i].umbrella : num_umbrellas;
    return std::make_pair(std::size_t{u.ring_begin[begin]}, std::size_t{u.ring_begin[end]});
  };
  const std::size_t old_slots = u.ring.size();
  const std::size_t new_slots = old_slots + shift.back();
  if (new_slots > old_slots) {
    u.ring.resize(new_slots);
    u.open.resize(new_slots);
  }
  for (std::size_t i = 0; i <= changes.size(); ++i) {
    if (shift[i] >= 0) continue;
    const auto [from, to] = run_slots(i);
    std::copy(u.ring.begin() + from, u.ring.begin() + to, u.ring.begin() + (from + shift[i]));
    std::copy(u.open.begin() + from, u.open.begin() + to, u.open.begin() + (from + shift[i]));
  }
  for (std::size_t i = changes.size() + 1; i-- > 0;) {
    if (shift[i] <= 0) continue;
    const auto [from, to] = run_slots(i);
    std::copy_backward(u.ring.begin() + from, u.ring.begin() + to,
                       u.ring.begin() + (to + shift[i]));
    std::copy_backward(u.open.begin() + from, u.open.begin() + to,
                       u.open.begin() + (to + shift[i]));
  }
  for (std::size_t i = 0; i < changes.size(); ++i) {
    const Change& c = changes[i];
    const std::size_t to = u.ring_begin[c.umbrella] + shift[i];
    std::copy_n(c.block->ring.begin() + c.slot, c.size, u.ring.begin() + to);
    std::copy_n(c.block->open.begin() + c.slot, c.size, u.open.begin() + to);
  }
  // ring_begin[a] moves by the slots gained before umbrella a.
  std::size_t next = 0;
  for (std::uint32_t a = 1; a <= num_umbrellas; ++a) {
    while (next < changes.size() && changes[next].umbrella < a) ++next;
    u.ring_begin[a] = static_cast<std::uint32_t>(u.ring_begin[a] + shift[next]);
  }
  u.ring.resize(new_slots);
  u.open.resize(new_slots);
}

// Adds `fans` (sorted by point, each point with one umbrella and at most kMaxUmbrellas − 1 fans)
// as umbrellas of their points after the point's own, in one parallel copy into the arrays of
// `recycled` (a spent stage, whose pages are mapped, as in RunPass). A fan is open after its last
// vertex unless closed (or cut to kMaxRing vertices); its reference normal is its point's first
// umbrella's.
Stage AppendFans(const Stage& s, const std::vector<HeldFan>& fans, int threads, Stage recycled) {
  const Umbrellas& u = s.u;
  const std::size_t n = u.num_points(), nu = u.num_umbrellas();
  auto fan_size = [](const HeldFan& f) {
    return static_cast<std::uint32_t>(std::min<std::size_t>(f.ring.size(), kMaxRing));
  };
  // Per old umbrella: the fans after it (its point's, after its point's last umbrella).
  std::vector<std::uint32_t> fan_first(nu, 0), fan_count(nu, 0);
  std::vector<std::uint32_t> index(nu + 1, 0), slot(nu + 1, 0);  // new positions
  for (std::size_t i = 0; i < fans.size();) {
    const PointId p = fans[i].point;
    const std::size_t last = u.first_umbrella[p] + u.umbrella_count[p] - 1;
    fan_first[last] = static_cast<std::uint32_t>(i);
    while (i < fans.size() && fans[i].point == p) ++fan_count[last], ++i;
  }
  for (std::size_t a = 0; a < nu; ++a) {
    std::uint32_t slots = u.ring_begin[a + 1] - u.ring_begin[a];
    for (std::uint32_t f = 0; f < fan_count[a]; ++f) slots += fan_size(fans[fan_first[a] + f]);
    index[a + 1] = index[a] + 1 + fan_count[a];
    slot[a + 1] = slot[a] + slots;
  }
  Stage out = std::move(recycled);
  Umbrellas& v = out.u;
  v.first_umbrella.resize(n);
  v.umbrella_count.resize(n);
  v.owner.resize(index[nu]);
  v.ring_begin.resize(index[nu] + 1);
  v.ring.reserve(slot[nu] + slot[nu] / kSlotSlack);  // pass 5 grows these in place
  v.open.reserve(slot[nu] + slot[nu] / kSlotSlack);
  v.ring.resize(slot[nu]);
  v.open.resize(slot[nu]);
  out.reference.resize(index[nu]);
  ParallelFor(nu, threads, 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t a = begin; a < end; ++a) {
      const PointId p = u.owner[a];
      const std::uint32_t b = u.ring_begin[a], m = u.ring_begin[a + 1] - b;
      std::uint32_t at = index[a], to = slot[a];
      std::copy(u.ring.begin() + b, u.ring.begin() + b + m, v.ring.begin() + to);
      std::copy(u.open.begin() + b, u.open.begin() + b + m, v.open.begin() + to);
      v.owner[at] = p;
      v.ring_begin[at] = to;
      out.reference[at] = s.reference[a];
      to += m;
      for (std::uint32_t f = 0; f < fan_count[a]; ++f) {
        const HeldFan& fan = fans[fan_first[a] + f];
        const std::uint32_t size = fan_size(fan);
        ++at;
        std::copy(fan.ring.begin(), fan.ring.begin() + size, v.ring.begin() + to);
        std::fill(v.open.begin() + to, v.open.begin() + to + size, 0);
        if (!fan.closed || size < fan.ring.size()) v.open[to + size - 1] = 1;
        v.owner[at] = p;
        v.ring_begin[at] = to;
        out.reference[at] = s.reference[u.first_umbrella[p]];
        to += size;
      }
    }
  });
  v.ring_begin[index[nu]] = slot[nu];
  for (std::size_t p = 0; p < n; ++p) {
    const std::uint32_t count = u.umbrella_count[p];
    v.first_umbrella[p] = count > 0 ? index[u.first_umbrella[p]] : 0;
    v.umbrella_count[p] = static_cast<std::uint8_t>(
        count == 0 ? 0 : index[u.first_umbrella[p] + count] - index[u.first_umbrella[p]]);
  }
  return out;
}

// Copies point p's umbrellas from a stage into a LocalUmbrellas.
void Load(const Stage& s, PointId p, LocalUmbrellas& l) {
  l.count = s.u.umbrella_count[p];
  for (int a = 0; a < l.count; ++a) {
    const std::size_t u = s.u.first_umbrella[p] + a;
    Onering& r = l.rings[a];
    r.size = static_cast<int>(s.u.RingSize(u));
    std::copy_n(s.u.ring.begin() + s.u.ring_begin[u], r.size, r.ids);
    std::copy_n(s.u.open.begin() + s.u.ring_begin[u], r.size, r.open);
    r.normal = s.reference[u].cast<double>();
  }
}

class Builder {
 public:
  Builder(const Points& points, const KnnGraph& knn, const UmbrellaOptions& options)
      : points_(points),
        knn_(knn),
        o_(options),
        k_(std::min(options.k, knn.k)),
        cos_two_omega_(std::cos(std::min(kPi / 2, 2 * options.omega))),
        sin_filter_(std::sin(std::max(0.0, options.omega - options.omega_t))) {}

  // Whether q, which the ω filter on p's plane `normal` drops, lies on p's sheet as it curves: both
  // points estimated normals within 2ω of each other (coarse curvature, not a crease, as in
  // BuildOnering's sparing) and pq makes less than ω − ω_t, the filter's own bound, with the
  // plane that bisects them. Where a sheet is sampled coarsely for its curvature (mesh vertices
  // of organic models, where one edge turns the normal by 30° and more) an edge pq rises from
  // either tangent plane by about half the angle between them and runs along their bisector, and
  // the filter on p's plane alone drops true one-ring neighbours (femur, cloud A: 1777 of its
  // 23388 mesh edges). Across a sharper crease the normals part by more than 2ω; between two
  // sheets, parallel, pq crosses the bisector (their common plane) as steeply as p's own plane.
  bool CurvedNeighbour(PointId p, PointId q, const Eigen::Vector3d& normal) const {
    const Eigen::Vector3d other = estimate_[q].cast<double>();
    const double c = normal.dot(other);
    if (other.squaredNorm() == 0 || std::abs(c) <= cos_two_omega_) return false;
    const Eigen::Vector3d bisector = (normal + (c < 0 ? -other : other)).normalized();
    const Eigen::Vector3d d = points_[q] - points_[p];
    return std::abs(bisector.dot(d)) < sin_filter_ * d.norm();
  }

  // FilterNeighbours on `normal` and the CurvedNeighbour samples it drops, in `nbrs` order; the
  // filter's own count in *filtered.
  int FilterOnSurface(PointId p, const PointId* nbrs, int count, const Eigen::Vector3d& normal,
                      PointId* out, int* filtered = nullptr) const {
    PointId kept[kMaxRing];
    const int num_kept = FilterNeighbours(points_, p, nbrs, count, normal, r_tg_[p], o_, kept);
    if (filtered) *filtered = num_kept;
    if (count == 0) return 0;
    // The filter's own rule for coincident points: closer than a fraction of the farthest.
    const Eigen::Vector3d& P = points_[p];
    const double coincident2 =
        (points_[nbrs[count - 1]] - P).squaredNorm() * kCoincidentFraction * kCoincidentFraction;
    int n = 0;
    for (int i = 0, j = 0; i < count; ++i) {
      if (j < num_kept && kept[j] == nbrs[i]) {
        out[n++] = kept[j++];
      } else if ((points_[nbrs[i]] - P).squaredNorm() > coincident2 &&
                 CurvedNeighbour(p, nbrs[i], normal)) {
        out[n++] = nbrs[i];
      }
    }
    return n;
  }

  // FilterOnSurface of Q_k(p) on p's pass-1 normal into `cands`, when the ω filter alone drops a
  // CurvedNeighbour of p (pass 1b then builds p's ring again with it): their number, else -1.
  int CurvedCandidates(PointId p, PointId* cands) const {
    if (!trusted_[p] || estimate_[p].squaredNorm() == 0) return -1;
    int filtered = 0;
    const int count =
        FilterOnSurface(p, knn_.Row(p), k_, estimate_[p].cast<double>(), cands, &filtered);
    return count > filtered ? count : -1;
  }

  // Pass 1, CreateOnerings (Figure 5 lines 5–13): a one-ring on every trusted Gabriel plane.
  bool CreateOnering(PointId p, LocalUmbrellas& out) {
    const PointId* nbrs = knn_.Row(p);
    const GabrielTriangle tg = CanonicalGabrielTriangle(points_, p, nbrs, k_);
    r_tg_[p] = tg.valid ? tg.circumradius : 0;
    Eigen::Vector3d normal = tg.normal;
    trusted_[p] = tg.valid && IsTrustworthy(points_, p, nbrs, k_, normal, o_.omega);
    if (tg.valid && !trusted_[p]) {
      normal = ReferencePlane(points_, p, nbrs, k_, tg, o_.omega - o_.omega_t);
      trusted_[p] = IsTrustworthy(points_, p, nbrs, k_, normal, o_.omega);
    }
    if (!trusted_[p]) return true;
    PointId cands[kMaxRing];
    int count = FilterNeighbours(points_, p, nbrs, k_, normal, tg.circumradius, o_, cands);
    bool removed = false;
    Onering ring =
        BuildOnering(points_, p, cands, count, normal, tg.circumradius, o_, nullptr, &removed);
    // The ring's own normal is a better tangent-plane estimate than any single triangle (§6
    // compares it with PCA): filter and build again on it while it moves and the ring improves.
    Eigen::Vector3d ring_normal = ring.empty() ? normal : RingNormal(points_, p, ring);
    for (int round = 0; round < kRefineRounds && !ring.empty(); ++round) {
      const Eigen::Vector3d refined = ring_normal;
      if (std::abs(refined.dot(ring.normal)) > kRefineConverged) break;
      count = FilterNeighbours(points_, p, nbrs, k_, refined, tg.circumradius, o_, cands);
      bool next_removed = false;
      Onering next = BuildOnering(points_, p, cands, count, refined, tg.circumradius, o_, nullptr,
                                  &next_removed);
      const bool better = next.IsComplete() || (!ring.IsComplete() && !next.empty() &&
                                                next.NumFaces() >= ring.NumFaces());
      if (!better) break;
      ring = next;
      removed = next_removed;
      ring_normal = RingNormal(points_, p, ring);
    }
    estimate_[p] = ring_normal.cast<float>();
    revisit_[p] = removed || !ring.IsComplete();
    if (ring.empty()) return true;
    flat_[p] = IsFlatFan(points_, p, ring, ring_normal, std::cos(o_.omega));
    out.rings[out.count++] = ring;
    // Points with a single complete umbrella lend their normal in pass 2 (§4.4).
    if (ring.IsComplete()) {
      lender_[p] = 1;
      lender_normal_[p] = estimate_[p];
    }
    return true;
  }

  // The reverse kNN lists of pass 1b: q ∈ rknn(p) iff p ∈ Q_k(q) and q ∉ Q_k(p).
  void BuildReverseKnn() {
    const std::size_t n = points_.size();
    auto row_has = [&](PointId q, PointId p) {
      const PointId* row = knn_.Row(q);
      return std::find(row, row + k_, p) != row + k_;
    };
    // Which kNN entries q → p are one-sided (p does not list q), in parallel; then a counting
    // sort by p, in q order so that the lists do not depend on threads.
    std::vector<std::uint8_t> one_sided(n * k_);
    ParallelFor(n, o_.threads, 4096, [&](std::size_t b, std::size_t e) {
      for (std::size_t q = b; q < e; ++q) {
        const PointId* row = knn_.Row(static_cast<PointId>(q));
        for (int i = 0; i < k_; ++i)
          one_sided[q * k_ + i] = !row_has(row[i], static_cast<PointId>(q));
      }
    });
    rknn_begin_.assign(n + 1, 0);
    for (std::size_t q = 0; q < n; ++q) {
      const PointId* row = knn_.Row(static_cast<PointId>(q));
      for (int i = 0; i < k_; ++i) rknn_begin_[row[i] + 1] += one_sided[q * k_ + i];
    }
    for (std::size_t p = 0; p < n; ++p) rknn_begin_[p + 1] += rknn_begin_[p];
    rknn_.resize(rknn_begin_[n]);
    std::vector<std::uint32_t> fill(rknn_begin_.begin(), rknn_begin_.end() - 1);
    for (std::size_t q = 0; q < n; ++q) {
      const PointId* row = knn_.Row(static_cast<PointId>(q));
      for (int i = 0; i < k_; ++i)
        if (one_sided[q * k_ + i]) rknn_[fill[row[i]]++] = static_cast<PointId>(q);
    }
  }

  // Whether Q_k(p) is at least kRowAspect times as long as it is wide (its principal spreads
  // about p): mesh vertices in rows (CAD tessellations, scan lines), whose nearest
  // neighbours run along p's own row while the surface's faces reach the rows across.
  bool Elongated(PointId p) const {
    const Eigen::Matrix3d scatter = Scatter(points_[p], knn_.Row(p), k_);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(scatter, Eigen::EigenvaluesOnly);
    return solver.eigenvalues()(1) * kRowAspect * kRowAspect < solver.eigenvalues()(2);
  }

  // Σ (q − c)(q − c)ᵀ over the points ids[0..count).
  Eigen::Matrix3d Scatter(const Eigen::Vector3d& c, const PointId* ids, int count) const {
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    for (int i = 0; i < count; ++i) {
      const Eigen::Vector3d d = points_[ids[i]] - c;
      scatter += d * d.transpose();
    }
    return scatter;
  }

  // The least-squares plane's normal of p and its neighbours nbrs[0..count).
  Eigen::Vector3d PcaNormal(PointId p, const PointId* nbrs, int count) const {
    Eigen::Vector3d mean = points_[p];
    for (int i = 0; i < count; ++i) mean += points_[nbrs[i]];
    mean /= count + 1;
    const Eigen::Vector3d own = points_[p] - mean;
    const Eigen::Matrix3d scatter = Scatter(mean, nbrs, count) + own * own.transpose();
    return Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(scatter).eigenvectors().col(0);
  }

  // The points pass 1b rebuilds with Q_2k: incomplete pass-1 rings on Elongated neighbourhoods.
  // Their 2k nearest neighbours are found for them only (ComputeKnnOf).
  void FindWideNeighbourhoods(const Stage& s1) {
    FindWiderRows(2 * k_, &wide_queries_, &wide_, [&](PointId p) {
      if (!revisit_[p]) return false;
      const bool complete = s1.u.umbrella_count[p] == 1 && s1.u.IsComplete(s1.u.first_umbrella[p]);
      return !complete && Elongated(p);
    });
  }

  // The points `wants(p)` selects (tested in parallel), in id order into *queries, and their
  // `k` nearest neighbours into *rows, a row each (ComputeKnnOf, for them only).
  template <typename Wants>
  void FindWiderRows(int k, std::vector<PointId>* queries, KnnGraph* rows, Wants&& wants) const {
    const std::size_t n = points_.size();
    std::vector<std::uint8_t> selected(n, 0);
    ParallelFor(n, o_.threads, 4096, [&](std::size_t b, std::size_t e) {
      for (std::size_t p = b; p < e; ++p) selected[p] = wants(static_cast<PointId>(p));
    });
    for (std::size_t p = 0; p < n; ++p)
      if (selected[p]) queries->push_back(static_cast<PointId>(p));
    if (!queries->empty()) *rows = ComputeKnnOf(points_, knn_, *queries, k, o_.threads);
  }

  // Pass 1b: rings whose triangle removal fired, or that stayed incomplete, are built again with
  // every point's pass-1 normal at hand, so that removal spares faces on one smooth patch
  // (BuildOnering's `estimates`); so are rings whose ω filter dropped a CurvedNeighbour, which
  // every rebuild takes among its candidates.
  bool Reconcile(const Stage& s1, PointId p, LocalUmbrellas& out) {
    PointId curved[kMaxRing];
    const int num_curved = revisit_[p] ? -1 : CurvedCandidates(p, curved);
    if (!revisit_[p] && num_curved < 0) return false;
    LocalUmbrellas old;
    Load(s1, p, old);
    const bool was_complete = old.count == 1 && old.rings[0].IsComplete();
    // An incomplete ring also considers the points that have p among their k nearest neighbours
    // but are not among p's: where sampling is anisotropic (mesh vertices in rows), Q_k(p) can
    // lie on one side of p while the other side's samples still see p.
    PointId nbrs[kMaxRing];
    int k = 0;
    const PointId* wide_row = nullptr;
    for (int i = 0; i < k_; ++i) nbrs[k++] = knn_.Row(p)[i];
    if (!was_complete) {
      for (std::uint32_t r = rknn_begin_[p]; r < rknn_begin_[p + 1] && k < kMaxRing; ++r)
        nbrs[k++] = rknn_[r];
      // Rows of mesh vertices (Elongated): Q_2k reaches the rows across.
      wide_row = RowOf(wide_queries_, wide_, p);
      if (wide_row) {
        for (int i = 0; i < wide_.k && k < kMaxRing; ++i)
          if (std::find(nbrs, nbrs + k, wide_row[i]) == nbrs + k) nbrs[k++] = wide_row[i];
      }
      const Eigen::Vector3d& P = points_[p];
      std::sort(nbrs, nbrs + k, [&](PointId a, PointId b) {
        const double da = (points_[a] - P).squaredNorm(), db = (points_[b] - P).squaredNorm();
        return da < db || (da == db && a < b);
      });
    }
    // The reference planes: p's own pass-1 normal and, for an incomplete ring, the normal of the
    // nearest pass-1 lender (§4.4): where t_G spans two close sheets, p's own plane is wrong.
    Eigen::Vector3d planes[3] = {estimate_[p].cast<double>(), Eigen::Vector3d::Zero(),
                                 Eigen::Vector3d::Zero()};
    int num_planes = 1;
    if (!was_complete) {
      for (int i = 0; i < k_; ++i) {
        const PointId q = knn_.Row(p)[i];
        if (!first_lender_[q]) continue;
        planes[num_planes++] = estimate_[q].cast<double>();
        break;
      }
    }
    // On rows, pass 1's plane rests on nearly collinear neighbours; Q_2k's own plane spans rows.
    if (wide_row) planes[num_planes++] = PcaNormal(p, wide_row, wide_.k);
    // Rings are ranked: complete first, then by how many of their vertices estimated a normal
    // within ω of the ring's (a ring on a plane spanning two sheets agrees with few), then faces.
    const double cos_omega = std::cos(o_.omega);
    auto agreeing = [&](const Onering& r) {
      if (r.empty()) return -1;
      const Eigen::Vector3d n = RingNormal(points_, p, r);
      int count = 0;
      for (int j = 0; j < r.size; ++j)
        count += std::abs(estimate_[r.ids[j]].cast<double>().dot(n)) > cos_omega;
      return count;
    };
    auto outranks = [&](const Onering& a, int a_agree, const Onering& b, int b_agree) {
      if (a.empty()) return false;
      if (b.empty() || a.IsComplete() != b.IsComplete()) return a.IsComplete() || b.empty();
      if (a_agree != b_agree) return a_agree > b_agree;
      return a.NumFaces() > b.NumFaces();
    };
    Onering ring;
    int ring_agree = -1;
    for (int c = 0; c < num_planes; ++c) {
      PointId cands[kMaxRing];
      // A complete ring's candidates on its own plane are Q_k's, which CurvedCandidates filtered.
      const bool reuse = c == 0 && was_complete && num_curved >= 0;
      if (reuse) std::copy(curved, curved + num_curved, cands);
      const int count = reuse ? num_curved : FilterOnSurface(p, nbrs, k, planes[c], cands);
      const Onering built =
          BuildOnering(points_, p, cands, count, planes[c], r_tg_[p], o_, estimate_.data(), nullptr,
                       reverse_.data() + reverse_begin_[p],
                       static_cast<int>(reverse_begin_[p + 1] - reverse_begin_[p]));
      const int built_agree = agreeing(built);
      if (outranks(built, built_agree, ring, ring_agree)) {
        ring = built;
        ring_agree = built_agree;
      }
    }
    const Onering& before = old.count > 0 ? old.rings[0] : Onering();
    const bool better = ring.IsComplete() ||
                        (!was_complete && outranks(ring, ring_agree, before, agreeing(before)));
    if (ring.empty() || !better) return false;
    out.count = 0;
    out.rings[out.count++] = ring;
    if (ring.IsComplete()) {
      lender_[p] = 1;
      lender_normal_[p] = RingNormal(points_, p, ring).cast<float>();
    }
    return true;
  }

  // Whether some umbrella of l holds v.
  static bool Holds(const LocalUmbrellas& l, PointId v) {
    for (int a = 0; a < l.count; ++a)
      if (l.rings[a].Find(v) >= 0) return true;
    return false;
  }

  // Whether umbrella a has the face (p, u, w), either way round.
  static bool HasFace(const Onering& a, PointId u, PointId w) {
    const int i = a.Find(u);
    if (i < 0) return false;
    const int next = (i + 1) % a.size, prev = (i + a.size - 1) % a.size;
    return (!a.open[i] && a.ids[next] == w) || (!a.open[prev] && a.ids[prev] == w);
  }

  // Whether umbrellas a and b have a face in common.
  static bool SharesFace(const Onering& a, const Onering& b) {
    for (int j = 0; j < b.size; ++j)
      if (!b.open[j] && HasFace(a, b.ids[j], b.ids[(j + 1) % b.size])) return true;
    return false;
  }

  // Whether `ring`, a candidate umbrella of p, folds back over an umbrella a of l: it has one of
  // a's faces again, or all its vertices are a's and it adds no surface. The one exception is a
  // single face between a's two ends across a slot narrower than a half turn (a face across a
  // crease); over a wider slot that triangle covers a's own faces, reversed. After Orient such a
  // pair puts p on the silhouette from nearly every eye and closes p's boundary from the wrong
  // side (on the uniform cube and CSG solid, n = 4000, seeds 1 and 2, 17 points had two
  // umbrellas on the same vertices).
  bool FoldsBack(PointId p, const LocalUmbrellas& l, const Onering& ring) const {
    for (int a = 0; a < l.count; ++a) {
      const Onering& r = l.rings[a];
      if (SharesFace(r, ring)) return true;
      bool inside = true;
      for (int j = 0; j < ring.size && inside; ++j) inside = r.Find(ring.ids[j]) >= 0;
      if (!inside) continue;
      const bool across_slot = ring.size == 2 && !r.IsComplete() && r.size > 2 &&
                               IsEnd(r, ring.ids[0]) && IsEnd(r, ring.ids[1]);
      if (!across_slot) return true;
      const TangentFrame frame(r.normal);
      const Eigen::Vector3d& P = points_[p];
      if (CounterClockwise(frame.Angle(points_[r.ids[r.size - 1]] - P),
                           frame.Angle(points_[r.ids[0]] - P)) >= kPi)
        return true;
    }
    return false;
  }

  // Whether p's umbrellas `l` with `ring` added leave no open boundary.
  static bool Closes(const LocalUmbrellas& l, const Onering& ring) {
    LocalUmbrellas joined = l;
    joined.rings[joined.count++] = ring;
    return !HasOpenBoundary(joined);
  }

  // Whether `ring`, built on the plane of a neighbour's partial fan, may join p's umbrellas `l`:
  // together they leave no open boundary, and none of its vertices beyond l is a lender. A lender
  // lies inside a smooth sheet, never on a narrow face, so a fan down to it is a wall between two
  // sheets: a rim above another sheet (§4.5) looks like a low step otherwise (on the uniform two
  // sheets at n = 4000 their rims' missed samples went 7.0 -> 9.7 % without this test, 7.9 % with).
  // A partial fan as the only umbrella never closes p, so this rule adds none to a bare point.
  bool ClosesOnPartialPlane(const LocalUmbrellas& l, const Onering& ring) const {
    if (!Closes(l, ring)) return false;
    for (int j = 0; j < ring.size; ++j)
      if (lender_[ring.ids[j]] && !Holds(l, ring.ids[j])) return false;
    return true;
  }

  // The closest neighbour of p, not yet `tried`, whose normal no umbrella of p (the faces'
  // normals `actual`) covers: among the lenders and their normals, or among the points whose
  // pass-1 ring is partial but flat and its normal. Marks every neighbour it looks at as tried.
  int ClosestUncovered(PointId p, const Eigen::Vector3d* actual, int count, bool lenders,
                       bool* tried) const {
    const PointId* nbrs = knn_.Row(p);
    const double cos_omega = std::cos(o_.omega);
    for (int i = 0; i < k_; ++i) {
      const PointId q = nbrs[i];
      if (tried[i] || (lender_[q] != 0) != lenders || (!lenders && !flat_[q])) continue;
      tried[i] = true;
      const Eigen::Vector3d n = (lenders ? lender_normal_[q] : estimate_[q]).cast<double>();
      bool covered = false;
      for (int a = 0; a < count && !covered; ++a) covered = std::abs(n.dot(actual[a])) > cos_omega;
      if (!covered) return i;
    }
    return -1;
  }

  // A sector about p in a plane: the directions counter-clockwise from `from` to `to`, widened by
  // `margin` on either side.
  struct Sector {
    Sector(const Eigen::Vector3d& p, const Eigen::Vector3d& normal, const Eigen::Vector3d& from,
           const Eigen::Vector3d& to, double margin)
        : P(p),
          frame(normal),
          begin(frame.Angle(from - p) - margin),
          span(CounterClockwise(frame.Angle(from - p), frame.Angle(to - p)) + 2 * margin) {}
    bool Holds(const Eigen::Vector3d& q) const {
      return CounterClockwise(begin, frame.Angle(q - P)) < span;
    }
    Eigen::Vector3d P;
    TangentFrame frame;
    double begin, span;
  };

  // Whether sample q lies in the open slot's sector `gap` of p's partial `ring` (not one of its
  // vertices) more than ω off the umbrella's plane (`actual`), the samples GapPlane fits; *d is
  // then the unit direction from p to q.
  bool SlotSample(PointId p, PointId q, const Onering& ring, const Sector& gap,
                  const Eigen::Vector3d& actual, Eigen::Vector3d* d) const {
    const Eigen::Vector3d& P = points_[p];
    const Eigen::Vector3d& Q = points_[q];
    if (Q == P || ring.Find(q) >= 0 || !gap.Holds(Q)) return false;
    *d = (Q - P).normalized();
    return std::abs(d->dot(actual)) >= std::sin(o_.omega);
  }

  // The plane through p of a single partial umbrella's open slot, when it stands more than ω on
  // the umbrella's faces (`actual`): fitted to the slot's two ends and the samples of Q_k off
  // the umbrella's plane by more than ω in the slot's sector `gap` (or of p's wider reach,
  // FindSlotReach, then through the slot's chord; their ids go to `far` when not in Q_k). On a CAD
  // tessellation every vertex of a flat face lies on its creases, so no neighbour lends the face's
  // plane; p on the crease sees the face only as far samples in its open slot. The sector is
  // widened by ω: at a right-angled crease the face projects onto the crease line in the umbrella's
  // plane. Samples on both sides of the umbrella's plane (at a low step, the top face beyond the
  // wall) are two candidate faces; the one turning furthest from the umbrella continues it (the
  // other folds back over it into a wedge).
  bool GapPlane(PointId p, const Onering& ring, const Eigen::Vector3d& actual,
                Eigen::Vector3d& normal, Sector& gap, bool& up, PointId* far = nullptr,
                int* num_far = nullptr) const {
    if (ring.IsComplete() || ring.size < 3) return false;
    const Eigen::Vector3d& P = points_[p];
    const Eigen::Vector3d &A = points_[ring.ids[ring.size - 1]], &B = points_[ring.ids[0]];
    gap = Sector(P, ring.normal, A, B, o_.omega);
    // Directions across the slot's chord: the umbrella's inward one and each side's.
    const Eigen::Vector3d chord = (B - A).normalized();
    auto across = [&](const Eigen::Vector3d& d) { return d - d.dot(chord) * chord; };
    Eigen::Vector3d inward = Eigen::Vector3d::Zero();
    for (int j = 1; j + 1 < ring.size; ++j)
      inward += across((points_[ring.ids[j]] - P).normalized());
    PointId inside[kMaxRing];
    int num_inside = 0;
    Eigen::Vector3d side[2] = {Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()};
    const double cos_omega = std::cos(o_.omega);
    // Q_k, or the wider reach FindSlotReach found for p; at most k samples in the slot.
    const PointId* reach = RowOf(reach_queries_, reach_, p);
    const PointId* nbrs = reach ? reach : knn_.Row(p);
    const int count = reach ? reach_.k : k_;
    for (int i = 0; i < count && num_inside < k_; ++i) {
      Eigen::Vector3d d;
      if (!SlotSample(p, nbrs[i], ring, gap, actual, &d)) continue;
      side[d.dot(actual) > 0] += across(d);
      inside[num_inside++] = nbrs[i];
    }
    if (num_inside == 0) return false;
    auto turn = [&](const Eigen::Vector3d& v) {
      return v.isZero() ? 2.0 : v.normalized().dot(inward);
    };
    up = turn(side[1]) < turn(side[0]);
    Eigen::Matrix3d scatter = Eigen::Matrix3d::Zero();
    auto add = [&](const Eigen::Vector3d& d) { scatter += d * d.transpose(); };
    add((A - P).normalized());
    add((B - P).normalized());
    int kept = 0;
    for (int i = 0; i < num_inside; ++i) {
      const Eigen::Vector3d d = (points_[inside[i]] - P).normalized();
      if ((d.dot(actual) > 0) != up) continue;
      add(d);
      inside[kept++] = inside[i];
    }
    if (!reach) {
      const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver(scatter);
      normal = solver.eigenvectors().col(0);
    } else if (kept > 0) {
      // Beyond Q_k the slot also sees the face past the wall's far crease, which from there
      // looks nearly coplanar with the wall (a face 0.1 wide seen from 0.4 away rises 14°): the
      // wall is the plane through the crease and the nearest far sample, and only the samples
      // within ω_t of it are the wall's.
      normal = chord.cross(points_[inside[0]] - P);
      if (!(normal.norm() > 0)) return false;  // the far sample on the chord's line
      normal.normalize();
      int on_wall = 0;
      for (int i = 0; i < kept; ++i)
        if (std::abs((points_[inside[i]] - P).normalized().dot(normal)) < std::sin(o_.omega_t))
          inside[on_wall++] = inside[i];
      kept = on_wall;
    }
    if (!(std::abs(normal.dot(actual)) < cos_omega)) return false;
    // A face, not a wall down to another sheet: no lender in the slot lies on another plane.
    // Beyond Q_k the far end of a wall is a crease whose row also runs beside the face below it,
    // where samples close their umbrellas as lenders (couplingdown A p26: 5 of the 16 nearest
    // samples in its slot); the wall is refused there when the nearest far sample is a lender or
    // half of them are.
    int off_plane_lenders = 0;
    for (int i = 0; i < kept; ++i) {
      if (!lender_[inside[i]] ||
          std::abs(lender_normal_[inside[i]].cast<double>().dot(normal)) >= cos_omega)
        continue;
      if (!reach || i == 0) return false;
      ++off_plane_lenders;
    }
    if (2 * off_plane_lenders >= kept) return false;
    if (far) {
      *num_far = 0;
      const PointId* row = knn_.Row(p);
      for (int i = 0; i < kept; ++i)
        if (std::find(row, row + k_, inside[i]) == row + k_) far[(*num_far)++] = inside[i];
    }
    return true;
  }

  // p's row of `rows`, the neighbours ComputeKnnOf found for the sorted `queries`, or nullptr
  // when p is not among them.
  static const PointId* RowOf(const std::vector<PointId>& queries, const KnnGraph& rows,
                              PointId p) {
    const auto it = std::lower_bound(queries.begin(), queries.end(), p);
    if (it == queries.end() || *it != p) return nullptr;
    return rows.Row(static_cast<PointId>(it - queries.begin()));
  }

  // Pass 2's points whose open slot may face a face beyond Q_k: a single partial umbrella after
  // pass 1b with no sample of Q_k more than ω off the umbrella's plane in its open slot (which
  // GapPlane would take). Their kSlotReach·k nearest neighbours are found for them only
  // (ComputeKnnOf), and GapPlane looks there instead. A rim of a CAD face lies at a crease whose
  // other face is a wall between two rows of vertices, and the wall's far row is often 30 and
  // more neighbours away (couplingdown A p26: its mesh ring's far vertices are its 35th and 36th
  // nearest); the rim across has the same empty slot, so both reach each other.
  void FindSlotReach(const Stage& s1) {
    FindWiderRows(kSlotReach * k_, &reach_queries_, &reach_, [&](PointId p) {
      if (lender_[p] || s1.u.umbrella_count[p] != 1) return false;
      LocalUmbrellas l;
      Load(s1, p, l);
      const Onering& ring = l.rings[0];
      if (ring.IsComplete() || ring.size < 3) return false;
      const Eigen::Vector3d actual = RingNormal(points_, p, ring);
      const Sector gap(points_[p], ring.normal, points_[ring.ids[ring.size - 1]],
                       points_[ring.ids[0]], o_.omega);
      const PointId* nbrs = knn_.Row(p);
      Eigen::Vector3d d;
      for (int i = 0; i < k_; ++i)
        if (SlotSample(p, nbrs[i], ring, gap, actual, &d)) return false;
      return true;
    });
  }

  // Pass 2, FindMultiumbrellas (Figure 5 lines 19–30, §4.4): partial umbrellas on the normals of
  // the closest trustworthy neighbours, for points with an open boundary or no umbrella.
  bool FindMultiUmbrellas(const Stage& s1, PointId p, LocalUmbrellas& out) {
    if (lender_[p]) return false;  // a single complete umbrella stays as it is
    Load(s1, p, out);
    const PointId* nbrs = knn_.Row(p);
    const Eigen::Vector3d& P = points_[p];
    const double sin_omega = std::sin(o_.omega);
    bool tried[kMaxRing] = {};
    bool gap_tried = false;
    PointId far[kMaxRing];
    int num_far = 0;
    Sector gap(P, Eigen::Vector3d::UnitZ(), P, P, 0);
    bool gap_up = false;
    // The normals the existing umbrellas' faces actually have (a reference normal can be tilted
    // when t_G spans two sheets).
    Eigen::Vector3d actual[kMaxUmbrellas];
    for (int a = 0; a < out.count; ++a) actual[a] = RingNormal(points_, p, out.rings[a]);
    while (out.count < kMaxUmbrellas) {
      if (out.count > 0 && !HasOpenBoundary(out)) break;
      int pick = ClosestUncovered(p, actual, out.count, true, tried);
      // No lender offers a new plane: a trusted neighbour whose pass-1 ring, partial, lies flat
      // on one plane lends that ring's normal (kept below only if it closes p). On a face
      // narrower than about two spacings (a thin blade's side, a low step) no sample has a
      // complete umbrella, so only such partial fans know the face's plane.
      const bool from_lender = pick >= 0;
      if (!from_lender) pick = ClosestUncovered(p, actual, out.count, false, tried);
      Eigen::Vector3d normal;
      if (pick >= 0) {
        const PointId t = nbrs[pick];
        normal = (from_lender ? lender_normal_[t] : estimate_[t]).cast<double>();
      } else if (gap_tried || out.count != 1 ||
                 !GapPlane(p, out.rings[0], actual[0], normal, gap, gap_up, far, &num_far)) {
        break;
      }
      gap_tried |= pick < 0;
      const double r_tg = r_tg_[p] > 0 || pick < 0 ? r_tg_[p] : r_tg_[nbrs[pick]];
      // The gap's plane may rest on samples beyond Q_k (FindSlotReach): they are candidates too.
      PointId pool[kMaxRing];
      int pool_size = 0;
      for (int i = 0; i < k_; ++i) pool[pool_size++] = nbrs[i];
      if (pick < 0)
        for (int i = 0; i < num_far && pool_size < kMaxRing; ++i) pool[pool_size++] = far[i];
      PointId cands[kMaxRing];
      int count = FilterNeighbours(points_, p, pool, pool_size, normal, r_tg, o_, cands);
      // Reject points admissible in an existing umbrella unless they lie on its boundary; a
      // point on the boundaries of two umbrellas cannot lie on a third (§4.4).
      int kept = 0;
      for (int c = 0; c < count; ++c) {
        const Eigen::Vector3d d = points_[cands[c]] - P;
        const double len = d.norm();
        bool reject = false;
        int on_boundaries = 0;
        for (int a = 0; a < out.count && !reject; ++a) {
          const Onering& r = out.rings[a];
          const bool end = IsEnd(r, cands[c]);
          on_boundaries += end;
          if (!end && std::abs(actual[a].dot(d)) < sin_omega * len) reject = true;
          if (!end && r.Find(cands[c]) >= 0) reject = true;
        }
        // The gap's plane spans only the open slot: beyond its ends lie other faces (a step's
        // top beside its wall) that would close a ring over p's own umbrella.
        if (pick < 0 && !IsEnd(out.rings[0], cands[c]) &&
            (!gap.Holds(points_[cands[c]]) || (actual[0].dot(d) > 0) != gap_up))
          reject = true;
        if (!reject && on_boundaries < 2) cands[kept++] = cands[c];
      }
      Onering ring = BuildOnering(points_, p, cands, kept, normal, r_tg, o_);
      // The γ test measures faces against p's own Gabriel radius, which p's nearest neighbours
      // set: at a crease sampled like CAD mesh vertices they lie along the crease and across it
      // on the densely sampled face (uniform-random samples: a close pair), while the lender's
      // face is sampled more sparsely and its faces at p open as "holes". At the lender's scale
      // (its Gabriel radius) they are kept, only where they close p with its other umbrellas: a
      // crease, not a fill reaching over a true hole (mannequin-devil B without that condition: 4
      // of its 139 true boundary points lost).
      if (ring.empty() && pick >= 0 && r_tg_[nbrs[pick]] > r_tg) {
        ring = BuildOnering(points_, p, cands, kept, normal, r_tg_[nbrs[pick]], o_);
        if (!ring.empty() && !Closes(out, ring)) ring = Onering();
      }
      if (ring.empty()) continue;
      if (FoldsBack(p, out, ring)) continue;
      if (!from_lender && !ClosesOnPartialPlane(out, ring)) continue;
      if (ring.IsComplete() && out.count > 0) {
        // A complete umbrella among partial ones: kept only if it is not the smallest (§4.4).
        int fewest = ring.size;
        for (int a = 0; a < out.count; ++a) fewest = std::min(fewest, out.rings[a].size);
        if (ring.size <= fewest) continue;
        out.count = 0;
      }
      actual[out.count] = RingNormal(points_, p, ring);
      out.rings[out.count++] = ring;
      if (ring.IsComplete()) break;
    }
    return true;
  }

  // Reverse ring index of a stage: reverse_[reverse_begin_[v] ..) are the points whose umbrellas
  // hold v, in umbrella order (one entry per umbrella, so an owner's entries are adjacent).
  void BuildReverseIndex(const Stage& s) {
    const std::size_t n = points_.size();
    reverse_begin_.assign(n + 1, 0);
    for (std::size_t u = 0; u < s.u.num_umbrellas(); ++u) {
      for (std::uint32_t j = s.u.ring_begin[u]; j < s.u.ring_begin[u + 1]; ++j)
        ++reverse_begin_[s.u.ring[j] + 1];
    }
    for (std::size_t v = 0; v < n; ++v) reverse_begin_[v + 1] += reverse_begin_[v];
    reverse_.resize(reverse_begin_[n]);
    std::vector<std::uint32_t> fill(reverse_begin_.begin(), reverse_begin_.end() - 1);
    for (std::size_t u = 0; u < s.u.num_umbrellas(); ++u) {
      for (std::uint32_t j = s.u.ring_begin[u]; j < s.u.ring_begin[u + 1]; ++j)
        reverse_[fill[s.u.ring[j]]++] = s.u.owner[u];
    }
  }

  // Per point after pass 2: how many neighbours have p as an unmatched boundary vertex; and who
  // holds p.
  void CountIncoming(const Stage& s2) {
    BuildReverseIndex(s2);
    RecountIncoming(s2);
  }
  // The incoming counts alone, of any stage.
  void RecountIncoming(const Stage& s2) {
    const std::size_t n = points_.size();
    incoming_.assign(n, 0);
    LocalUmbrellas l;
    for (std::size_t q = 0; q < n; ++q) {
      if (s2.u.umbrella_count[q] == 0) continue;
      const std::size_t u0 = s2.u.first_umbrella[q];
      bool any_partial = false;
      for (std::size_t a = 0; a < s2.u.umbrella_count[q]; ++a)
        any_partial |= !s2.u.IsComplete(u0 + a);
      if (!any_partial) continue;
      Load(s2, static_cast<PointId>(q), l);
      for (int a = 0; a < l.count; ++a) {
        const Onering& r = l.rings[a];
        if (r.IsComplete()) continue;
        for (PointId v : {r.ids[0], r.ids[r.size - 1]}) {
          if (IsOpenEndOf(l, a, v) && incoming_[v] < 255) ++incoming_[v];
        }
      }
    }
  }

  // Pass 3, EnforceBoundaries (Figure 5 lines 31–41, §4.5): boundary consistency through
  // reciprocal edges for points with a single umbrella.
  // Returns false when p keeps its umbrellas of pass 2 unchanged.
  bool EnforceBoundaries(const Stage& s2, PointId p, LocalUmbrellas& out) {
    if (lender_[p] && incoming_[p] < 2) return false;  // the common case: nothing to check
    Load(s2, p, out);
    if (out.count >= 2) {
      DropUnreciprocated(s2, p, out);
      return true;  // several partial umbrellas with consistent boundaries are accepted (§4.5)
    }
    if (out.count != 1) return false;
    Onering& ring = out.rings[0];
    const bool complete = ring.IsComplete();
    if (complete && incoming_[p] < 2) return false;
    if (!complete && !IsSpurious(s2, p, ring))
      return false;  // both boundary edges are reciprocated
    const PointId* nbrs = knn_.Row(p);
    // Neighbours whose umbrellas have p as an unmatched boundary vertex: incoming boundary edges.
    PointId incoming[kMaxRing];
    int num_incoming = 0;
    for (int i = 0; i < k_; ++i)
      if (HasOpenEndAt(s2, nbrs[i], p)) incoming[num_incoming++] = nbrs[i];

    if (complete) {
      // Case one (Figure 10c): a full one-ring but two incoming boundary edges. Between two of
      // them, neighbours without reciprocal edges are spurious: remove them and open there. Two
      // incoming edges next to each other bound a single face: it is opened when it is a rim face
      // (IsRimFace), the case of uneven rims.
      int pos[kMaxRing], num_pos = 0;
      for (int j = 0; j < ring.size; ++j)
        for (int i = 0; i < num_incoming; ++i)
          if (ring.ids[j] == incoming[i]) pos[num_pos++] = j;
      if (num_pos < 2) return false;
      int best = -1, best_count = 0;
      for (int c = 0; c < num_pos; ++c) {
        const int a = pos[c], b = pos[(c + 1) % num_pos];
        int non_reciprocal = 0;
        for (int j = (a + 1) % ring.size; j != b; j = (j + 1) % ring.size)
          non_reciprocal += !InRings(s2, ring.ids[j], p);
        if (b == (a + 1) % ring.size && IsRimFace(s2, p, ring.ids[a], ring.ids[b]))
          non_reciprocal = 1;
        if (non_reciprocal > best_count) {
          best_count = non_reciprocal;
          best = c;
        }
      }
      if (best < 0) return false;
      OpenBetween(ring, pos[best], pos[(best + 1) % num_pos], out);
      return true;
    }

    if (num_incoming >= 2) {
      // Case two with incoming boundary edges (Figure 10d): the boundary follows them; missing
      // reciprocal edges are added.
      PointId cands[2 * kMaxRing];
      int count = 0;
      for (int j = 0; j < ring.size; ++j) cands[count++] = ring.ids[j];
      for (int i = 0; i < num_incoming; ++i)
        if (ring.Find(incoming[i]) < 0 && count < kMaxRing) cands[count++] = incoming[i];
      Onering fan = SortedFan(points_, p, cands, count, ring.normal);
      if (fan.size < 3) return false;
      // The old gap lies between the old end and start; open the incoming pair around it.
      const int old_end = fan.Find(ring.ids[ring.size - 1]);
      if (old_end < 0) return false;
      auto is_incoming = [&](PointId v) {
        for (int i = 0; i < num_incoming; ++i)
          if (incoming[i] == v) return true;
        return false;
      };
      int a = old_end;
      for (int s = 0; s < fan.size && !is_incoming(fan.ids[a]); ++s)
        a = (a + fan.size - 1) % fan.size;
      int b = (old_end + 1) % fan.size;
      for (int s = 0; s < fan.size && !is_incoming(fan.ids[b]); ++s) b = (b + 1) % fan.size;
      if (a == b || !is_incoming(fan.ids[a]) || !is_incoming(fan.ids[b])) return false;
      OpenBetween(fan, a, b, out);
      return true;
    }

    // Case two without incoming boundary edges (Figure 10b): an isolated, spurious boundary,
    // filled with the reciprocal edges: the points whose umbrellas hold p. The paper looks for
    // them in Q_k(p) only; on anisotropic sampling they often lie outside it (kNN is not
    // symmetric), so every point that holds p counts.
    PointId cands[kMaxRing];
    const int count = RingAndHolders(p, ring, cands);
    Onering filled = SortedFan(points_, p, cands, count, ring.normal);
    if (filled.NumFaces() >= ring.NumFaces()) ring = FlipToDelaunay(points_, p, filled);
    return true;
  }

  // Makes p's single umbrella the vertices b, ..., a of `fan` (walking from b around to a) with
  // the slot a → b open, the largest fan of what is left. `fan` may be out.rings[0] itself.
  static void OpenBetween(const Onering& fan, int a, int b, LocalUmbrellas& out) {
    PointId ids[kMaxRing];
    std::uint8_t open[kMaxRing];
    int m = 0;
    for (int j = b;; j = (j + 1) % fan.size) {
      ids[m] = fan.ids[j];
      open[m++] = j == a;
      if (j == a) break;
    }
    const Eigen::Vector3d normal = fan.normal;
    out.rings[0] = KeepLargestFan(ids, open, m, normal);
    out.count = out.rings[0].empty() ? 0 : 1;
  }

  // Pass 4b: pass 3's rim faces once more, on pass 4's umbrellas: pass 4 changes the rim points'
  // umbrellas (fills, bridges), after which more points have two incoming edges around a rim face
  // (cloud B of the mesh list, open meshes: 34.7 % of the boundary points missed with pass 3's
  // rim faces alone, 31.2 % with pass 4b too; the uniform hemisphere, n = 4000: 3.4 and 2.5 %).
  // Needs RecountIncoming on `s`. Returns false when p keeps its umbrellas.
  bool OpenRimFaces(const Stage& s, PointId p, LocalUmbrellas& out) const {
    if (incoming_[p] < 2 || s.u.umbrella_count[p] != 1) return false;
    Load(s, p, out);
    const Onering& ring = out.rings[0];
    if (!ring.IsComplete()) return false;
    bool incoming[kMaxRing];  // each ring vertex's umbrellas read once
    for (int j = 0; j < ring.size; ++j) incoming[j] = HasOpenEndAt(s, ring.ids[j], p);
    for (int j = 0; j < ring.size; ++j) {
      const int next = (j + 1) % ring.size;
      if (incoming[j] && incoming[next] && IsRimFace(s, p, ring.ids[j], ring.ids[next])) {
        OpenBetween(ring, j, next, out);
        return true;
      }
    }
    return false;
  }

  // The fill candidates of §4.5 and pass 4: the ring's vertices, then every point whose umbrella
  // holds p (reverse index), each once, at most kMaxRing. Returns their number.
  int RingAndHolders(PointId p, const Onering& ring, PointId* cands) const {
    int count = 0;
    for (int j = 0; j < ring.size; ++j) cands[count++] = ring.ids[j];
    for (std::uint32_t r = reverse_begin_[p]; r < reverse_begin_[p + 1] && count < kMaxRing; ++r) {
      const PointId q = reverse_[r];
      if (std::find(cands, cands + count, q) == cands + count) cands[count++] = q;
    }
    return count;
  }

  // A partial umbrella none of whose own vertices (those it does not share as boundary vertices
  // with another umbrella of p) has p in its umbrellas lies on another sheet: a spurious
  // reciprocal configuration (§4.5), typically from a Gabriel triangle spanning two close sheets
  // at a boundary. Such umbrellas are removed.
  void DropUnreciprocated(const Stage& s2, PointId p, LocalUmbrellas& out) const {
    bool keep[kMaxUmbrellas];
    int kept = 0;
    for (int a = 0; a < out.count; ++a) {
      const Onering& r = out.rings[a];
      int own = 0, reciprocal = 0;
      PointId last_own = 0;
      for (int j = 0; j < r.size; ++j) {
        bool shared = false;
        for (int b = 0; b < out.count && !shared; ++b)
          shared = b != a && IsEnd(out.rings[b], r.ids[j]);
        if (shared) continue;
        ++own;
        last_own = r.ids[j];
        reciprocal += InRings(s2, r.ids[j], p);
      }
      // A single own vertex cannot show reciprocity reliably (a corner's third umbrella often
      // has one); it must at least lie on a patch facing like the umbrella (pass 1's normal).
      bool facing = true;
      if (own == 1 && reciprocal == 0 && estimate_[last_own].squaredNorm() > 0) {
        facing = std::abs(RingNormal(points_, p, r).dot(estimate_[last_own].cast<double>())) >
                 std::cos(o_.omega);
      }
      keep[a] = (own < 2 && facing) || reciprocal > 0;
      kept += keep[a];
    }
    if (kept == 0 || kept == out.count) return;
    int n = 0;
    for (int a = 0; a < out.count; ++a)
      if (keep[a]) out.rings[n++] = out.rings[a];
    out.count = n;
  }

  // Pass 4 (ours; §4.5's fill of isolated spurious boundaries, carried further): open boundaries
  // that the neighbours' own umbrellas close. On coarse or anisotropic sampling (mesh vertices)
  // the ω filter and triangle removal leave wedges open at p that its neighbours close on their
  // side, and such boundaries are reciprocated among neighbours as badly off as p, so pass 3
  // keeps them. The ways, tried in turn:
  // - a single partial umbrella is filled from the points whose umbrellas hold p when their
  //   sorted fan closes with no angular gap over kFillGap (at a true boundary the points holding
  //   p lie on one side, leaving a gap near π; π/2 keeps the rims of uniform-random disks);
  // - any umbrella's open end is bridged with faces the neighbours hold (BridgeFromFaces);
  // - two partial umbrellas whose open ends face each other across a crease are joined
  //   (JoinAcrossCrease), two that split one coarse patch are merged (MergeSplitPatch), and a
  //   single partial umbrella still open towards another patch is closed across the crease
  //   (CloseCreaseGap).
  // Returns false when p keeps its umbrellas.
  static constexpr double kFillGap = kPi / 2;
  bool FillFromHolders(const Stage& s, PointId p, LocalUmbrellas& out) const {
    if (s.u.umbrella_count[p] == 0) return false;
    Load(s, p, out);
    if (!HasOpenBoundary(out)) return false;
    if (out.count == 1) {
      Onering& ring = out.rings[0];
      PointId cands[kMaxRing];
      const int count = RingAndHolders(p, ring, cands);
      const Eigen::Vector3d normal = RingNormal(points_, p, ring);
      const Onering filled = SortedFan(points_, p, cands, count, normal);
      if (filled.IsComplete() && MaxAngularGap(points_, p, filled, normal) <= kFillGap) {
        ring = FlipToDelaunay(points_, p, filled);
        return true;
      }
    }
    const bool bridged = BridgeFromFaces(s, p, out);
    const bool joined = JoinAcrossCrease(p, out);
    const bool merged = MergeSplitPatch(p, out);
    return CloseCreaseGap(s, p, out) || joined || bridged || merged;
  }

  // Pass 5 (ours; reciprocity as in §4.5): the rim edge (a, b) of each face (p, a, b) is a
  // Gabriel edge among the samples that reciprocate p. A sample q of Q_k(p) whose umbrellas hold p,
  // that no umbrella of p holds, that lies in the face's sector about p and sees a and b under an
  // angle over π/2, lies between a and b in p's one-ring: it is inserted there, the one seeing the
  // rim under the widest angle first. Such samples rise steeply from p's plane beside a crease or
  // on a coarsely sampled curved patch, so the ω filter dropped them, while their own umbrellas
  // hold p; p's ring then skipped the faces across the crease, and p left the silhouette where
  // the crease is the contour (cloud B of femur: SGS recall 0.561 against naive's 0.631). Without
  // the reciprocity, samples of a close sheet qualify too (fingers, two sheets). Open slots stay
  // open: boundaries do not change. Who holds p is read from the umbrellas as pass 4 left them. A
  // sample whose insertion would make a fin (pass 6) stays out.
  // `out` holds p's umbrellas; who holds p is read from `s`.
  bool InsertHiddenNeighbours(const Stage& s, PointId p, LocalUmbrellas& out) const {
    auto held = [&](PointId q) {  // whether q's umbrellas in `s` hold p
      const std::uint32_t first = s.u.first_umbrella[q];
      const auto begin = s.u.ring.begin() + s.u.ring_begin[first];
      const auto end = s.u.ring.begin() + s.u.ring_begin[first + s.u.umbrella_count[q]];
      return std::find(begin, end, p) != end;
    };
    auto own = [&](PointId q) {
      for (int a = 0; a < out.count; ++a)
        if (out.rings[a].Find(q) >= 0) return true;
      return false;
    };
    // The rim edges' diametral balls (centre, squared radius): a sample sees a rim edge under an
    // angle over π/2 only from inside its ball, and every ball lies within √2 times the farthest
    // ring vertex's distance of p. These rule out nearly every sample before its umbrellas are
    // read.
    Eigen::Vector3d centre[kMaxUmbrellas * kMaxRing];
    double radius2[kMaxUmbrellas * kMaxRing];
    int balls = 0;
    const Eigen::Vector3d& P = points_[p];
    double reach2 = 0;
    for (int a = 0; a < out.count; ++a) {
      const Onering& ring = out.rings[a];
      for (int j = 0; j < ring.size; ++j) {
        const Eigen::Vector3d& A = points_[ring.ids[j]];
        reach2 = std::max(reach2, 2 * (A - P).squaredNorm());
        if (ring.open[j]) continue;
        const Eigen::Vector3d& B = points_[ring.ids[(j + 1) % ring.size]];
        centre[balls] = 0.5 * (A + B);
        radius2[balls++] = 0.25 * (A - B).squaredNorm();
      }
    }
    if (balls == 0) return false;
    auto in_a_ball = [&](const Eigen::Vector3d& q) {
      for (int i = 0; i < balls; ++i)
        if ((q - centre[i]).squaredNorm() < radius2[i]) return true;
      return false;
    };
    // The candidates: reciprocating samples not yet in a ring. Each insertion makes new rim
    // edges, so once one sample qualifies against the present ones, all are candidates.
    const PointId* nbrs = knn_.Row(p);
    const double coincident2 =
        (points_[nbrs[k_ - 1]] - P).squaredNorm() * kCoincidentFraction * kCoincidentFraction;
    auto candidate = [&](PointId q, double d2) { return d2 > coincident2 && !own(q) && held(q); };
    bool any = false;
    for (int i = 0; i < k_ && !any; ++i) {
      const double d2 = (points_[nbrs[i]] - P).squaredNorm();
      if (d2 >= reach2) break;  // the row is sorted by distance
      any = in_a_ball(points_[nbrs[i]]) && candidate(nbrs[i], d2);
    }
    if (!any) return false;
    PointId cands[kMaxRing];
    int num_cands = 0;
    for (int i = 0; i < k_; ++i)
      if (candidate(nbrs[i], (points_[nbrs[i]] - P).squaredNorm())) cands[num_cands++] = nbrs[i];
    const double cos_omega = std::cos(o_.omega), sin_omega = std::sin(o_.omega);
    bool inserted = false;
    for (int a = 0; a < out.count; ++a) {
      Onering& ring = out.rings[a];
      while (ring.size < kMaxRing) {
        const Eigen::Vector3d normal = RingNormal(points_, p, ring);
        const TangentFrame frame(normal);
        int best_slot = -1, best_cand = -1;
        double best_cos = -kGabrielSlack;  // cos of the angle a-q-b: below 0 means over π/2
        for (int j = 0; j < ring.size; ++j) {
          if (ring.open[j]) continue;
          const Eigen::Vector3d& A = points_[ring.ids[j]];
          const Eigen::Vector3d& B = points_[ring.ids[(j + 1) % ring.size]];
          const double from = frame.Angle(A - P);
          const double span = CounterClockwise(from, frame.Angle(B - P));
          for (int c = 0; c < num_cands; ++c) {
            if (cands[c] == kNoPoint) continue;
            const Eigen::Vector3d& Q = points_[cands[c]];
            const Eigen::Vector3d qa = A - Q, qb = B - Q;
            const double cos_aqb = qa.dot(qb) / std::sqrt(qa.squaredNorm() * qb.squaredNorm());
            if (!(cos_aqb < best_cos)) continue;
            if (!(CounterClockwise(from, frame.Angle(Q - P)) < span)) continue;
            // Pass 6 would remove it again.
            if (IsFin(A - P, Q - P, normal, cos_omega, sin_omega) ||
                IsFin(Q - P, B - P, normal, cos_omega, sin_omega))
              continue;
            best_cos = cos_aqb;
            best_slot = j;
            best_cand = c;
          }
        }
        if (best_slot < 0) break;
        for (int j = ring.size; j > best_slot + 1; --j) {
          ring.ids[j] = ring.ids[j - 1];
          ring.open[j] = ring.open[j - 1];
        }
        ring.ids[best_slot + 1] = cands[best_cand];
        ring.open[best_slot + 1] = 0;
        ++ring.size;
        cands[best_cand] = kNoPoint;
        inserted = true;
      }
    }
    return inserted;
  }

  // Pass 6 (ours, an extension of §4.2's triangle removal): a fin is a face narrower than ω at p
  // that stands on the ring's plane at more than π/2 − ω: its two rim vertices lie in nearly one
  // direction from p, the farther one above or below the nearer. On mesh vertices a strip curved
  // across (a fillet, a fold of skin) is sampled finely across and coarsely along, and the ω
  // filter keeps two or three rows of it; §4.2's removal keeps such a face when the merged face
  // would fail as well (fins stack). A fin stands across the surface, so its facing follows the
  // side of its own plane the eye is on, and p straddled from most views (couplingdown A, the
  // vertices of a CAD part: exact SGS F1 0.413 without this pass, 0.489 with it). The farther
  // vertex leaves, the steepest fin first, judged against the ring normal of what is left, while
  // the ring keeps more than three vertices; a vertex on a boundary stays (the nearer one leaves
  // instead, or neither), so no boundary changes. Wider steep faces stay: beside a sharp crease
  // they join the two sides, and the silhouette crosses them there.
  bool RemoveFins(PointId p, LocalUmbrellas& l) const {
    const Eigen::Vector3d& P = points_[p];
    const double sin_omega = std::sin(o_.omega), cos_omega = std::cos(o_.omega);
    bool removed = false;
    for (int u = 0; u < l.count; ++u) {
      Onering& ring = l.rings[u];
      // Most rings have no face narrower than ω: they skip the ring normal's arctangents.
      bool narrow = false;
      for (int j = 0; j < ring.size && !narrow; ++j) {
        narrow = !ring.open[j] && IsNarrow(points_[ring.ids[j]] - P,
                                           points_[ring.ids[(j + 1) % ring.size]] - P, cos_omega);
      }
      while (narrow && ring.size > 3) {
        const Eigen::Vector3d normal = RingNormal(points_, p, ring);
        int doomed = -1;
        double steepest = sin_omega;  // |cos| of the steepest fin's tilt; fins are below sin ω
        for (int j = 0; j < ring.size; ++j) {
          if (ring.open[j]) continue;
          const int next = (j + 1) % ring.size;
          const Eigen::Vector3d a = points_[ring.ids[j]] - P, b = points_[ring.ids[next]] - P;
          if (!IsNarrow(a, b, cos_omega)) continue;
          const double tilt_cos = TiltCos(a, b, normal);
          if (!(tilt_cos < steepest)) continue;
          int v = a.squaredNorm() > b.squaredNorm() ? j : next;
          if (ring.IsBoundaryVertex(v)) v = v == j ? next : j;
          if (ring.IsBoundaryVertex(v)) continue;
          steepest = tilt_cos;
          doomed = v;
        }
        if (doomed < 0) break;
        // Both slots beside it are closed: the merged slot is a face.
        for (int j = doomed; j + 1 < ring.size; ++j) {
          ring.ids[j] = ring.ids[j + 1];
          ring.open[j] = ring.open[j + 1];
        }
        --ring.size;
        removed = true;
      }
    }
    return removed;
  }

  // Two partial umbrellas of p whose planes lie within 2ω of each other and that share at most
  // one boundary vertex are one patch of a coarsely sampled curved surface that the ω filter
  // split (mesh vertices of coarse organic models: femur A still had 161 spurious boundary
  // points with two or more umbrellas after the joins). When the sorted fan of their vertices
  // about the bisector of their normals closes (no angular gap over π), it replaces them. A
  // crease sharper than 2ω keeps its umbrellas; 2ω bounds coarse curvature in IsHeld
  // (onering.cc) too.
  bool MergeSplitPatch(PointId p, LocalUmbrellas& out) const {
    if (out.count != 2) return false;
    const Onering &r0 = out.rings[0], &r1 = out.rings[1];
    if (r0.IsComplete() || r1.IsComplete() || r0.size < 2 || r1.size < 2) return false;
    if (IsEnd(r1, r0.ids[0]) && IsEnd(r1, r0.ids[r0.size - 1])) return false;
    const Eigen::Vector3d n0 = RingNormal(points_, p, r0), n1 = RingNormal(points_, p, r1);
    if (!(n0.dot(n1) > std::cos(2 * o_.omega))) return false;
    const Eigen::Vector3d bisector = (n0 + n1).normalized();
    PointId cands[kMaxRing];
    int count = 0;
    for (int j = 0; j < r0.size; ++j) cands[count++] = r0.ids[j];
    for (int j = 0; j < r1.size && count < kMaxRing; ++j)
      if (r0.Find(r1.ids[j]) < 0) cands[count++] = r1.ids[j];
    const Onering fan = SortedFan(points_, p, cands, count, bisector);
    if (!fan.IsComplete()) return false;
    out.count = 1;
    out.rings[0] = FlipToDelaunay(points_, p, fan);
    return true;
  }

  // Two partial umbrellas of p on either side of a crease, whose open ends face each other across
  // it, are joined by the face between those ends (appended to the first), so that they share a
  // boundary vertex as §4.5 accepts. As for CloseCreaseGap, p lies beside the crease, and no
  // sample on the crease starts both fans. The face must chamfer the crease: its normal lies
  // within ω of the plane of the two umbrellas' normals (a face across a missing surface, such
  // as the bottom of an open box at a corner of its rim, has its normal across that plane), and
  // its new vertex lies in the first umbrella's angular gap about the bisector of the two
  // normals. The nearest such end is taken. Where the fans overlap instead, an open end of the
  // second lying inside the first's last face, that end replaces the first's own (femur A: 56 of
  // 372 spurious boundary points, man A 56 of 605).
  bool JoinAcrossCrease(PointId p, LocalUmbrellas& out) const {
    if (out.count < 2) return false;
    const Eigen::Vector3d& P = points_[p];
    const double sin_omega = std::sin(o_.omega);
    bool changed = false;
    for (int a = 0; a < out.count; ++a) {
      Onering& ra = out.rings[a];
      if (ra.IsComplete() || ra.size < 2 || ra.size >= kMaxRing) continue;
      const PointId from = ra.ids[ra.size - 1];  // the slot after a's last vertex is open
      if (!IsOpenEndOf(out, a, from)) continue;
      const Eigen::Vector3d na = RingNormal(points_, p, ra);
      PointId target = 0, inside = 0;
      double nearest = std::numeric_limits<double>::infinity(), nearest_inside = nearest;
      for (int b = 0; b < out.count; ++b) {
        const Onering& rb = out.rings[b];
        if (b == a || rb.IsComplete() || rb.size < 2) continue;
        const Eigen::Vector3d nb = RingNormal(points_, p, rb);
        const Eigen::Vector3d axis = na.cross(nb);
        if (!(axis.squaredNorm() > 0)) continue;
        // Angles about the bisector of the two normals: projected on a's own plane, the other
        // side of a sharp crease can fold over a's fan and its open end seem to lie inside it.
        if (!((na + nb).squaredNorm() > 0)) continue;
        const TangentFrame frame((na + nb).normalized());
        auto angle = [&](PointId v) { return frame.Angle(points_[v] - P); };
        const double last = angle(from), gap = CounterClockwise(last, angle(ra.ids[0]));
        // The angle of a's last face at p, for ends of b that lie inside it.
        const double last_face = CounterClockwise(angle(ra.ids[ra.size - 2]), last);
        for (const PointId v : {rb.ids[0], rb.ids[rb.size - 1]}) {
          if (!IsOpenEndOf(out, b, v) || ra.Find(v) >= 0) continue;
          const double ccw = CounterClockwise(last, angle(v));
          if (!(ccw < gap)) {
            // v lies inside a's last face: the two fans overlap past each other's open ends.
            if (ra.size >= 3 && 2 * kPi - ccw < last_face) {
              const double d = (points_[v] - points_[from]).squaredNorm();
              if (d < nearest_inside) nearest_inside = d, inside = v;
            }
            continue;
          }
          const Eigen::Vector3d face = (points_[from] - P).cross(points_[v] - P);
          if (!(face.squaredNorm() > 0)) continue;
          if (std::abs(face.normalized().dot(axis.normalized())) > sin_omega) continue;
          const double d = (points_[v] - points_[from]).squaredNorm();
          if (d < nearest) nearest = d, target = v;
        }
      }
      if (!(nearest < std::numeric_limits<double>::infinity())) {
        // Overlapping fans: a ends at b's end instead of its own, and the two share it.
        if (nearest_inside < std::numeric_limits<double>::infinity()) {
          ra.ids[ra.size - 1] = inside;
          changed = true;
        }
        continue;
      }
      ra.ids[ra.size] = target;
      ra.open[ra.size - 1] = 0;
      ra.open[ra.size] = 1;
      ++ra.size;
      changed = true;
    }
    if (changed) Orient(out);
    return changed;
  }

  // A single partial umbrella whose open slot faces, among Q_k(p), points whose umbrellas (in
  // `s`, the umbrellas as they stand) lie on planes more than ω from p's, is closed by the sorted
  // fan of its ring and the points of Q_k(p) in the slot. The surface goes on there, across a
  // crease: samples seldom lie on a crease, and one that lies off it by a fraction of the spacing
  // is too far from the other side's plane for an umbrella there (§4.4), while the ω filter and
  // removal keep the faces across it out of its own. Beyond a true boundary there are no samples;
  // samples beyond a rim that meet another surface (a T-junction of two parts) make the same
  // picture as a crease, and are closed too. It takes kCreaseWitnesses points of the other patch,
  // one of them with a single complete umbrella: one alone may be a sample whose own umbrella is
  // askew (near the rims of close sheets under noise). The others may be partial: on the vertices
  // of coarse meshes the far side of a crease is often a crease point too (man A: 463 -> 337
  // spurious boundary points when they count).
  static constexpr int kCreaseWitnesses = 2;
  bool CloseCreaseGap(const Stage& s, PointId p, LocalUmbrellas& out) const {
    if (out.count != 1) return false;
    Onering& ring = out.rings[0];
    if (ring.size < 2 || ring.NumFaces() != ring.size - 1) return false;  // one open slot
    int slot = 0;
    while (!ring.open[slot]) ++slot;
    const Eigen::Vector3d normal = RingNormal(points_, p, ring);
    const TangentFrame frame(normal);
    const Eigen::Vector3d& P = points_[p];
    // Counter-clockwise angle from the slot's first vertex, in [0, 2π).
    const double from = frame.Angle(points_[ring.ids[slot]] - P);
    auto angle = [&](PointId q) {
      const double a = frame.Angle(points_[q] - P) - from;
      return a < 0 ? a + 2 * kPi : a;
    };
    const double gap = angle(ring.ids[(slot + 1) % ring.size]);
    PointId cands[kMaxRing];
    int count = 0;
    for (int j = 0; j < ring.size; ++j) cands[count++] = ring.ids[j];
    const double cos_omega = std::cos(o_.omega);
    int complete = 0, partial = 0;  // witnesses of the other patch, by kind
    for (int i = 0; i < k_ && count < kMaxRing; ++i) {
      const PointId q = knn_.Row(p)[i];
      const double a = angle(q);
      if (!(a > 0 && a < gap) || ring.Find(q) >= 0) continue;
      cands[count++] = q;
      switch (Across(s, q, normal, cos_omega)) {
        case Witness::kComplete:
          ++complete;
          break;
        case Witness::kPartial:
          ++partial;
          break;
        case Witness::kNone:
          break;
      }
    }
    if (complete == 0 || complete + partial < kCreaseWitnesses) return false;
    const Onering closed = SortedFan(points_, p, cands, count, normal);
    if (!closed.IsComplete()) return false;
    ring = FlipToDelaunay(points_, p, closed);
    return true;
  }

  // Whether q's umbrellas in `s` all lie on planes more than acos(cos_omega) from `normal`: as a
  // single complete umbrella, or otherwise. Taken from the umbrellas as they stand, not pass 1's:
  // beside a crease the other side's samples are often completed by pass 4 itself (hence its
  // second round).
  enum class Witness { kNone, kPartial, kComplete };
  Witness Across(const Stage& s, PointId q, const Eigen::Vector3d& normal, double cos_omega) const {
    if (s.u.umbrella_count[q] == 0) return Witness::kNone;
    LocalUmbrellas l;
    Load(s, q, l);
    for (int a = 0; a < l.count; ++a)
      if (!(std::abs(RingNormal(points_, q, l.rings[a]).dot(normal)) < cos_omega))
        return Witness::kNone;
    return l.count == 1 && l.rings[0].IsComplete() ? Witness::kComplete : Witness::kPartial;
  }

  // The adjacencies about p that the umbrellas holding p assert: a face (q, x, p) of an umbrella
  // of q makes q and x consecutive in p's ring.
  struct Adjacency {
    int count = 0;
    PointId a[2 * kMaxRing], b[2 * kMaxRing];
  };
  void FaceAdjacencies(const Stage& s, PointId p, Adjacency& adj) const {
    adj.count = 0;
    auto add = [&](PointId x, PointId y) {
      if (adj.count < 2 * kMaxRing) {
        adj.a[adj.count] = x;
        adj.b[adj.count++] = y;
      }
    };
    for (std::uint32_t r = reverse_begin_[p]; r < reverse_begin_[p + 1]; ++r) {
      const PointId q = reverse_[r];
      // reverse_ has one entry per umbrella of q, adjacent: visit q's umbrellas once.
      if (r > reverse_begin_[p] && reverse_[r - 1] == q) continue;
      const std::size_t u0 = s.u.first_umbrella[q];
      for (std::size_t u = u0; u < u0 + s.u.umbrella_count[q]; ++u) {
        const std::uint32_t b = s.u.ring_begin[u], m = s.u.ring_begin[u + 1] - b;
        if (m < 2) continue;
        for (std::uint32_t j = 0; j < m; ++j) {
          if (s.u.ring[b + j] != p) continue;
          const std::uint32_t prev = (j + m - 1) % m, next = (j + 1) % m;
          if (!s.u.open[b + prev]) add(q, s.u.ring[b + prev]);
          if (!s.u.open[b + j]) add(q, s.u.ring[b + next]);
        }
      }
    }
  }

  // Bridges open ends of p's umbrellas with the faces p's neighbours hold (FaceAdjacencies): a
  // chain of adjacencies from an open end of umbrella a, through points no umbrella of p holds,
  // to an open end of a (its other end) or of another umbrella is a wedge of the surface that
  // p's own construction left out (ω filter, triangle removal, a multi-umbrella stopping short
  // of the crease) while the points on it triangulated it. The chain's faces extend umbrella a.
  // Beyond a true boundary there are no samples, hence no faces to bridge with. Guards: the
  // chain's new points lie in a's angular gap on a's plane; closing a single umbrella takes at
  // least one new point (the open slot's own face was refused by p's tests) and a ring of two
  // faces or more (one face does not fix the plane), and turns counter-clockwise through the gap
  // by steps under π.
  bool BridgeFromFaces(const Stage& s, PointId p, LocalUmbrellas& out) const {
    Adjacency adj;
    FaceAdjacencies(s, p, adj);
    if (adj.count == 0) return false;
    bool changed = false;
    for (int round = 0; round < 2 * kMaxUmbrellas; ++round) {
      bool bridged = false;
      for (int a = 0; a < out.count && !bridged; ++a) {
        Onering& r = out.rings[a];
        if (r.IsComplete() || r.size < 2) continue;
        for (int side = 0; side < 2 && !bridged; ++side) {
          const PointId from = side == 0 ? r.ids[r.size - 1] : r.ids[0];
          if (!IsOpenEndOf(out, a, from)) continue;
          Bridge bridge;
          if (!FindBridge(p, out, a, side, adj, bridge)) continue;
          const int add = bridge.len + (bridge.umbrella != a);  // the target is new to a
          if (r.size + add > kMaxRing) continue;
          if (bridge.umbrella == a) {
            // Closes the ring: the chain follows its last vertex.
            std::copy(bridge.chain, bridge.chain + bridge.len, r.ids + r.size);
            r.size += bridge.len;
            std::fill(r.open, r.open + r.size, 0);
          } else if (side == 0) {
            // The chain and the target follow the last vertex; the open slot stays last.
            std::copy(bridge.chain, bridge.chain + add, r.ids + r.size);
            r.size += add;
            std::fill(r.open, r.open + r.size, 0);
            r.open[r.size - 1] = 1;
          } else {
            // The chain, reversed, and the target precede the first vertex.
            std::copy_backward(r.ids, r.ids + r.size, r.ids + r.size + add);
            std::copy_backward(r.open, r.open + r.size, r.open + r.size + add);
            for (int i = 0; i < add; ++i) r.ids[add - 1 - i] = bridge.chain[i];
            std::fill(r.open, r.open + add, 0);
            r.size += add;
          }
          bridged = changed = true;
        }
      }
      if (!bridged) break;
    }
    if (changed) Orient(out);
    return changed;
  }

  static constexpr int kMaxBridge = 4;  // new points in one bridge
  struct Bridge {
    int len = -1;       // new points, chain[0 .. len)
    int umbrella = -1;  // the umbrella whose open end chain[len] is
    PointId chain[kMaxBridge + 1];
  };
  // The state of FindBridge's depth-first search.
  struct BridgeSearch {
    const LocalUmbrellas* l;
    int a;
    bool single;
    PointId from;
    const Adjacency* adj;
    Eigen::Vector3d p;
    TangentFrame frame{Eigen::Vector3d::UnitZ()};  // a's plane
    double last_angle, gap;  // a's gap: counter-clockwise from its last vertex, this wide
    PointId path[kMaxBridge];
    Bridge* best;
    int steps = 0;  // adjacencies examined so far, at most kMaxBridgeSteps
  };
  // Bounds one search: the chains through a point's adjacencies grow with the fourth power of
  // their number, and crowded or duplicated samples could make that large.
  static constexpr int kMaxBridgeSteps = 4096;
  // Whether some umbrella of l has the face (p, x, y).
  static bool HasFace(const LocalUmbrellas& l, PointId x, PointId y) {
    for (int u = 0; u < l.count; ++u)
      if (HasFace(l.rings[u], x, y)) return true;
    return false;
  }
  double Angle(const BridgeSearch& b, PointId v) const { return b.frame.Angle(points_[v] - b.p); }
  static double CounterClockwise(double from, double to) {
    double g = to - from;
    while (g <= 0) g += 2 * kPi;
    return g;
  }
  // The shortest chain from open end `from` of umbrella a (its last vertex when side is 0) to an
  // open end: a's other end for a single umbrella (side 0 only), any open end of another
  // umbrella otherwise. Writes the new points, then the target, to bridge.chain.
  bool FindBridge(PointId p, const LocalUmbrellas& l, int a, int side, const Adjacency& adj,
                  Bridge& bridge) const {
    const Onering& r = l.rings[a];
    BridgeSearch b;
    b.l = &l;
    b.a = a;
    b.single = l.count == 1;
    if (b.single && (side != 0 || r.NumFaces() < 2)) return false;
    b.from = side == 0 ? r.ids[r.size - 1] : r.ids[0];
    b.adj = &adj;
    b.p = points_[p];
    b.frame = TangentFrame(RingNormal(points_, p, r));
    b.last_angle = Angle(b, r.ids[r.size - 1]);
    b.gap = CounterClockwise(b.last_angle, Angle(b, r.ids[0]));
    b.best = &bridge;
    bridge.len = -1;
    Walk(b, p, b.from, 0, 0);
    return bridge.len >= 0;
  }
  void Walk(BridgeSearch& b, PointId p, PointId v, double turned, int depth) const {
    Bridge& best = *b.best;
    if (best.len >= 0 && depth >= best.len) return;
    const LocalUmbrellas& l = *b.l;
    const Onering& r = l.rings[b.a];
    for (int e = 0; e < b.adj->count && b.steps < kMaxBridgeSteps; ++e, ++b.steps) {
      PointId w;
      if (b.adj->a[e] == v) {
        w = b.adj->b[e];
      } else if (b.adj->b[e] == v) {
        w = b.adj->a[e];
      } else {
        continue;
      }
      if (w == p || w == b.from || HasFace(l, v, w)) continue;
      double step = 0;
      if (b.single) {
        step = CounterClockwise(Angle(b, v), Angle(b, w));
        if (step >= kPi || turned + step > b.gap + 1e-9) continue;
      }
      // Is w an open end the chain may end at?
      int target = -1;
      if (b.single) {
        if (w == r.ids[0] && depth > 0) target = b.a;
      } else {
        for (int u = 0; u < l.count && target < 0; ++u)
          if (u != b.a && IsOpenEndOf(l, u, w) && r.Find(w) < 0) target = u;
      }
      if (target >= 0) {
        if (best.len < 0 || depth < best.len) {
          best.len = depth;
          best.umbrella = target;
          std::copy(b.path, b.path + depth, best.chain);
          best.chain[depth] = w;
        }
        continue;
      }
      if (depth == kMaxBridge || std::find(b.path, b.path + depth, w) != b.path + depth) continue;
      if (Holds(l, w)) continue;
      if (!b.single && !(CounterClockwise(b.last_angle, Angle(b, w)) < b.gap)) continue;
      b.path[depth] = w;
      Walk(b, p, w, turned + step, depth + 1);
    }
  }

  // Orders a point's umbrellas by size (the main one first) and orients them consistently
  // through shared boundary vertices: a vertex that starts one fan must end the other.
  static void Orient(LocalUmbrellas& l) {
    std::stable_sort(l.rings, l.rings + l.count, [](const Onering& a, const Onering& b) {
      return a.NumFaces() > b.NumFaces();
    });
    if (l.count < 2) return;
    bool done[kMaxUmbrellas] = {true, false, false};
    for (int round = 0; round < l.count; ++round) {
      for (int a = 0; a < l.count; ++a) {
        if (!done[a]) continue;
        const Onering& ra = l.rings[a];
        for (int b = 0; b < l.count; ++b) {
          if (done[b]) continue;
          Onering& rb = l.rings[b];
          const PointId a_start = ra.ids[0], a_end = ra.ids[ra.size - 1];
          const PointId b_start = rb.ids[0], b_end = rb.ids[rb.size - 1];
          const bool same = a_start == b_start || a_end == b_end;
          const bool opposite = a_start == b_end || a_end == b_start;
          if (!same && !opposite) continue;
          if (same && !opposite) {
            std::reverse(rb.ids, rb.ids + rb.size);
            rb.normal = -rb.normal;
          }
          done[b] = true;
        }
      }
    }
  }

  // Per point, each written only by the point's own task.
  std::vector<double> r_tg_;
  std::vector<std::uint8_t> trusted_;
  std::vector<std::uint8_t> lender_;            // pass 1 made a single complete umbrella
  std::vector<Eigen::Vector3f> lender_normal_;  // ... and this is its normal
  std::vector<Eigen::Vector3f> estimate_;       // pass 1's normal of every trusted point
  std::vector<std::uint8_t> revisit_;           // pass 1b builds the point's ring again
  std::vector<std::uint8_t> flat_;  // pass 1's ring has every face within ω of estimate_ (a plane)
  std::vector<std::uint8_t> first_lender_;  // lender_ as pass 1 left it (pass 1b changes lender_)
  std::vector<std::uint32_t> rknn_begin_;   // reverse kNN of pass 1b (BuildReverseKnn)
  std::vector<PointId> rknn_;
  std::vector<PointId> wide_queries_;  // pass 1b's points with Q_2k (FindWideNeighbourhoods), by id
  KnnGraph wide_;                      // ... and their Q_2k, a row each
  std::vector<PointId> reach_queries_;  // pass 2's points that look beyond Q_k (FindSlotReach)
  KnnGraph reach_;                      // ... and their kSlotReach·k nearest, a row each
  std::vector<std::uint8_t> changed_;   // pass 3 changed the point's umbrellas

 private:
  bool InRings(const Stage& s, PointId q, PointId p) const {
    const std::size_t u0 = s.u.first_umbrella[q];
    for (std::size_t a = 0; a < s.u.umbrella_count[q]; ++a) {
      const std::size_t u = u0 + a;
      for (std::uint32_t j = s.u.ring_begin[u]; j < s.u.ring_begin[u + 1]; ++j)
        if (s.u.ring[j] == p) return true;
    }
    return false;
  }
  bool HasOpenEndAt(const Stage& s, PointId q, PointId p) const {
    if (s.u.umbrella_count[q] == 0) return false;
    LocalUmbrellas l;
    Load(s, q, l);
    for (int a = 0; a < l.count; ++a)
      if (IsOpenEndOf(l, a, p)) return true;
    return false;
  }
  // The face (p, a, b) of a complete umbrella, whose ends both have p as a boundary vertex of
  // their own (incoming edges), is a rim face when neither a nor b holds it, its angle at p is
  // over π/2 and no neighbour of a or b lies beyond the edge a–b: its circumcentre, the Voronoi
  // vertex of p, a and b, then lies past a–b, off the sampled surface, so the restricted Delaunay
  // triangulation leaves the face out and p on the boundary. Uneven rims (uniform-random
  // sampling) have such points a little inside the rim's samples. Beyond a–b means within 60° of
  // the face's outward direction across a–b, nearer than 1.5 |pa| or |pb| to the edge's midpoint:
  // on a closed surface the neighbours across a spurious gap lie there.
  bool IsRimFace(const Stage& s, PointId p, PointId a, PointId b) const {
    const Eigen::Vector3d& P = points_[p];
    const Eigen::Vector3d& A = points_[a];
    const Eigen::Vector3d& B = points_[b];
    if ((A - P).dot(B - P) >= 0) return false;
    LocalUmbrellas l;
    Load(s, a, l);
    if (HasFace(l, p, b)) return false;
    Load(s, b, l);
    if (HasFace(l, p, a)) return false;
    const Eigen::Vector3d mid = 0.5 * (A + B), ab = B - A;
    const Eigen::Vector3d normal = ab.cross(P - A);
    if (normal.squaredNorm() == 0) return false;
    Eigen::Vector3d out = normal.cross(ab).normalized();
    if (out.dot(P - mid) > 0) out = -out;
    const double reach = 1.5 * std::max((A - P).norm(), (B - P).norm());
    for (const PointId e : {a, b}) {
      for (int i = 0; i < k_; ++i) {
        const PointId x = knn_.Row(e)[i];
        if (x == p || x == a || x == b) continue;
        const Eigen::Vector3d v = points_[x] - mid;
        const double d = v.norm();
        if (d < reach && v.dot(out) > 0.5 * d) return false;
      }
    }
    return true;
  }
  // A partial umbrella whose boundary vertices do not have p on their boundaries in turn.
  bool IsSpurious(const Stage& s, PointId p, const Onering& ring) const {
    return !HasOpenEndAt(s, ring.ids[0], p) || !HasOpenEndAt(s, ring.ids[ring.size - 1], p);
  }

  const Points& points_;
  const KnnGraph& knn_;
  const UmbrellaOptions& o_;
  const int k_;
  const double cos_two_omega_;  // CurvedNeighbour's bounds
  const double sin_filter_;
  std::vector<std::uint8_t> incoming_;
  std::vector<std::uint32_t> reverse_begin_;  // the points whose umbrellas hold p (pass 3)
  std::vector<PointId> reverse_;
};

}  // namespace

void ValidateOptions(const UmbrellaOptions& o) {
  auto fail = [](const std::string& what) { throw Error(ErrorCode::kInvalidArgument, what); };
  if (o.k < 3 || o.k > kMaxRing)
    fail("k must be in [3, " + std::to_string(kMaxRing) + "], got " + std::to_string(o.k));
  if (!(o.omega > 0 && o.omega < kPi / 2)) fail("omega must be in (0, pi/2) radians");
  if (!(o.omega_t >= 0 && o.omega_t < o.omega)) fail("omega_t must be in [0, omega) radians");
  if (!(o.phi > kPi / 2 && o.phi <= kPi)) fail("phi must be in (pi/2, pi] radians");
  if (!(o.gamma >= 1 && std::isfinite(o.gamma))) fail("gamma must be a finite number >= 1");
  if (o.jet_smoothing < 0 || o.jet_smoothing > kMaxJetSmoothing)
    fail("jet_smoothing must be in [0, " + std::to_string(kMaxJetSmoothing) + "] rounds, got " +
         std::to_string(o.jet_smoothing));
  if (o.threads < 0) fail("threads must be >= 0");
}

bool Umbrellas::IsComplete(std::size_t u) const {
  const std::uint32_t b = ring_begin[u], e = ring_begin[u + 1];
  if (e - b < 3) return false;
  for (std::uint32_t j = b; j < e; ++j)
    if (open[j]) return false;
  return true;
}

std::size_t Umbrellas::NumFaces(std::size_t u) const {
  const std::uint32_t b = ring_begin[u], e = ring_begin[u + 1];
  if (e - b < 2) return 0;
  std::size_t faces = 0;
  for (std::uint32_t j = b; j < e; ++j) faces += !open[j];
  return faces;
}

std::size_t Umbrellas::MemoryBytes() const {
  return first_umbrella.capacity() * sizeof(std::uint32_t) + umbrella_count.capacity() +
         flags.capacity() + normals.capacity() * sizeof(Eigen::Vector3f) +
         ring_begin.capacity() * sizeof(std::uint32_t) + owner.capacity() * sizeof(PointId) +
         ring.capacity() * sizeof(PointId) + open.capacity();
}

UmbrellaStats ComputeStats(const Umbrellas& u) {
  UmbrellaStats s;
  s.points = u.num_points();
  s.umbrellas = u.num_umbrellas();
  for (std::size_t a = 0; a < u.num_umbrellas(); ++a) s.faces += u.NumFaces(a);
  for (std::size_t p = 0; p < s.points; ++p) {
    s.without_umbrella += u.umbrella_count[p] == 0;
    s.trusted += (u.flags[p] & kTrusted) != 0;
    s.boundary += (u.flags[p] & kBoundary) != 0;
    s.multi_umbrella += (u.flags[p] & kMultiUmbrella) != 0;
  }
  return s;
}

namespace {

// Whether a point (umbrellas l) has a boundary edge p–v that v confirms by lying on a boundary
// too (v has an open end of its own). A gap that the neighbours across it do not see is a
// sampling artefact of p alone, and p does not lie on a surface boundary. (Requiring v to have p
// itself as an open end loses boundary points where sparse rims make neighbours disagree, §4.5.)
bool HasConfirmedBoundary(const Stage& s, const LocalUmbrellas& l) {
  LocalUmbrellas m;
  for (int a = 0; a < l.count; ++a) {
    const Onering& r = l.rings[a];
    if (r.IsComplete() || r.size < 2) continue;
    for (PointId v : {r.ids[0], r.ids[r.size - 1]}) {
      if (!IsOpenEndOf(l, a, v) || s.u.umbrella_count[v] == 0) continue;
      Load(s, v, m);
      if (HasOpenBoundary(m)) return true;
    }
  }
  return false;
}

// Whether some point x of the segment a–b is strictly nearer to q than to every point of
// `others` (which holds a and b): q's Voronoi cell among them meets the segment. With
// x = a + t·(b − a), each condition |x − q|² < |x − s|² is linear in t:
// |a − q|² − |a − s|² + 2t·(b − a)·(s − q) < 0, so the t that satisfy all form an interval.
bool CellMeetsSegment(const Points& points, PointId q, PointId a, PointId b, const PointId* others,
                      int count) {
  const Eigen::Vector3d& Q = points[q];
  const Eigen::Vector3d& A = points[a];
  const Eigen::Vector3d d = points[b] - A;
  const double aq2 = (A - Q).squaredNorm();
  double lo = 0, hi = 1;
  for (int i = 0; i < count && lo < hi; ++i) {
    const PointId s = others[i];
    if (s == q) continue;
    const double c0 = aq2 - (A - points[s]).squaredNorm();
    const double c1 = 2 * d.dot(points[s] - Q);
    if (c1 > 0) {
      hi = std::min(hi, -c0 / c1);
    } else if (c1 < 0) {
      lo = std::max(lo, -c0 / c1);
    } else if (c0 >= 0) {
      hi = lo;
    }
  }
  return lo < hi;
}

// A point carries a curve when the curve crosses its Voronoi cell (§3, Figure 4). A boundary arc
// a–b (each end has the other as an unshared boundary vertex) can cross the cell of a point q
// that has no boundary edge: where the boundary is sampled unevenly, q's cell reaches past the
// arc's ends or between them (an angle over π/2 at q in the face (q, a, b) is one case, but q
// need not be a vertex of a face on the arc at all). So the k nearest neighbours of a and b are
// tested against the arc, with q's own k nearest neighbours and a, b as the competing samples,
// and flagged when their cell meets it. On uniform-random clouds these are a fifth of the true
// boundary points.
void MarkVoronoiBoundary(const Points& points, const KnnGraph& knn, const Stage& s,
                         std::vector<std::uint8_t>& flags) {
  const std::size_t n = points.size();
  std::vector<PointId> marked;
  LocalUmbrellas l, m;
  PointId tested[2 * kMaxRing];
  PointId others[kMaxRing + 2];
  for (std::size_t a = 0; a < n; ++a) {
    if (!(flags[a] & kBoundary)) continue;
    Load(s, static_cast<PointId>(a), l);
    for (int i = 0; i < l.count; ++i) {
      const Onering& r = l.rings[i];
      if (r.IsComplete() || r.size < 2) continue;
      for (PointId b : {r.ids[0], r.ids[r.size - 1]}) {
        if (b < a || !(flags[b] & kBoundary)) continue;  // each arc once, from its smaller end
        if (!IsOpenEndOf(l, i, b)) continue;
        Load(s, b, m);
        bool reciprocal = false;
        for (int j = 0; j < m.count && !reciprocal; ++j)
          reciprocal = IsOpenEndOf(m, j, static_cast<PointId>(a));
        if (!reciprocal) continue;
        int num_tested = 0;
        for (const PointId e : {static_cast<PointId>(a), b}) {
          for (int j = 0; j < knn.k; ++j) {
            const PointId q = knn.Row(e)[j];
            if (q == a || q == b || (flags[q] & kBoundary)) continue;
            if (std::find(tested, tested + num_tested, q) != tested + num_tested) continue;
            tested[num_tested++] = q;
            int count = 0;
            others[count++] = static_cast<PointId>(a);
            others[count++] = b;
            for (int t = 0; t < knn.k; ++t) others[count++] = knn.Row(q)[t];
            if (CellMeetsSegment(points, q, static_cast<PointId>(a), b, others, count))
              marked.push_back(q);
          }
        }
      }
    }
  }
  for (PointId q : marked) flags[q] |= kBoundary;
}

// Whether some sample of `row` (count ids), not in the ring, lies in the open slot of the partial
// ring (from its last vertex counter-clockwise to its first, about the ring's normal).
bool SlotHoldsASample(const Points& points, PointId p, const Onering& r, const PointId* row,
                      int count) {
  const Eigen::Vector3d& P = points[p];
  const TangentFrame frame(RingNormal(points, p, r));
  const double from = frame.Angle(points[r.ids[r.size - 1]] - P);
  const double span = Builder::CounterClockwise(from, frame.Angle(points[r.ids[0]] - P));
  for (int j = 0; j < count; ++j) {
    if (row[j] != p && r.Find(row[j]) < 0 &&
        Builder::CounterClockwise(from, frame.Angle(points[row[j]] - P)) < span)
      return true;
  }
  return false;
}

// Whether every open slot of p's umbrellas holds a sample of `row`.
bool EverySlotHoldsASample(const Points& points, const Stage& s, PointId p, const PointId* row,
                           int count) {
  LocalUmbrellas l;
  Load(s, p, l);
  for (int a = 0; a < l.count; ++a) {
    const Onering& r = l.rings[a];
    if (!r.IsComplete() && r.size >= 2 && !SlotHoldsASample(points, p, r, row, count)) return false;
  }
  return true;
}

// Boundary curves are closed, and a boundary shorter than the sampling can resolve is none: a
// tiny hole in a closed surface is a sampling artefact (the ω filter or triangle removal left a
// wedge open at a few points, and their neighbours confirm it, as badly off as they are). The
// flagged points are joined into pieces through their boundary edges (p–v, v an unshared open
// end of p that is flagged too); a piece loses its flags when it fits in one neighbourhood (every
// point of it among the k nearest neighbours of one of them) and every open slot of its points
// holds a sample of their k nearest neighbours, or else of their 2k nearest: the cloud goes on
// beyond the slot (on coarse or CAD tessellations the far side lies beyond the k nearest). At a
// rim the slot faces empty space, so a rim piece that the detection broke off (uniform-random
// rims) keeps its flags (the uniform hemisphere, n = 4000: 8 of its 236 rim samples, which the
// size test alone would drop). Closed meshes, cloud A: 1.7 % of the points spurious boundary
// without this rule, 1.1 % with it (man 2.0 → 0.7 %, femur 5.4 → 0.9 %); the synthetic rims lose
// no sample. Where a sheet ends on another sheet (a T-junction) the other sheet lies in the slot,
// so the pieces the detection leaves there go (b9_mesh, cloud A: 52.6 → 65.7 % of its boundary
// points missed).
void DropTinyBoundaries(const Points& points, const KnnGraph& knn, const Stage& s, int threads,
                        std::vector<std::uint8_t>& flags) {
  const std::size_t n = flags.size();
  std::vector<std::uint8_t> seen(n, 0);
  std::vector<PointId> piece, stack;
  // The points of the tiny pieces with an empty slot among the k nearest, piece after piece; each
  // piece ends at its entry of unsure_end.
  std::vector<PointId> unsure;
  std::vector<std::size_t> unsure_end;
  LocalUmbrellas l;
  for (std::size_t first = 0; first < n; ++first) {
    if (!(flags[first] & kBoundary) || seen[first]) continue;
    piece.clear();
    stack.assign(1, static_cast<PointId>(first));
    seen[first] = 1;
    while (!stack.empty()) {
      const PointId p = stack.back();
      stack.pop_back();
      piece.push_back(p);
      Load(s, p, l);
      for (int a = 0; a < l.count; ++a) {
        const Onering& r = l.rings[a];
        if (r.IsComplete() || r.size < 2) continue;
        for (const PointId v : {r.ids[0], r.ids[r.size - 1]}) {
          if (!IsOpenEndOf(l, a, v) || !(flags[v] & kBoundary) || seen[v]) continue;
          seen[v] = 1;
          stack.push_back(v);
        }
      }
    }
    if (piece.size() > static_cast<std::size_t>(knn.k) + 1) continue;
    const bool fits = std::any_of(piece.begin(), piece.end(), [&](PointId c) {
      const PointId* row = knn.Row(c);
      return std::all_of(piece.begin(), piece.end(), [&](PointId x) {
        return x == c || std::find(row, row + knn.k, x) != row + knn.k;
      });
    });
    if (!fits) continue;
    const bool beyond = std::all_of(piece.begin(), piece.end(), [&](PointId x) {
      return EverySlotHoldsASample(points, s, x, knn.Row(x), knn.k);
    });
    if (beyond) {
      for (const PointId x : piece) flags[x] &= ~kBoundary;
    } else {
      unsure.insert(unsure.end(), piece.begin(), piece.end());
      unsure_end.push_back(unsure.size());
    }
  }
  if (unsure.empty()) return;
  // Row i of `wide` belongs to unsure[i] (ComputeKnnOf caps 2k at n − 1 itself).
  const KnnGraph wide = ComputeKnnOf(points, knn, unsure, 2 * knn.k, threads);
  std::size_t begin = 0;
  for (const std::size_t end : unsure_end) {
    bool beyond = true;
    for (std::size_t i = begin; i < end && beyond; ++i)
      beyond =
          EverySlotHoldsASample(points, s, unsure[i], wide.Row(static_cast<PointId>(i)), wide.k);
    if (beyond)
      for (std::size_t i = begin; i < end; ++i) flags[unsure[i]] &= ~kBoundary;
    begin = end;
  }
}

// The passes on a cloud whose ids are already in spatial order (knn.spatial_order is the
// identity), so that neighbours' coordinates and umbrellas are close in memory.
Umbrellas BuildInSpatialOrder(const Points& points, const KnnGraph& knn,
                              const UmbrellaOptions& options, const ProgressFn& progress) {
  const std::size_t n = points.size();
  // Progress over the passes (1, 1b, 2, 3, the rounds of 4, 4b, the two sweeps of 5 with 6, and
  // the held fans as one), serialised; a false return cancels at the next block.
  std::atomic<bool> cancelled{false};
  std::mutex progress_mutex;
  std::size_t done = 0;
  const double total = (8.0 + kFillRounds) * std::max<std::size_t>(n, 1);
  auto report = [&](std::size_t count) {
    if (!progress) return;
    std::lock_guard<std::mutex> lock(progress_mutex);
    done += count;
    if (!progress(std::min(1.0, done / total))) cancelled = true;
  };

  Builder builder(points, knn, options);
  builder.r_tg_.assign(n, 0);
  builder.trusted_.assign(n, 0);
  builder.lender_.assign(n, 0);
  builder.lender_normal_.assign(n, Eigen::Vector3f::Zero());
  builder.estimate_.assign(n, Eigen::Vector3f::Zero());
  builder.revisit_.assign(n, 0);
  builder.flat_.assign(n, 0);
  builder.changed_.assign(n, 0);
  // Each pass reads the previous stage and writes into a spent one (RunPass's `recycled`).
  Stage s1 = RunPass(points, knn, nullptr, options.threads, cancelled, report, Stage(),
                     [&](PointId p, LocalUmbrellas& l) { return builder.CreateOnering(p, l); });
  builder.BuildReverseKnn();
  builder.BuildReverseIndex(s1);
  builder.FindWideNeighbourhoods(s1);
  builder.first_lender_ = builder.lender_;
  Stage spare = RunPass(points, knn, &s1, options.threads, cancelled, report, Stage(),
                        [&](PointId p, LocalUmbrellas& l) { return builder.Reconcile(s1, p, l); });
  std::swap(s1, spare);
  builder.rknn_ = std::vector<PointId>();
  builder.wide_queries_ = std::vector<PointId>();
  builder.wide_ = KnnGraph();
  builder.first_lender_ = std::vector<std::uint8_t>();
  builder.rknn_begin_ = std::vector<std::uint32_t>();
  builder.FindSlotReach(s1);
  Stage s2 =
      RunPass(points, knn, &s1, options.threads, cancelled, report, std::move(spare),
              [&](PointId p, LocalUmbrellas& l) { return builder.FindMultiUmbrellas(s1, p, l); });
  builder.reach_queries_ = std::vector<PointId>();
  builder.reach_ = KnnGraph();
  builder.CountIncoming(s2);
  Stage s3 = RunPass(points, knn, &s2, options.threads, cancelled, report, std::move(s1),
                     [&](PointId p, LocalUmbrellas& l) {
                       if (!builder.EnforceBoundaries(s2, p, l)) return false;
                       builder.changed_[p] = 1;
                       Builder::Orient(l);
                       return true;
                     });
  spare = std::move(s2);
  // Pass 4 runs twice: its rules read the neighbours' umbrellas (their faces, the witnesses
  // across a crease), and the first round completes many of those, above all beside creases. Who
  // holds p (the reverse index) is taken from pass 3 in both rounds: rebuilding it for the second
  // round cost 2 % more umbrella time and changed the mesh figures by a few tenths of a percent. A
  // third round changed closed A 2.6 -> 2.5 % only.
  builder.BuildReverseIndex(s3);
  for (int round = 0; round < kFillRounds; ++round) {
    Stage next = RunPass(points, knn, &s3, options.threads, cancelled, report, std::move(spare),
                         [&](PointId p, LocalUmbrellas& l) {
                           if (!builder.FillFromHolders(s3, p, l)) return false;
                           builder.changed_[p] = 1;
                           return true;
                         });
    spare = std::move(s3);
    s3 = std::move(next);
  }
  builder.RecountIncoming(s3);
  RunSparsePass(points, s3, options.threads, cancelled, report, [&](PointId p, LocalUmbrellas& l) {
    if (!builder.OpenRimFaces(s3, p, l)) return false;
    builder.changed_[p] = 1;
    return true;
  });
  // Pass 5 changes a few points in a thousand (uniform torus, n = 10^6: 632 slots inserted).
  // Pass 6 removes the fins in the same sweep, before and after the insertions: an insertion
  // moves the ring normal, and a removed fin vertex may lie hidden behind another umbrella's rim.
  // A sweep reads the umbrellas as they were before it: a sample that comes to hold p in the
  // sweep (p inserted into its ring) is seen by p in a second sweep, over the points the first
  // one's changed umbrellas hold (on the uniform CSG solid, n = 4000, one face in 24 000 still
  // hid such a sample after one sweep).
  std::vector<std::uint8_t> visit(n, 1), swept(n, 0);
  std::function<void(std::size_t)> sweep_report = report;
  auto sweep = [&] {
    RunSparsePass(points, s3, options.threads, cancelled, sweep_report,
                  [&](PointId p, LocalUmbrellas& l) {
                    if (!visit[p]) return false;
                    Load(s3, p, l);
                    bool changed = false;
                    for (int round = 0; round < kFinRounds; ++round) {
                      const bool removed = builder.RemoveFins(p, l);
                      const bool inserted = builder.InsertHiddenNeighbours(s3, p, l);
                      changed = changed || removed || inserted;
                      if (!inserted) break;
                    }
                    if (changed) builder.changed_[p] = swept[p] = 1;
                    return changed;
                  });
  };
  auto sweep_twice = [&] {
    sweep();
    std::fill(visit.begin(), visit.end(), 0);
    for (std::size_t u = 0; u < s3.u.num_umbrellas(); ++u) {
      if (!swept[s3.u.owner[u]]) continue;
      for (std::uint32_t j = s3.u.ring_begin[u]; j < s3.u.ring_begin[u + 1]; ++j)
        visit[s3.u.ring[j]] = 1;
    }
    sweep();
  };
  sweep_twice();

  std::vector<std::uint8_t> flags(n, 0);
  // Pass 1's estimates are spent: their memory takes the ring normals (fresh pages cost more than
  // writing every entry).
  std::vector<Eigen::Vector3f> normals = std::move(builder.estimate_);
  ParallelFor(n, options.threads, 4096, [&](std::size_t b, std::size_t e) {
    LocalUmbrellas l;
    for (std::size_t p = b; p < e; ++p) {
      std::uint8_t f = builder.trusted_[p] ? kTrusted : 0;
      if (builder.lender_[p] && !builder.changed_[p]) {
        // Still the single complete umbrella of pass 1.
        normals[p] = builder.lender_normal_[p];
        flags[p] = f;
        continue;
      }
      Load(s3, static_cast<PointId>(p), l);
      if (l.count >= 2) f |= kMultiUmbrella;
      if (l.count > 0 && HasConfirmedBoundary(s3, l)) f |= kBoundary;
      normals[p] = l.count > 0
                       ? Eigen::Vector3f(
                             RingNormal(points, static_cast<PointId>(p), l.rings[0]).cast<float>())
                       : Eigen::Vector3f::Zero();
      flags[p] = f;
    }
  });
  DropTinyBoundaries(points, knn, s3, options.threads, flags);
  MarkVoronoiBoundary(points, knn, s3, flags);

  // Held fans (held_faces.h), after the boundaries: their open ends are no boundary. They become
  // umbrellas of their points after the point's own; then passes 5 and 6 run once more where they
  // changed who holds whom: a fan links p to samples whose rings skipped p (pass 5 inserts p
  // there), and a fan face may be a fin.
  s3.u.flags = std::move(flags);  // FindHeldFans leaves boundary points alone
  const std::vector<HeldFan> fans = FindHeldFans(points, s3.u, options.omega, options.threads);
  flags = std::move(s3.u.flags);
  sweep_report = [](std::size_t) {};  // the held fans' sweeps count as part of their stage
  if (!fans.empty()) {
    Stage next = AppendFans(s3, fans, options.threads, std::move(spare));
    spare = std::move(s3);
    s3 = std::move(next);
    std::fill(visit.begin(), visit.end(), 0);
    std::fill(swept.begin(), swept.end(), 0);
    for (const HeldFan& f : fans) {
      visit[f.point] = 1;
      flags[f.point] |= kMultiUmbrella;
      for (const PointId q : f.ring) visit[q] = 1;
    }
    sweep_twice();
    // Ring normals of the points whose own ring the sweep changed.
    ParallelFor(n, options.threads, 4096, [&](std::size_t b, std::size_t e) {
      LocalUmbrellas l;
      for (std::size_t p = b; p < e; ++p) {
        if (!swept[p]) continue;
        Load(s3, static_cast<PointId>(p), l);
        normals[p] = RingNormal(points, static_cast<PointId>(p), l.rings[0]).cast<float>();
      }
    });
  }
  report(n);
  spare = Stage();
  Umbrellas result = std::move(s3.u);
  result.flags = std::move(flags);
  // The lenders' normals are spent: their memory takes the jet normals.
  JetNormals(points, result, normals, options.omega, options.threads, &builder.lender_normal_);
  result.normals = std::move(builder.lender_normal_);
  return result;
}

}  // namespace

Umbrellas BuildUmbrellas(const Points& points, const KnnGraph& knn, const UmbrellaOptions& options,
                         const ProgressFn& progress) {
  ValidateOptions(options);
  const std::size_t n = points.size();
  if (knn.spatial_order.size() != n || (n > 1 && knn.k < 1))
    throw Error(ErrorCode::kInvalidArgument, "kNN graph does not match the cloud");
  if (n > 1 && knn.k < std::min<int>(options.k, static_cast<int>(n) - 1))
    throw Error(ErrorCode::kInvalidArgument, "kNN graph has k = " + std::to_string(knn.k) +
                                                 " < options.k = " + std::to_string(options.k));

  // Work on a copy renumbered in spatial order (internal id i is point order[i]) and map the
  // result back to input ids: in input order nearly every neighbour access is a cache miss.
  const std::vector<PointId>& order = knn.spatial_order;
  const int k = std::min(options.k, knn.k);
  std::vector<PointId> rank(n);
  for (std::size_t i = 0; i < n; ++i) rank[order[i]] = static_cast<PointId>(i);
  Points sorted(n);
  KnnGraph local;
  local.k = k;
  local.neighbors.resize(n * k);
  local.spatial_order.resize(n);
  ParallelFor(n, options.threads, 8192, [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i) {
      sorted[i] = points[order[i]];
      local.spatial_order[i] = static_cast<PointId>(i);
      const PointId* row = knn.Row(order[i]);
      for (int j = 0; j < k; ++j) local.neighbors[i * k + j] = rank[row[j]];
    }
  });
  rank = std::vector<PointId>();
  // Two sheets closer than the sampling (a thin blade) share neighbourhoods: each point's row
  // keeps its own sheet's samples (layers.h).
  SeparateLayers(sorted, &local, options.omega, options.threads);
  Umbrellas u = BuildInSpatialOrder(sorted, local, options, progress);
  sorted = Points();
  local = KnnGraph();

  Umbrellas result;
  result.first_umbrella.resize(n);
  result.umbrella_count.resize(n);
  result.flags.resize(n);
  result.normals.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const PointId p = order[i];
    result.first_umbrella[p] = u.first_umbrella[i];
    result.umbrella_count[p] = u.umbrella_count[i];
    result.flags[p] = u.flags[i];
    result.normals[p] = u.normals[i];
  }
  for (PointId& o : u.owner) o = order[o];
  for (PointId& q : u.ring) q = order[q];
  result.ring_begin = std::move(u.ring_begin);
  result.owner = std::move(u.owner);
  result.ring = std::move(u.ring);
  result.open = std::move(u.open);
  return result;
}

}  // namespace ptsil
