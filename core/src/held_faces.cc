#include "ptsil/held_faces.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>

#include <Eigen/Geometry>

#include "ptsil/features.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

constexpr std::size_t kMaxUmbrellas = 3;  // as in the construction (umbrella.cc)

// A face (p, a, b) of p: a and b in counter-clockwise order about p's umbrella normal.
struct HeldFace {
  PointId p, a, b;
};

// Sum of the unit face normals of umbrella u: its orientation and, normalised, its plane.
Eigen::Vector3d UmbrellaNormal(const Points& points, const Umbrellas& um, std::size_t u) {
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  ForEachFace(um, u, [&](PointId o, PointId a, PointId b) {
    const Eigen::Vector3d c = (points[a] - points[o]).cross(points[b] - points[o]);
    const double len = c.norm();
    if (len > 0) sum += c / len;
  });
  return sum;
}

bool SpansPair(const Umbrellas& um, std::size_t u, PointId a, PointId b) {
  bool found = false;
  ForEachFace(um, u, [&](PointId, PointId x, PointId y) {
    found = found || (x == a && y == b) || (x == b && y == a);
  });
  return found;
}

// Chains p's held faces (a → b about p) into fans through their shared edges and returns at
// most `max_fans` with the most faces (the earlier on ties).
std::vector<HeldFan> ChainFans(const std::vector<std::array<PointId, 2>>& faces,
                               std::size_t max_fans) {
  const std::size_t m = faces.size();
  std::vector<std::uint8_t> used(m, 0);
  auto next_of = [&](PointId b) {
    for (std::size_t i = 0; i < m; ++i)
      if (!used[i] && faces[i][0] == b) return i;
    return m;
  };
  auto has_predecessor = [&](std::size_t f) {
    for (std::size_t i = 0; i < m; ++i)
      if (i != f && faces[i][1] == faces[f][0]) return true;
    return false;
  };
  std::vector<HeldFan> fans;
  // Fans that start at a face nothing precedes first, then what is left (cycles).
  for (int round = 0; round < 2; ++round) {
    for (std::size_t s = 0; s < m; ++s) {
      if (used[s] || (round == 0 && has_predecessor(s))) continue;
      HeldFan fan;
      fan.ring = {faces[s][0], faces[s][1]};
      used[s] = 1;
      for (std::size_t f = next_of(faces[s][1]); f < m; f = next_of(faces[f][1])) {
        const PointId b = faces[f][1];
        if (b == fan.ring.front()) {
          used[f] = 1;
          fan.closed = true;
          break;
        }
        // A fan that would come back to one of its inner vertices ends before it; the face
        // starts a fan of its own.
        if (std::find(fan.ring.begin(), fan.ring.end(), b) != fan.ring.end()) break;
        used[f] = 1;
        fan.ring.push_back(b);
      }
      fans.push_back(std::move(fan));
    }
  }
  auto num_faces = [](const HeldFan& f) { return f.ring.size() - (f.closed ? 0 : 1); };
  std::stable_sort(fans.begin(), fans.end(),
                   [&](const HeldFan& x, const HeldFan& y) { return num_faces(x) > num_faces(y); });
  if (fans.size() > max_fans) fans.resize(max_fans);
  return fans;
}

}  // namespace

