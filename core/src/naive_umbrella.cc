#include "ptsil/naive_umbrella.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include "ptsil/baselines.h"
#include "ptsil/error.h"
#include "ptsil/onering.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

struct Projected {
  PointId id;
  Eigen::Vector2d x;  // relative to p, in the tangent basis
  double angle;
};

// Whether the segment from the origin (p) to q is an edge of the Delaunay triangulation of
// `others` ∪ {0, q}: some circle through 0 and q has no point strictly inside. The centres of
// those circles are q/2 + t·q⊥; each point s bounds t from one side.
bool IsDelaunayEdge(const Eigen::Vector2d& q, const std::vector<Projected>& all, std::size_t self) {
  const Eigen::Vector2d qp(-q.y(), q.x());
  double lower = -std::numeric_limits<double>::infinity();
  double upper = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (i == self) continue;
    const Eigen::Vector2d& s = all[i].x;
    const double a = s.dot(qp);
    const double b = s.squaredNorm() - s.dot(q);  // s inside iff b < 2·t·a
    if (std::abs(a) <= 1e-12 * s.norm() * q.norm()) {
      if (b < 0) return false;  // s lies on the open segment 0–q
      continue;
    }
    const double t = b / (2 * a);
    if (a > 0) {
      upper = std::min(upper, t);
    } else {
      lower = std::max(lower, t);
    }
  }
  // Ties (cocircular points) keep the edge.
  return lower <= upper + 1e-9 * (1 + std::abs(lower) + std::abs(upper));
}

struct LocalRing {
  std::vector<PointId> ring;
  std::vector<std::uint8_t> open;
};

LocalRing NaiveRing(const Points& points, const KnnGraph& knn, PointId p, int k,
                    const Eigen::Vector3f& normal_f) {
  LocalRing out;
  const Eigen::Vector3d n = normal_f.cast<double>();
  if (n.squaredNorm() < 0.5) return out;
  // Tangent basis (u, w) with u × w = n, so increasing angle is counter-clockwise about n.
  const TangentFrame frame(n);
  const Eigen::Vector3d &u = frame.e1, &w = frame.e2;
  const PointId* row = knn.Row(p);
  double scale = 0;
  for (int i = 0; i < k; ++i) scale = std::max(scale, (points[row[i]] - points[p]).norm());
  const double eps = 1e-12 * scale;
  std::vector<Projected> proj;
  for (int i = 0; i < k; ++i) {
    const Eigen::Vector3d d = points[row[i]] - points[p];
    const Eigen::Vector2d x(d.dot(u), d.dot(w));
    if (x.norm() <= eps) continue;
    bool duplicate = false;
    for (const Projected& o : proj) duplicate = duplicate || (o.x - x).norm() <= eps;
    if (!duplicate) proj.push_back({row[i], x, std::atan2(x.y(), x.x())});
  }
  if (proj.size() < 2) return out;
  std::vector<Projected> ring;
  for (std::size_t i = 0; i < proj.size(); ++i) {
    if (IsDelaunayEdge(proj[i].x, proj, i)) ring.push_back(proj[i]);
  }
  if (ring.size() < 2) return out;
  std::sort(ring.begin(), ring.end(), [](const Projected& a, const Projected& b) {
    return a.angle < b.angle || (a.angle == b.angle && a.id < b.id);
  });
  const std::size_t m = ring.size();
  std::vector<std::uint8_t> open(m);
  std::size_t start = 0;
  bool any_open = false;
  for (std::size_t j = 0; j < m; ++j) {
    double gap = (j + 1 < m ? ring[j + 1].angle : ring[0].angle + 2 * kPi) - ring[j].angle;
    open[j] = gap >= kPi - 1e-9;
    if (open[j] && !any_open) {
      any_open = true;
      start = (j + 1) % m;  // rotate so that the last slot is open
    }
  }
  if (std::all_of(open.begin(), open.end(), [](std::uint8_t o) { return o != 0; })) return out;
  for (std::size_t j = 0; j < m; ++j) {
    out.ring.push_back(ring[(start + j) % m].id);
    out.open.push_back(open[(start + j) % m]);
  }
  return out;
}

// Per-point arrays sized for n points with no umbrella yet, ready for umbrellas to be appended.
Umbrellas EmptyUmbrellas(std::size_t n) {
  Umbrellas out;
  out.first_umbrella.resize(n);
  out.umbrella_count.resize(n);
  out.flags.assign(n, 0);
  out.normals.assign(n, Eigen::Vector3f::Zero());
  out.ring_begin.push_back(0);
  return out;
}

}  // namespace

