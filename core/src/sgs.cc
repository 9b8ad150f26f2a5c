#include "ptsil/sgs.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <string>

#include "ptsil/error.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

// Floating-point expansions (Shewchuk, "Adaptive precision floating-point arithmetic"): a sum of
// non-overlapping doubles of increasing magnitude, kept exactly.
class Expansion {
 public:
  void Add(double b) {
    // Grow-Expansion with zero elimination.
    double q = b;
    int out = 0;
    for (int i = 0; i < size_; ++i) {
      const double x = q + c_[i];
      const double bv = x - q;
      const double av = x - bv;
      const double err = (q - av) + (c_[i] - bv);
      q = x;
      if (err != 0.0) c_[out++] = err;
    }
    if (q != 0.0) c_[out++] = q;
    size_ = out;
  }
  // Adds the exact product s·x·y·z (s = ±1) as up to four doubles.
  void AddProduct(double s, double x, double y, double z) {
    const double p = x * y;
    const double pe = std::fma(x, y, -p);
    const double a = p * z;
    const double ae = std::fma(p, z, -a);
    const double b = pe * z;
    const double be = std::fma(pe, z, -b);
    Add(s * a);
    Add(s * ae);
    Add(s * b);
    Add(s * be);
  }
  int Sign() const {
    if (size_ == 0) return 0;
    return c_[size_ - 1] > 0 ? 1 : -1;
  }

 private:
  std::array<double, 104> c_;  // 24 triple products of 4 parts each, plus slack
  int size_ = 0;
};

// Adds s·det[a; b; c] (rows) as exact triple products.
void AddDet(Expansion* x, double s, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
            const Eigen::Vector3d& c) {
  x->AddProduct(s, a.x(), b.y(), c.z());
  x->AddProduct(-s, a.x(), b.z(), c.y());
  x->AddProduct(-s, a.y(), b.x(), c.z());
  x->AddProduct(s, a.y(), b.z(), c.x());
  x->AddProduct(s, a.z(), b.x(), c.y());
  x->AddProduct(-s, a.z(), b.y(), c.x());
}

constexpr double kEpsilon = 1.1102230246251565e-16;  // 2^-53
constexpr double kOrientBound = (7.0 + 56.0 * kEpsilon) * kEpsilon;

}  // namespace

int OrientSignExact(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                    const Eigen::Vector3d& e) {
  // det(a−p, b−p, e−p) is multilinear: the terms with two copies of p vanish.
  Expansion x;
  AddDet(&x, 1.0, a, b, e);
  AddDet(&x, -1.0, p, b, e);
  AddDet(&x, -1.0, a, p, e);
  AddDet(&x, -1.0, a, b, p);
  return x.Sign();
}

int OrientSign(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
               const Eigen::Vector3d& e) {
  const double xx = a.x() - p.x(), xy = a.y() - p.y(), xz = a.z() - p.z();
  const double yx = b.x() - p.x(), yy = b.y() - p.y(), yz = b.z() - p.z();
  const double zx = e.x() - p.x(), zy = e.y() - p.y(), zz = e.z() - p.z();
  const double m1 = yy * zz, m2 = yz * zy;
  const double m3 = yz * zx, m4 = yx * zz;
  const double m5 = yx * zy, m6 = yy * zx;
  const double det = xx * (m1 - m2) + xy * (m3 - m4) + xz * (m5 - m6);
  const double permanent = std::abs(xx) * (std::abs(m1) + std::abs(m2)) +
                           std::abs(xy) * (std::abs(m3) + std::abs(m4)) +
                           std::abs(xz) * (std::abs(m5) + std::abs(m6));
  const double bound = kOrientBound * permanent;
  if (det > bound) return 1;
  if (det < -bound) return -1;
  if (permanent == 0.0) return 0;
  return OrientSignExact(p, a, b, e);
}

bool IsOpenEdge(const Umbrellas& umbrellas, std::size_t u, std::size_t j) {
  const std::size_t begin = umbrellas.ring_begin[u];
  const std::size_t m = umbrellas.ring_begin[u + 1] - begin;
  return umbrellas.open[begin + j] || umbrellas.open[begin + (j + m - 1) % m];
}

