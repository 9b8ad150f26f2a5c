#pragma once

// Integer-coordinate meshes and exact orientation for the core tests: the independent truth that
// silhouette and arc code is checked against.

#include <array>
#include <cmath>
#include <vector>

#include <Eigen/Core>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"  // kPi

namespace ptsil::testing {

using Tri = std::array<PointId, 3>;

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

}  // namespace ptsil::testing
