#include "ptsil/arcs.h"

#include <algorithm>

#include "ptsil/sgs.h"

namespace ptsil {
namespace {

bool Contains(const std::vector<PointId>& sorted, PointId id) {
  return std::binary_search(sorted.begin(), sorted.end(), id);
}

void SortUnique(std::vector<Arc>* arcs) {
  std::sort(arcs->begin(), arcs->end());
  arcs->erase(std::unique(arcs->begin(), arcs->end()), arcs->end());
}

// Neighbours of p in its umbrellas, sorted and unique.
void RingNeighbours(const Umbrellas& umbrellas, PointId p, std::vector<PointId>* out) {
  out->clear();
  const std::size_t first = umbrellas.first_umbrella[p];
  for (std::size_t u = first; u < first + umbrellas.umbrella_count[p]; ++u) {
    out->insert(out->end(), umbrellas.ring.begin() + umbrellas.ring_begin[u],
                umbrellas.ring.begin() + umbrellas.ring_begin[u + 1]);
  }
  std::sort(out->begin(), out->end());
  out->erase(std::unique(out->begin(), out->end()), out->end());
}

}  // namespace

void SilhouetteEdges(const Points& points, const Umbrellas& umbrellas, PointId p,
                     const Eigen::Vector3d& eye, BoundaryMode mode, std::vector<PointId>* out) {
  out->clear();
  // Every face touching each radial edge p–q, over all umbrellas of p (an edge two partial
  // umbrellas share has a face in each), and whether the edge is a boundary edge.
  struct Touch {
    PointId q;
    std::int8_t kind;  // 1 front face, 0 back face, -1 a boundary edge (IsBoundaryEdge)
  };
  std::vector<Touch> touches;
  std::vector<std::int8_t> facing;  // per slot: 1 front, 0 back, -1 absent (open)
  const std::size_t first = umbrellas.first_umbrella[p];
  for (std::size_t u = first; u < first + umbrellas.umbrella_count[p]; ++u) {
    const std::uint32_t begin = umbrellas.ring_begin[u];
    const std::uint32_t m = umbrellas.ring_begin[u + 1] - begin;
    facing.assign(m, -1);
    for (std::uint32_t j = 0; j < m; ++j) {
      if (umbrellas.open[begin + j]) continue;
      facing[j] = FrontFacing(points[p], points[umbrellas.ring[begin + j]],
                              points[umbrellas.ring[begin + (j + 1) % m]], eye);
    }
    for (std::uint32_t j = 0; j < m; ++j) {
      const PointId q = umbrellas.ring[begin + j];
      const std::int8_t before = facing[(j + m - 1) % m], after = facing[j];
      if (before >= 0) touches.push_back({q, before});
      if (after >= 0) touches.push_back({q, after});
      if ((before < 0 || after < 0) && IsBoundaryEdge(umbrellas, u, j)) touches.push_back({q, -1});
    }
  }
  std::sort(touches.begin(), touches.end(),
            [](const Touch& a, const Touch& b) { return a.q < b.q; });
  for (std::size_t i = 0; i < touches.size();) {
    std::size_t j = i;
    bool front = false, back = false, boundary = false;
    for (; j < touches.size() && touches[j].q == touches[i].q; ++j) {
      front |= touches[j].kind == 1;
      back |= touches[j].kind == 0;
      boundary |= touches[j].kind == -1;
    }
    if ((front && back) || (boundary && (mode == BoundaryMode::kAlwaysOn ||
                                         (mode == BoundaryMode::kFrontFacing && front)))) {
      out->push_back(touches[i].q);
    }
    i = j;
  }
}

std::vector<Arc> ConsensusArcsAt(const Points& points, const Umbrellas& umbrellas,
                                 const std::vector<PointId>& at,
                                 const std::vector<PointId>& silhouette, const Eigen::Vector3d& eye,
                                 BoundaryMode mode) {
  std::vector<Arc> arcs;
  std::vector<PointId> edges_p, edges_q;
  for (PointId p : at) {
    if (!Contains(silhouette, p)) continue;
    SilhouetteEdges(points, umbrellas, p, eye, mode, &edges_p);
    for (PointId q : edges_p) {
      if (q == p || !Contains(silhouette, q)) continue;
      SilhouetteEdges(points, umbrellas, q, eye, mode, &edges_q);
      if (Contains(edges_q, p)) arcs.push_back({std::min(p, q), std::max(p, q)});
    }
  }
  SortUnique(&arcs);
  return arcs;
}

std::vector<Arc> ConsensusArcs(const Points& points, const Umbrellas& umbrellas,
                               const std::vector<PointId>& silhouette, const Eigen::Vector3d& eye,
                               BoundaryMode mode) {
  // Silhouette edges of every silhouette point once, in CSR form, then the mutual ones.
  std::vector<std::size_t> begin{0};
  std::vector<PointId> all, edges;
  for (PointId p : silhouette) {
    SilhouetteEdges(points, umbrellas, p, eye, mode, &edges);
    all.insert(all.end(), edges.begin(), edges.end());
    begin.push_back(all.size());
  }
  std::vector<Arc> arcs;
  for (std::size_t i = 0; i < silhouette.size(); ++i) {
    const PointId p = silhouette[i];
    for (std::size_t e = begin[i]; e < begin[i + 1]; ++e) {
      const PointId q = all[e];
      if (q <= p) continue;
      const auto it = std::lower_bound(silhouette.begin(), silhouette.end(), q);
      if (it == silhouette.end() || *it != q) continue;
      const std::size_t k = it - silhouette.begin();
      if (std::binary_search(all.begin() + begin[k], all.begin() + begin[k + 1], p)) {
        arcs.push_back({p, q});
      }
    }
  }
  SortUnique(&arcs);
  return arcs;
}

std::vector<Arc> BoundaryArcs(const Umbrellas& umbrellas) {
  std::vector<Arc> directed;
  for (std::size_t u = 0; u < umbrellas.num_umbrellas(); ++u) {
    const std::size_t begin = umbrellas.ring_begin[u];
    for (std::size_t j = 0; j < umbrellas.RingSize(u); ++j) {
      if (IsBoundaryEdge(umbrellas, u, j)) {
        directed.push_back({umbrellas.owner[u], umbrellas.ring[begin + j]});
      }
    }
  }
  SortUnique(&directed);
  std::vector<Arc> arcs;
  for (const Arc& a : directed) {
    if (a[0] < a[1] && std::binary_search(directed.begin(), directed.end(), Arc{a[1], a[0]})) {
      arcs.push_back(a);
    }
  }
  return arcs;
}

std::vector<Arc> MutualEdgeArcs(const Umbrellas& umbrellas, const std::vector<PointId>& members) {
  std::vector<Arc> arcs;
  std::vector<PointId> ring_p, ring_q;
  for (PointId p : members) {
    RingNeighbours(umbrellas, p, &ring_p);
    for (PointId q : ring_p) {
      if (q <= p || !Contains(members, q)) continue;
      RingNeighbours(umbrellas, q, &ring_q);
      if (Contains(ring_q, p)) arcs.push_back({p, q});
    }
  }
  SortUnique(&arcs);
  return arcs;
}

}  // namespace ptsil