bool IsBoundaryEdge(const Umbrellas& umbrellas, std::size_t u, std::size_t j) {
  if (!IsOpenEdge(umbrellas, u, j)) return false;
  const PointId p = umbrellas.owner[u];
  if (!umbrellas.flags.empty() && !(umbrellas.flags[p] & kBoundary)) return false;
  if (umbrellas.umbrella_count[p] < 2) return true;
  const PointId q = umbrellas.ring[umbrellas.ring_begin[u] + j];
  const std::size_t first = umbrellas.first_umbrella[p];
  for (std::size_t v = first; v < first + umbrellas.umbrella_count[p]; ++v) {
    if (v == u) continue;
    for (std::size_t k = 0; k < umbrellas.RingSize(v); ++k) {
      if (umbrellas.ring[umbrellas.ring_begin[v] + k] == q && IsOpenEdge(umbrellas, v, k)) {
        return false;  // shared with another umbrella of p
      }
    }
  }
  return true;
}

bool HasBoundaryEdge(const Umbrellas& umbrellas, PointId p) {
  const std::size_t first = umbrellas.first_umbrella[p];
  for (std::size_t u = first; u < first + umbrellas.umbrella_count[p]; ++u) {
    const std::uint32_t begin = umbrellas.ring_begin[u], m = umbrellas.ring_begin[u + 1] - begin;
    for (std::uint32_t j = 0; j < m; ++j) {
      // Cheap pre-test: an open edge needs an open slot on one side.
      if ((umbrellas.open[begin + j] || umbrellas.open[begin + (j + m - 1) % m]) &&
          IsBoundaryEdge(umbrellas, u, j)) {
        return true;
      }
    }
  }
  return false;
}

void BoundaryFaces(const Umbrellas& umbrellas, PointId p, std::vector<BoundaryFace>* out) {
  out->clear();
  const std::size_t first = umbrellas.first_umbrella[p];
  const std::size_t last = first + umbrellas.umbrella_count[p];
  std::vector<PointId> ends;  // the far ends of p's boundary edges
  for (std::size_t u = first; u < last; ++u) {
    for (std::size_t j = 0; j < umbrellas.RingSize(u); ++j) {
      if (IsBoundaryEdge(umbrellas, u, j))
        ends.push_back(umbrellas.ring[umbrellas.ring_begin[u] + j]);
    }
  }
  if (ends.empty()) return;
  auto is_end = [&](PointId q) { return std::find(ends.begin(), ends.end(), q) != ends.end(); };
  for (std::size_t u = first; u < last; ++u) {
    const std::uint32_t begin = umbrellas.ring_begin[u];
    const std::uint32_t m = umbrellas.ring_begin[u + 1] - begin;
    for (std::uint32_t j = 0; j < m; ++j) {
      if (umbrellas.open[begin + j]) continue;
      const std::uint32_t next = (j + 1) % m;
      // As in IsSgsSilhouette: radial edge j is open in u iff slot j − 1 is, edge j + 1 iff slot
      // j + 1 is.
      const bool decides =
          (umbrellas.open[begin + (j + m - 1) % m] && IsBoundaryEdge(umbrellas, u, j)) ||
          (umbrellas.open[begin + next] && IsBoundaryEdge(umbrellas, u, next));
      const PointId a = umbrellas.ring[begin + j], b = umbrellas.ring[begin + next];
      if (decides || is_end(a) || is_end(b)) out->push_back({a, b, decides});
    }
  }
}

bool IsSgsSilhouette(const Points& points, const Umbrellas& umbrellas, PointId p,
                     const Eigen::Vector3d& eye, BoundaryMode mode) {
  const std::size_t count = umbrellas.umbrella_count[p];
  if (count == 0) return false;
  if (mode == BoundaryMode::kAlwaysOn && HasBoundaryEdge(umbrellas, p)) return true;
  const std::size_t first = umbrellas.first_umbrella[p];
  const Eigen::Vector3d& pp = points[p];
  bool front = false, back = false;
  for (std::size_t u = first; u < first + count; ++u) {
    const std::uint32_t begin = umbrellas.ring_begin[u];
    const std::uint32_t m = umbrellas.ring_begin[u + 1] - begin;
    for (std::uint32_t j = 0; j < m; ++j) {
      if (umbrellas.open[begin + j]) continue;
      const std::uint32_t next = (j + 1) % m;
      const bool f = FrontFacing(pp, points[umbrellas.ring[begin + j]],
                                 points[umbrellas.ring[begin + next]], eye);
      // Face j has radial edges j and j + 1; each is open in u iff the slot beyond it is open.
      if (f && mode == BoundaryMode::kFrontFacing &&
          ((umbrellas.open[begin + (j + m - 1) % m] && IsBoundaryEdge(umbrellas, u, j)) ||
           (umbrellas.open[begin + next] && IsBoundaryEdge(umbrellas, u, next)))) {
        return true;  // a boundary edge of a front-facing face
      }
      (f ? front : back) = true;
      if (front && back) return true;
    }
  }
  return front && back;
}