Umbrellas BuildNaiveUmbrellas(const Points& points, const KnnGraph& knn, int k, int threads) {
  const std::size_t n = points.size();
  if (knn.size() != n) {
    throw Error(ErrorCode::kInvalidArgument, "naive umbrellas: kNN graph has " +
                                                 std::to_string(knn.size()) + " rows for " +
                                                 std::to_string(n) + " points");
  }
  if (k <= 0) k = knn.k;
  if (k > knn.k) {
    throw Error(ErrorCode::kInvalidArgument,
                "naive umbrellas: k = " + std::to_string(k) +
                    " exceeds the graph's k = " + std::to_string(knn.k));
  }
  PcaOptions pca_options;
  pca_options.k = k;
  pca_options.threads = threads;
  const PcaResult pca = ComputePca(points, knn, pca_options);

  std::vector<LocalRing> rings(n);
  ParallelFor(n, threads, 1024, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      rings[i] = NaiveRing(points, knn, static_cast<PointId>(i), k, pca.normals[i]);
    }
  });

  Umbrellas out = EmptyUmbrellas(n);
  for (std::size_t i = 0; i < n; ++i) {
    out.first_umbrella[i] = static_cast<std::uint32_t>(out.owner.size());
    if (rings[i].ring.empty()) continue;
    out.umbrella_count[i] = 1;
    out.normals[i] = pca.normals[i];
    out.owner.push_back(static_cast<PointId>(i));
    out.ring.insert(out.ring.end(), rings[i].ring.begin(), rings[i].ring.end());
    out.open.insert(out.open.end(), rings[i].open.begin(), rings[i].open.end());
    out.ring_begin.push_back(static_cast<std::uint32_t>(out.ring.size()));
    if (rings[i].open.back()) out.flags[i] |= kBoundary;
  }
  return out;
}

Umbrellas UmbrellasFromMesh(const Points& points,
                            const std::vector<std::array<PointId, 3>>& triangles) {
  const std::size_t n = points.size();
  // Wedges (next, prev) of every vertex: face (v, next, prev) in the face's orientation.
  std::vector<std::uint32_t> count(n + 1, 0);
  for (std::size_t t = 0; t < triangles.size(); ++t) {
    const auto& f = triangles[t];
    for (int c = 0; c < 3; ++c) {
      if (f[c] >= n) {
        throw Error(ErrorCode::kInvalidArgument, "mesh: face " + std::to_string(t) +
                                                     " has vertex index " + std::to_string(f[c]) +
                                                     " out of range (" + std::to_string(n) +
                                                     " vertices)");
      }
    }
    if (f[0] == f[1] || f[1] == f[2] || f[0] == f[2]) {
      throw Error(ErrorCode::kInvalidArgument,
                  "mesh: face " + std::to_string(t) + " repeats a vertex");
    }
    for (int c = 0; c < 3; ++c) ++count[f[c] + 1];
  }
  for (std::size_t i = 0; i < n; ++i) count[i + 1] += count[i];
  std::vector<std::array<PointId, 2>> wedges(count[n]);
  std::vector<std::uint32_t> fill(count.begin(), count.end() - 1);
  for (const auto& f : triangles) {
    for (int c = 0; c < 3; ++c) wedges[fill[f[c]]++] = {f[(c + 1) % 3], f[(c + 2) % 3]};
  }

  Umbrellas out = EmptyUmbrellas(n);
  for (std::size_t v = 0; v < n; ++v) {
    out.first_umbrella[v] = static_cast<std::uint32_t>(out.owner.size());
    const std::uint32_t begin = count[v], end = count[v + 1];
    const std::uint32_t f = end - begin;
    if (f == 0) continue;
    auto fail = [&](const std::string& why) {
      throw Error(ErrorCode::kInvalidArgument, "mesh: vertex " + std::to_string(v) + " " + why);
    };
    // Start at a wedge whose `next` is no wedge's `prev` (a boundary), else anywhere.
    std::uint32_t start = begin;
    for (std::uint32_t i = begin; i < end; ++i) {
      bool preceded = false;
      for (std::uint32_t j = begin; j < end; ++j) preceded |= wedges[j][1] == wedges[i][0];
      if (!preceded) {
        start = i;
        break;
      }
    }
    std::vector<PointId> ring{wedges[start][0]};
    std::vector<bool> used(f, false);
    std::uint32_t cur = start;
    for (std::uint32_t step = 0; step < f; ++step) {
      used[cur - begin] = true;
      const PointId next = wedges[cur][1];
      std::uint32_t found = end;
      for (std::uint32_t j = begin; j < end; ++j) {
        if (!used[j - begin] && wedges[j][0] == next) {
          if (found != end)
            fail("is non-manifold (two faces follow edge to " + std::to_string(next) + ")");
          found = j;
        }
      }
      if (found == end) {
        if (step + 1 != f) fail("has faces that do not form a single fan");
        ring.push_back(next);
        break;
      }
      cur = found;
      ring.push_back(wedges[cur][0]);
    }
    const bool closed = ring.size() == f + 1 && ring.front() == ring.back();
    if (closed) ring.pop_back();
    if (ring.size() != (closed ? f : f + 1)) fail("has faces that do not form a single fan");
    std::vector<std::uint8_t> open(ring.size(), 0);
    if (!closed) {
      open.back() = 1;
      out.flags[v] |= kBoundary;
    }
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    for (std::uint32_t i = begin; i < end; ++i) {
      normal += (points[wedges[i][0]] - points[v]).cross(points[wedges[i][1]] - points[v]);
    }
    if (normal.norm() > 0) out.normals[v] = normal.normalized().cast<float>();
    out.umbrella_count[v] = 1;
    out.owner.push_back(static_cast<PointId>(v));
    out.ring.insert(out.ring.end(), ring.begin(), ring.end());
    out.open.insert(out.open.end(), open.begin(), open.end());
    out.ring_begin.push_back(static_cast<std::uint32_t>(out.ring.size()));
  }
  return out;
}

}  // namespace ptsil