std::vector<HeldFan> FindHeldFans(const Points& points, const Umbrellas& um, double omega,
                                  int threads) {
  const std::size_t n = um.num_points();
  const double min_weight = omega / (kPi / 2);
  const double cos_omega = std::cos(omega), cos_two_omega = std::cos(std::min(2 * omega, kPi / 2));
  // The candidates' umbrella normals (unit, oriented like their faces); zero for other points.
  std::vector<Eigen::Vector3f> normal(n, Eigen::Vector3f::Zero());
  ParallelFor(n, threads, 4096, [&](std::size_t begin, std::size_t end) {
    for (std::size_t p = begin; p < end; ++p) {
      // A single umbrella, complete or partial: a partial one's open slot is no boundary unless
      // the point is flagged, and at a flagged point a fan's open ends would be boundary edges.
      if (um.umbrella_count[p] != 1) continue;
      if (!um.flags.empty() && (um.flags[p] & kBoundary)) continue;
      const Eigen::Vector3d sum = UmbrellaNormal(points, um, um.first_umbrella[p]);
      if (sum.norm() > 0) normal[p] = sum.normalized().cast<float>();
    }
  });

  // The faces of every umbrella at its candidate vertices, rotated to start there (a face (q, a,
  // b) is (a, b, q) at a and (b, q, a) at b), oriented like the candidate's faces, when they stand
  // between ω and 2ω on its plane and are not narrower than ω at it (such a face is a fin once it
  // stands off the plane; pass 6 would remove it). In umbrella order per block, then grouped by
  // candidate: deterministic.
  const std::size_t nu = um.num_umbrellas();
  constexpr std::size_t kGrain = 4096;
  std::vector<std::vector<HeldFace>> blocks((nu + kGrain - 1) / kGrain);
  ParallelFor(nu, threads, kGrain, [&](std::size_t begin, std::size_t end) {
    std::vector<HeldFace>& out = blocks[begin / kGrain];
    auto take = [&](PointId p, PointId a, PointId b, const Eigen::Vector3d& c) {
      const Eigen::Vector3d unit = normal[p].cast<double>();
      if (unit.isZero()) return;
      const double c_len = c.norm();
      if (!(c_len > 0)) return;
      const double cos_tilt = c.dot(unit) / c_len;
      if (std::abs(cos_tilt) > cos_omega || std::abs(cos_tilt) < cos_two_omega) return;
      const Eigen::Vector3d da = points[a] - points[p], db = points[b] - points[p];
      if (da.dot(db) > cos_omega * da.norm() * db.norm()) return;
      if (cos_tilt < 0) std::swap(a, b);
      out.push_back({p, a, b});
    };
    for (std::size_t u = begin; u < end; ++u) {
      if (!um.IsListed(u)) continue;  // ignored, as everywhere
      ForEachFace(um, u, [&](PointId q, PointId a, PointId b) {
        if (normal[a].isZero() && normal[b].isZero()) return;
        const Eigen::Vector3d c = (points[b] - points[a]).cross(points[q] - points[a]);
        if (a != q && b != q) {
          take(a, b, q, c);
          take(b, q, a, c);
        }
      });
    }
  });
  std::vector<HeldFace> held;
  for (const auto& b : blocks) held.insert(held.end(), b.begin(), b.end());
  blocks = {};
  std::stable_sort(held.begin(), held.end(),
                   [](const HeldFace& x, const HeldFace& y) { return x.p < y.p; });

  // Per candidate: the faces its ring does not span, without repeats, chained into fans.
  std::vector<std::size_t> starts;  // the first held face of each candidate
  for (std::size_t i = 0; i < held.size(); ++i)
    if (i == 0 || held[i].p != held[i - 1].p) starts.push_back(i);
  std::vector<std::vector<HeldFan>> fans(starts.size());
  ParallelFor(starts.size(), threads, 256, [&](std::size_t begin, std::size_t end) {
    std::vector<std::array<PointId, 2>> faces;
    for (std::size_t s = begin; s < end; ++s) {
      const std::size_t last = s + 1 < starts.size() ? starts[s + 1] : held.size();
      const PointId p = held[starts[s]].p;
      const std::size_t u = um.first_umbrella[p];
      faces.clear();
      for (std::size_t i = starts[s]; i < last; ++i) {
        const PointId a = held[i].a, b = held[i].b;
        if (a == b || a == p || b == p || SpansPair(um, u, a, b)) continue;
        bool duplicate = false;
        for (const auto& f : faces) duplicate = duplicate || (f[0] == a && f[1] == b);
        if (!duplicate) faces.push_back({a, b});
      }
      if (!faces.empty()) fans[s] = ChainFans(faces, kMaxUmbrellas - 1);
    }
  });

  // Only points on a sharp feature keep theirs (the feature weight is computed for the few with
  // fans only: for every point it costs a tenth of the construction).
  std::vector<PointId> with_fans;
  for (std::size_t s = 0; s < starts.size(); ++s)
    if (!fans[s].empty()) with_fans.push_back(held[starts[s]].p);
  if (with_fans.empty()) return {};
  const std::vector<float> weights = FeatureWeightsOf(points, um, with_fans, threads);
  for (std::size_t s = 0, i = 0; s < starts.size(); ++s) {
    if (fans[s].empty()) continue;
    if (weights[i++] < min_weight) fans[s].clear();
  }

  std::vector<HeldFan> result;
  for (std::size_t s = 0; s < starts.size(); ++s) {
    for (HeldFan& f : fans[s]) {
      f.point = held[starts[s]].p;
      result.push_back(std::move(f));
    }
  }
  return result;
}

}  // namespace ptsil