std::vector<PointId> BruteForceSilhouette(const Points& points, const Umbrellas& umbrellas,
                                          const Eigen::Vector3d& eye, BoundaryMode mode,
                                          int threads) {
  const std::size_t n = umbrellas.num_points();
  constexpr std::size_t kGrain = 4096;
  std::vector<std::vector<PointId>> blocks((n + kGrain - 1) / kGrain);
  ParallelFor(n, threads, kGrain, [&](std::size_t begin, std::size_t end) {
    std::vector<PointId>& out = blocks[begin / kGrain];
    for (std::size_t i = begin; i < end; ++i) {
      if (IsSgsSilhouette(points, umbrellas, static_cast<PointId>(i), eye, mode)) {
        out.push_back(static_cast<PointId>(i));
      }
    }
  });
  std::vector<PointId> result;
  for (const auto& b : blocks) result.insert(result.end(), b.begin(), b.end());
  return result;
}

std::size_t CountWithoutUmbrella(const Umbrellas& umbrellas) {
  std::size_t count = 0;
  for (std::uint8_t c : umbrellas.umbrella_count) count += (c == 0);
  return count;
}

void ValidateUmbrellas(const Umbrellas& umbrellas, std::size_t num_points) {
  auto fail = [](const std::string& what) {
    throw Error(ErrorCode::kInvalidArgument, "umbrellas: " + what);
  };
  const std::size_t n = num_points;
  if (umbrellas.first_umbrella.size() != n || umbrellas.umbrella_count.size() != n) {
    fail("first_umbrella/umbrella_count have " + std::to_string(umbrellas.first_umbrella.size()) +
         "/" + std::to_string(umbrellas.umbrella_count.size()) + " entries for " +
         std::to_string(n) + " points");
  }
  if (!umbrellas.flags.empty() && umbrellas.flags.size() != n) fail("flags size != points");
  if (!umbrellas.normals.empty() && umbrellas.normals.size() != n) fail("normals size != points");
  const std::size_t nu = umbrellas.owner.size();
  if (umbrellas.ring_begin.size() != nu + 1) {
    fail("ring_begin has " + std::to_string(umbrellas.ring_begin.size()) + " entries for " +
         std::to_string(nu) + " umbrellas (expected umbrellas + 1)");
  }
  if (umbrellas.ring_begin[0] != 0) fail("ring_begin[0] is not 0");
  for (std::size_t u = 0; u < nu; ++u) {
    // In 64 bits: a start near 2^32 must not wrap around and pass.
    if (umbrellas.ring_begin[u + 1] < std::uint64_t{umbrellas.ring_begin[u]} + 2) {
      fail("umbrella " + std::to_string(u) + " has fewer than 2 ring slots");
    }
    if (umbrellas.owner[u] >= n) fail("owner of umbrella " + std::to_string(u) + " out of range");
  }
  if (umbrellas.ring_begin[nu] != umbrellas.ring.size() ||
      umbrellas.open.size() != umbrellas.ring.size()) {
    fail("ring/open sizes do not match ring_begin");
  }
  for (std::size_t s = 0; s < umbrellas.ring.size(); ++s) {
    if (umbrellas.ring[s] >= n) fail("ring slot " + std::to_string(s) + " id out of range");
  }
  for (std::size_t p = 0; p < n; ++p) {
    const std::size_t first = umbrellas.first_umbrella[p], count = umbrellas.umbrella_count[p];
    if (count == 0) continue;
    if (first + count > nu) fail("umbrellas of point " + std::to_string(p) + " out of range");
    for (std::size_t u = first; u < first + count; ++u) {
      if (umbrellas.owner[u] != p) {
        fail("umbrella " + std::to_string(u) + " listed for point " + std::to_string(p) +
             " is owned by " + std::to_string(umbrellas.owner[u]));
      }
    }
  }
}

}  // namespace ptsil
