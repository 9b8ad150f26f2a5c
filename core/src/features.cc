#include "ptsil/features.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <utility>

#include "ptsil/parallel.h"

namespace ptsil {
namespace {

// At most this many umbrellas per point (Umbrellas::umbrella_count's range).
constexpr int kMaxUmbrellasPerPoint = 3;

// sin of the smallest angle a face must have for its plane to count in a dihedral (15°).
constexpr double kWellShapedSin = 0.25881904510252074;

// The umbrellas renumbered in their (spatial) storage order, so that neighbours' data is close in
// memory: point r of this numbering owns umbrellas first[r] .. end[r] (points without umbrellas
// come last, in id order); rings hold these numbers.
struct Local {
  std::vector<PointId> id;                // per local number: the point id
  std::vector<std::uint32_t> first, end;  // per local number
  std::vector<Eigen::Vector3d> points;    // per local number
  std::vector<PointId> owner;             // Umbrellas::owner in local numbers
  std::vector<PointId> ring;              // Umbrellas::ring in local numbers
  std::vector<Eigen::Vector3d> normals;   // per umbrella: the unit area-weighted mean of its face
                                          // normals (slivers weigh little); zero without area
  std::vector<std::uint32_t> held_begin;  // per local number r: the umbrellas whose ring holds r,
  std::vector<std::uint32_t> held;        // ascending (an owner's umbrellas are adjacent)
};

Local Renumber(const Points& points, const Umbrellas& umbrellas, int threads) {
  const std::size_t n = umbrellas.num_points(), nu = umbrellas.num_umbrellas();
  Local l;
  constexpr PointId kNone = std::numeric_limits<PointId>::max();
  std::vector<PointId> local(n, kNone);
  l.id.reserve(n);
  l.first.reserve(n);
  l.end.reserve(n);
  for (std::size_t u = 0; u < nu; ++u) {
    const PointId p = umbrellas.owner[u];
    if (umbrellas.first_umbrella[p] != u) continue;
    local[p] = static_cast<PointId>(l.id.size());
    l.id.push_back(p);
    l.first.push_back(static_cast<std::uint32_t>(u));
    l.end.push_back(static_cast<std::uint32_t>(u + umbrellas.umbrella_count[p]));
  }
  for (PointId p = 0; p < n; ++p) {
    if (local[p] != kNone) continue;
    local[p] = static_cast<PointId>(l.id.size());
    l.id.push_back(p);
    l.first.push_back(static_cast<std::uint32_t>(nu));
    l.end.push_back(static_cast<std::uint32_t>(nu));
  }
  l.points.resize(n);
  ParallelFor(n, threads, 8192, [&](std::size_t begin, std::size_t end) {
    for (std::size_t r = begin; r < end; ++r) l.points[r] = points[l.id[r]];
  });
  l.ring.resize(umbrellas.ring.size());
  ParallelFor(l.ring.size(), threads, 16384, [&](std::size_t begin, std::size_t end) {
    for (std::size_t j = begin; j < end; ++j) l.ring[j] = local[umbrellas.ring[j]];
  });
  l.owner.resize(nu);
  ParallelFor(nu, threads, 16384, [&](std::size_t begin, std::size_t end) {
    for (std::size_t u = begin; u < end; ++u) l.owner[u] = local[umbrellas.owner[u]];
  });
  l.normals.resize(nu);
  ParallelFor(nu, threads, 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t u = begin; u < end; ++u) {
      const std::uint32_t b = umbrellas.ring_begin[u], m = umbrellas.ring_begin[u + 1] - b;
      const Eigen::Vector3d& o = l.points[local[umbrellas.owner[u]]];
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (std::uint32_t j = 0; j < m; ++j) {
        if (umbrellas.open[b + j]) continue;
        sum += (l.points[l.ring[b + j]] - o).cross(l.points[l.ring[b + (j + 1) % m]] - o);
      }
      const double len = sum.norm();
      l.normals[u] = len > 0 ? Eigen::Vector3d(sum / len) : Eigen::Vector3d::Zero();
    }
  });
  l.held_begin.assign(n + 1, 0);
  for (PointId q : l.ring) ++l.held_begin[q + 1];
  for (std::size_t r = 0; r < n; ++r) l.held_begin[r + 1] += l.held_begin[r];
  l.held.resize(l.ring.size());
  std::vector<std::uint32_t> next(l.held_begin.begin(), l.held_begin.end() - 1);
  for (std::size_t u = 0; u < nu; ++u) {
    for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1]; ++j) {
      l.held[next[l.ring[j]]++] = static_cast<std::uint32_t>(u);
    }
  }
  return l;
}

