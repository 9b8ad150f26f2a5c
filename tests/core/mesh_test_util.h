#pragma once

// Integer-coordinate meshes and exact orientation for the core tests: the independent truth that
// silhouette and arc code is checked against.

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <set>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/silhouette.h"  // BoundaryMode
#include "ptsil/umbrella.h"    // kPi

namespace ptsil::testing {

using Tri = std::array<PointId, 3>;

// a \ b and b ⊆ a for sorted id lists.
inline std::vector<PointId> Minus(const std::vector<PointId>& a, const std::vector<PointId>& b) {
  std::vector<PointId> out;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
  return out;
}

inline bool Includes(const std::vector<PointId>& big, const std::vector<PointId>& small) {
  return std::includes(big.begin(), big.end(), small.begin(), small.end());
}

// Exact sign of (e − p)·((a − p)×(b − p)) for integer-valued coordinates (|x| < 2^38).
inline int IntOrient(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                     const Eigen::Vector3d& e) {
  using Int = __int128;
  auto i = [](double x) { return static_cast<Int>(static_cast<long long>(x)); };
  const Int ax = i(a.x()) - i(p.x()), ay = i(a.y()) - i(p.y()), az = i(a.z()) - i(p.z());
  const Int bx = i(b.x()) - i(p.x()), by = i(b.y()) - i(p.y()), bz = i(b.z()) - i(p.z());
  const Int ex = i(e.x()) - i(p.x()), ey = i(e.y()) - i(p.y()), ez = i(e.z()) - i(p.z());
  const Int det = ex * (ay * bz - az * by) + ey * (az * bx - ax * bz) + ez * (ax * by - ay * bx);
  return det > 0 ? 1 : det < 0 ? -1 : 0;
}

// Integer torus grid mesh with bumps; `half` keeps the outer half of the tube (open).
inline void TorusMesh(int nu, int nv, bool half, Points* points, std::vector<Tri>* triangles) {
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * kPi * i / nu, v = 2 * kPi * j / nv;
      const double r = 0.4 * (1 + 0.2 * std::sin(3 * u) * std::cos(2 * v));
      const Eigen::Vector3d x((1 + r * std::cos(v)) * std::cos(u),
                              (1 + r * std::cos(v)) * std::sin(u), r * std::sin(v));
      points->push_back((x * 10000).array().round().matrix());
    }
  }
  auto id = [&](int i, int j) {
    return static_cast<PointId>(((i + nu) % nu) * nv + (j + nv) % nv);
  };
  for (int i = 0; i < nu; ++i) {
    for (int j = 0; j < (half ? nv / 2 : nv); ++j) {
      triangles->push_back({id(i, j), id(i + 1, j), id(i + 1, j + 1)});
      triangles->push_back({id(i, j), id(i + 1, j + 1), id(i, j + 1)});
    }
  }
}

// Integer open cylinder about the z axis, radius 10000: `rows` + 1 rings of n vertices (ring k at
// z = 4000·k), faces oriented outwards, or inwards with `inward`. Its boundary is the two rims.
inline void CylinderMesh(int n, int rows, bool inward, Points* points,
                         std::vector<Tri>* triangles) {
  for (int k = 0; k <= rows; ++k) {
    for (int i = 0; i < n; ++i) {
      const double a = 2 * kPi * i / n;
      points->emplace_back(std::round(10000 * std::cos(a)), std::round(10000 * std::sin(a)),
                           4000 * k);
    }
  }
  auto id = [&](int k, int i) { return static_cast<PointId>(k * n + (i + n) % n); };
  for (int k = 0; k < rows; ++k) {
    for (int i = 0; i < n; ++i) {
      Tri t0{id(k, i), id(k, i + 1), id(k + 1, i + 1)},
          t1{id(k, i), id(k + 1, i + 1), id(k + 1, i)};
      if (inward) std::swap(t0[1], t0[2]), std::swap(t1[1], t1[2]);
      triangles->push_back(t0);
      triangles->push_back(t1);
    }
  }
}

// The mesh's silhouette vertices for integer eye e under `mode` (sorted), from the triangle list
// and exact orientation alone: a vertex with a front- and a back-facing face, or an end of a
// boundary edge (an edge of one face) under kAlwaysOn, of one whose face is front-facing under
// kFrontFacing.
inline std::vector<PointId> MeshSilhouette(const Points& points, const std::vector<Tri>& triangles,
                                           const Eigen::Vector3d& e, BoundaryMode mode) {
  const std::size_t n = points.size();
  std::vector<int> front(n, 0), back(n, 0);
  std::vector<bool> on(n, false);
  std::set<std::pair<PointId, PointId>> directed;
  for (const Tri& t : triangles) {
    for (int c = 0; c < 3; ++c) directed.insert({t[c], t[(c + 1) % 3]});
  }
  for (const Tri& t : triangles) {
    const bool f = IntOrient(points[t[0]], points[t[1]], points[t[2]], e) > 0;
    for (int c = 0; c < 3; ++c) ++(f ? front : back)[t[c]];
    for (int c = 0; c < 3; ++c) {
      const PointId a = t[c], b = t[(c + 1) % 3];
      if (directed.count({b, a})) continue;  // not a boundary edge
      if (mode == BoundaryMode::kAlwaysOn || (mode == BoundaryMode::kFrontFacing && f)) {
        on[a] = on[b] = true;
      }
    }
  }
  std::vector<PointId> out;
  for (PointId v = 0; v < n; ++v) {
    if (on[v] || (front[v] > 0 && back[v] > 0)) out.push_back(v);
  }
  return out;
}

}  // namespace ptsil::testing