// The two smallest |cos| seen, i.e. the two largest unoriented angles.
struct TwoLargest {
  double first = 1, second = 1;
  void Add(double c) {
    if (c < first) {
      second = first;
      first = c;
    } else if (c < second) {
      second = c;
    }
  }
};

bool Holds(const Umbrellas& umbrellas, const Local& l, std::uint32_t u, PointId q) {
  for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1]; ++j) {
    if (l.ring[j] == q) return true;
  }
  return false;
}

// Largest |cos| between an umbrella of `own` (or any of p's when empty) and one of q's holding p
// (or any of q's when none does); negative when no pair has two normals.
double LinkCos(const Umbrellas& umbrellas, const Local& l, PointId p, const std::uint32_t* own,
               std::size_t own_count, PointId q) {
  std::uint32_t other[256];
  std::size_t other_count = 0;
  for (std::uint32_t u = l.first[q]; u < l.end[q]; ++u) {
    if (Holds(umbrellas, l, u, p)) other[other_count++] = u;
  }
  if (other_count == 0) {
    for (std::uint32_t u = l.first[q]; u < l.end[q]; ++u) other[other_count++] = u;
  }
  const std::size_t count = own_count == 0 ? l.end[p] - l.first[p] : own_count;
  double best = -1;
  for (std::size_t i = 0; i < count; ++i) {
    const Eigen::Vector3d& a = l.normals[own_count == 0 ? l.first[p] + i : own[i]];
    if (a.isZero()) continue;
    for (std::size_t j = 0; j < other_count; ++j) {
      const Eigen::Vector3d& b = l.normals[other[j]];
      if (!b.isZero()) best = std::max(best, std::abs(a.dot(b)));
    }
  }
  return best;
}

// Unit normal of face (o, a, b), or zero when it is degenerate or not well shaped.
Eigen::Vector3d WellShapedNormal(const Eigen::Vector3d& o, const Eigen::Vector3d& a,
                                 const Eigen::Vector3d& b) {
  const Eigen::Vector3d e1 = a - o, e2 = b - o;
  const Eigen::Vector3d n = e1.cross(e2);
  const double len2 = n.squaredNorm();
  // The smallest angle is opposite the shortest edge: its sine is |n| over the product of the two
  // longer edges, so it is well shaped iff |n|²·shortest² ≥ sin²·(product of all three)².
  const double l1 = e1.squaredNorm(), l2 = e2.squaredNorm(), l3 = (b - a).squaredNorm();
  const double shortest = std::min({l1, l2, l3});
  if (len2 == 0 || len2 * shortest < kWellShapedSin * kWellShapedSin * l1 * l2 * l3) {
    return Eigen::Vector3d::Zero();
  }
  return n / std::sqrt(len2);
}

// Adds to `edges` the dihedral angles at the radial edge q–p as q's umbrellas have them, the edge
// p–q seen from its other end: between the two well-shaped faces on either side of it in one
// umbrella, and, when q has several umbrellas, the largest between the well-shaped boundary faces
// of q's partial umbrellas that end at p (as the weight counts p's own).
void AddDihedralsAt(const Umbrellas& umbrellas, const Local& l, PointId q, PointId p,
                    TwoLargest& edges) {
  const Eigen::Vector3d& Q = l.points[q];
  Eigen::Vector3d ends[kMaxUmbrellasPerPoint];
  int num_ends = 0;
  for (std::uint32_t u = l.first[q]; u < l.end[q]; ++u) {
    const std::uint32_t begin = umbrellas.ring_begin[u], m = umbrellas.ring_begin[u + 1] - begin;
    std::uint32_t j = 0;
    while (j < m && l.ring[begin + j] != p) ++j;
    if (j == m) continue;
    const std::uint32_t prev = (j + m - 1) % m;
    const bool open_prev = umbrellas.open[begin + prev] != 0;
    const bool open_next = umbrellas.open[begin + j] != 0;
    const Eigen::Vector3d& A = l.points[l.ring[begin + prev]];
    const Eigen::Vector3d& B = l.points[l.ring[begin + (j + 1) % m]];
    if (!open_prev && !open_next) {
      if (m < 3) continue;
      const Eigen::Vector3d a = WellShapedNormal(Q, A, l.points[p]);
      const Eigen::Vector3d b = WellShapedNormal(Q, l.points[p], B);
      if (!a.isZero() && !b.isZero()) edges.Add(std::abs(a.dot(b)));
    } else if (l.end[q] - l.first[q] > 1 && open_prev != open_next) {
      const Eigen::Vector3d n =
          open_prev ? WellShapedNormal(Q, l.points[p], B) : WellShapedNormal(Q, A, l.points[p]);
      if (!n.isZero() && num_ends < kMaxUmbrellasPerPoint) ends[num_ends++] = n;
    }
  }
  double c = 2;  // the largest angle between two boundary faces at q–p
  for (int a = 0; a < num_ends; ++a)
    for (int b = a + 1; b < num_ends; ++b) c = std::min(c, std::abs(ends[a].dot(ends[b])));
  if (c <= 1) edges.Add(c);
}

// Reused per thread.
struct Scratch {
  std::vector<std::pair<PointId, std::uint32_t>> ring;  // (q, umbrella of p holding q)
  std::vector<std::uint32_t> own;
  std::vector<Eigen::Vector3d> faces;  // per slot of one umbrella: WellShapedNormal or zero
  struct End {
    PointId q;
    Eigen::Vector3d normal;
  };
  std::vector<End> ends;  // faces at the boundary edges of p's partial umbrellas
};

// The weight of local point p, which has umbrellas.
float Weight(const Umbrellas& umbrellas, const Local& l, PointId p, Scratch* s) {
  const std::uint32_t first = l.first[p], last = l.end[p];
  double multi_cos = 1;  // the angle between p's partial umbrellas
  for (std::uint32_t a = first; a < last; ++a) {
    for (std::uint32_t b = a + 1; b < last; ++b) {
      if (l.normals[a].isZero() || l.normals[b].isZero()) continue;
      multi_cos = std::min(multi_cos, std::abs(l.normals[a].dot(l.normals[b])));
    }
  }
  TwoLargest edges;

  // Links p–q with q in a ring of p.
  s->ring.clear();
  for (std::uint32_t u = first; u < last; ++u) {
    for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1]; ++j) {
      s->ring.emplace_back(l.ring[j], u);
    }
  }
  if (last - first > 1) std::sort(s->ring.begin(), s->ring.end());
  for (std::size_t i = 0; i < s->ring.size();) {
    const PointId q = s->ring[i].first;
    s->own.clear();
    for (; i < s->ring.size() && s->ring[i].first == q; ++i) s->own.push_back(s->ring[i].second);
    if (q == p || l.first[q] == l.end[q]) continue;
    const double c = LinkCos(umbrellas, l, p, s->own.data(), s->own.size(), q);
    if (c >= 0) edges.Add(c);
    AddDihedralsAt(umbrellas, l, q, p, edges);
  }
  // Links p–q with p in a ring of q but q in no ring of p.
  for (std::uint32_t i = l.held_begin[p]; i < l.held_begin[p + 1];) {
    const PointId q = l.owner[l.held[i]];
    while (i < l.held_begin[p + 1] && l.owner[l.held[i]] == q) ++i;
    if (q == p) continue;
    bool reciprocal = false;
    for (const auto& e : s->ring) reciprocal = reciprocal || e.first == q;
    if (reciprocal) continue;
    const double c = LinkCos(umbrellas, l, p, nullptr, 0, q);
    if (c >= 0) edges.Add(c);
  }

  // Dihedral angles at the radial edges of p between well-shaped faces: consecutive slots of an
  // umbrella, and boundary slots of two partial umbrellas at the same neighbour.
  s->ends.clear();
  for (std::uint32_t u = first; u < last; ++u) {
    const std::uint32_t begin = umbrellas.ring_begin[u], m = umbrellas.ring_begin[u + 1] - begin;
    s->faces.assign(m, Eigen::Vector3d::Zero());
    for (std::uint32_t j = 0; j < m; ++j) {
      if (umbrellas.open[begin + j]) continue;
      s->faces[j] = WellShapedNormal(l.points[p], l.points[l.ring[begin + j]],
                                     l.points[l.ring[begin + (j + 1) % m]]);
    }
    for (std::uint32_t j = 0; j < m; ++j) {  // radial edge p–ring[j] between slots j − 1 and j
      const std::uint32_t prev = (j + m - 1) % m;
      const bool open_prev = umbrellas.open[begin + prev] != 0;
      const bool open_next = umbrellas.open[begin + j] != 0;
      if (!open_prev && !open_next) {
        if (m > 2 && !s->faces[prev].isZero() && !s->faces[j].isZero()) {
          edges.Add(std::abs(s->faces[prev].dot(s->faces[j])));
        }
      } else if (last - first > 1 && open_prev != open_next) {
        const Eigen::Vector3d& n = open_prev ? s->faces[j] : s->faces[prev];
        if (!n.isZero()) s->ends.push_back({l.ring[begin + j], n});
      }
    }
  }
  for (std::size_t a = 0; a < s->ends.size(); ++a) {
    double c = 2;  // the largest angle to a later boundary face at this edge
    for (std::size_t b = a + 1; b < s->ends.size(); ++b) {
      if (s->ends[b].q == s->ends[a].q) {
        c = std::min(c, std::abs(s->ends[a].normal.dot(s->ends[b].normal)));
      }
    }
    if (c <= 1) edges.Add(c);
  }

  // The largest edge angle confirmed by a second one.
  const double best_cos = std::min(multi_cos, edges.second);
  const double angle = std::acos(std::clamp(best_cos, 0.0, 1.0));
  return static_cast<float>(std::clamp(angle / (kPi / 2), 0.0, 1.0));
}

}  // namespace

std::vector<float> FeatureWeightsOf(const Points& points, const Umbrellas& umbrellas,
                                    const std::vector<PointId>& ids, int threads) {
  if (ids.empty()) return {};
  const std::size_t n = umbrellas.num_points(), nu = umbrellas.num_umbrellas();
  // A weight reads the umbrellas of its point, of the points in their rings and of the points
  // whose rings hold it: those umbrellas alone, in their order, give the same weights.
  std::vector<std::uint8_t> wanted(n, 0), keep(nu, 0);
  for (const PointId p : ids) wanted[p] = 1;
  ParallelFor(nu, threads, 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t u = begin; u < end; ++u) {
      if (!umbrellas.IsListed(u)) continue;  // ignored, as in Renumber
      bool k = wanted[umbrellas.owner[u]];
      for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1] && !k; ++j)
        k = wanted[umbrellas.ring[j]];
      keep[u] = k;
    }
  });
  std::vector<std::uint8_t> owners(n, 0);
  for (std::size_t u = 0; u < nu; ++u) {
    if (!keep[u]) continue;
    owners[umbrellas.owner[u]] = 1;
    if (!wanted[umbrellas.owner[u]]) continue;
    for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1]; ++j)
      owners[umbrellas.ring[j]] = 1;
  }
  Umbrellas sub;
  sub.first_umbrella.assign(n, 0);
  sub.umbrella_count.assign(n, 0);
  sub.ring_begin.push_back(0);
  for (std::size_t u = 0; u < nu; ++u) {
    const PointId p = umbrellas.owner[u];
    if (!owners[p] || !umbrellas.IsListed(u)) continue;
    if (sub.umbrella_count[p] == 0)
      sub.first_umbrella[p] = static_cast<std::uint32_t>(sub.owner.size());
    ++sub.umbrella_count[p];
    sub.owner.push_back(p);
    sub.ring.insert(sub.ring.end(), umbrellas.ring.begin() + umbrellas.ring_begin[u],
                    umbrellas.ring.begin() + umbrellas.ring_begin[u + 1]);
    sub.open.insert(sub.open.end(), umbrellas.open.begin() + umbrellas.ring_begin[u],
                    umbrellas.open.begin() + umbrellas.ring_begin[u + 1]);
    sub.ring_begin.push_back(static_cast<std::uint32_t>(sub.ring.size()));
  }
  const Local l = Renumber(points, sub, threads);
  std::vector<PointId> local(n);
  for (std::size_t r = 0; r < n; ++r) local[l.id[r]] = static_cast<PointId>(r);
  std::vector<float> w(ids.size(), 0.0f);
  ParallelFor(ids.size(), threads, 256, [&](std::size_t begin, std::size_t end) {
    Scratch scratch;
    for (std::size_t i = begin; i < end; ++i) {
      const PointId r = local[ids[i]];
      if (l.first[r] != l.end[r]) w[i] = Weight(sub, l, r, &scratch);
    }
  });
  return w;
}

std::vector<float> FeatureWeights(const Points& points, const Umbrellas& umbrellas, int threads) {
  const Local l = Renumber(points, umbrellas, threads);
  std::vector<float> w(umbrellas.num_points(), 0.0f);
  ParallelFor(w.size(), threads, 2048, [&](std::size_t begin, std::size_t end) {
    Scratch scratch;
    for (std::size_t r = begin; r < end; ++r) {
      if (l.first[r] == l.end[r]) continue;  // no umbrella: 0
      w[l.id[r]] = Weight(umbrellas, l, static_cast<PointId>(r), &scratch);
    }
  });
  return w;
}

}  // namespace ptsil
