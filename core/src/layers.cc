#include "ptsil/layers.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Eigenvalues>

#include "ptsil/error.h"
#include "ptsil/onering.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

constexpr int kMinLayer = 3;        // samples besides p that each layer needs to define a plane
constexpr std::size_t kScreen = 4;  // SeparateLayers first tests every kScreen-th point
// A layer is a sheet, not a row of samples (rings of mesh vertices on a tube, rows of a CAD
// tessellation): its second principal spread is at least a quarter of its first, as a variance
// ratio 1/16. (Half of it, Elongated's aspect in umbrella.cc, rejects a third of the thin plate's
// layers of uniform-random samples: groups of 6 to 11 samples are often that elongated.)
constexpr double kSheetRatio = 1.0 / 16;
// Layers closer than this fraction of the mean neighbour distance fold an umbrella by less than a
// degree: not worth separating, and below it the offsets are rounding as much as geometry.
constexpr double kMinApart = 0.01;

struct Plane {
  Eigen::Vector3d centre, normal;
  bool sheet = false;
};

// A point found layered: its own layer's plane and the other's.
struct Layered {
  PointId p;
  Plane own, other;
};

// Σ (x_i − c)(x_i − c)ᵀ over x[0..count) and their centroid c, with scalar accumulators (an
// Eigen 3×3 accumulator kept in memory stalls on store forwarding: a third of this pass's time).
Eigen::Matrix3d Scatter(const Eigen::Vector3d* x, int count, Eigen::Vector3d* centre) {
  double sx = 0, sy = 0, sz = 0, xx = 0, xy = 0, xz = 0, yy = 0, yz = 0, zz = 0;
  for (int i = 0; i < count; ++i) {
    const double a = x[i].x(), b = x[i].y(), c = x[i].z();
    sx += a, sy += b, sz += c;
    xx += a * a, xy += a * b, xz += a * c, yy += b * b, yz += b * c, zz += c * c;
  }
  const double w = 1.0 / count;
  *centre = Eigen::Vector3d(sx * w, sy * w, sz * w);
  Eigen::Matrix3d m;
  m << xx - sx * sx * w, xy - sx * sy * w, xz - sx * sz * w,  //
      xy - sx * sy * w, yy - sy * sy * w, yz - sy * sz * w,   //
      xz - sx * sz * w, yz - sy * sz * w, zz - sz * sz * w;
  return m;
}

// The least-squares plane of the points x[0..count).
Plane Fit(const Eigen::Vector3d* x, int count) {
  Plane f;
  const Eigen::Matrix3d scatter = Scatter(x, count, &f.centre);
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> solver;
  solver.computeDirect(scatter);
  f.normal = solver.eigenvectors().col(0);
  const Eigen::Vector3d& spread = solver.eigenvalues();
  f.sheet = spread(1) > 0 && spread(1) >= kSheetRatio * spread(2);
  return f;
}

// The unit normal of the least-squares plane of x[0..count) (through their centroid), fast: the
// dominant eigenvector of the scatter's adjugate (whose eigenvalues are the products of the
// scatter's other two) by power iteration, its largest column being the first step and two more
// following: the error shrinks by (λ0/λ1)³ on a surface-like neighbourhood, without the
// trigonometry of an exact 3×3 solver. It orders the offsets and measures the "under" test; the
// layers' own planes are fitted exactly.
Eigen::Vector3d QuickNormal(const Eigen::Vector3d* x, int count) {
  Eigen::Vector3d centre;
  const Eigen::Matrix3d scatter = Scatter(x, count, &centre);
  Eigen::Matrix3d adjugate;
  adjugate.col(0) = scatter.col(1).cross(scatter.col(2));
  adjugate.col(1) = scatter.col(2).cross(scatter.col(0));
  adjugate.col(2) = scatter.col(0).cross(scatter.col(1));
  int best = 0;
  for (int c = 1; c < 3; ++c)
    if (adjugate.col(c).squaredNorm() > adjugate.col(best).squaredNorm()) best = c;
  Eigen::Vector3d n = adjugate.col(best);
  for (int step = 0; step < 2; ++step) n = adjugate * n.normalized();
  const double norm = n.norm();
  return norm > 0 ? Eigen::Vector3d(n / norm) : Eigen::Vector3d::UnitZ();
}

// Whether Q_k(p) ∪ {p} (row: k ids) splits into p's layer and a second one under it, parallel to
// it and farther from it than either is thick; the two planes when it does.
bool FindLayers(const Points& points, PointId p, const PointId* row, int k, double cos_omega,
                Plane* own, Plane* other) {
  Eigen::Vector3d x[kMaxRing + 1];
  for (int i = 0; i < k; ++i) x[i] = points[row[i]] - points[p];
  x[k].setZero();  // p itself
  const Eigen::Vector3d normal = QuickNormal(x, k + 1);
  // Offsets along the common normal, sorted with their index (insertion sort: k + 1 ≤ 65).
  double offset[kMaxRing + 1];
  int index[kMaxRing + 1];
  for (int i = 0; i <= k; ++i) {
    const double o = x[i].dot(normal);
    int j = i;
    for (; j > 0 && offset[j - 1] > o; --j) offset[j] = offset[j - 1], index[j] = index[j - 1];
    offset[j] = o;
    index[j] = i;
  }
  // The widest gap between consecutive offsets that leaves kMinLayer samples besides p on either
  // side: groups [0..split] and [split + 1..k].
  int split = -1;
  double widest = 0;
  for (int j = kMinLayer; j < k - kMinLayer; ++j) {
    const double gap = offset[j + 1] - offset[j];
    if (gap > widest) widest = gap, split = j;
  }
  if (split < 0) return false;
  int p_at = 0;
  while (index[p_at] != k) ++p_at;
  const bool p_low = p_at <= split;
  // One layer under the other, not beside it. On a curved surface the offsets split too, but
  // into the samples near p and a ring (or the wings of a saddle) farther out; under a second
  // layer, kMinLayer of its samples lie nearer p in the plane than half of p's layer does.
  auto in_plane = [&](const Eigen::Vector3d& d) {
    return (d - d.dot(normal) * normal).squaredNorm();
  };
  double own_reach[kMaxRing + 1];
  int count = 0;
  for (int i = 0; i <= k; ++i)
    if ((i <= split) == p_low && index[i] != k) own_reach[count++] = in_plane(x[index[i]]);
  std::nth_element(own_reach, own_reach + count / 2, own_reach + count);
  const double median = own_reach[count / 2];
  int under = 0;
  for (int i = 0; i <= k; ++i)
    if ((i <= split) != p_low) under += in_plane(x[index[i]]) < median;
  if (under < kMinLayer) return false;
  // Two sheets (not rows), parallel within ω, farther apart than twice either's thickness.
  Eigen::Vector3d a[kMaxRing + 1], b[kMaxRing + 1];
  int na = 0, nb = 0;
  for (int i = 0; i <= k; ++i) {
    if ((i <= split) == p_low) {
      a[na++] = x[index[i]];
    } else {
      b[nb++] = x[index[i]];
    }
  }
  *own = Fit(a, na);
  *other = Fit(b, nb);
  if (!own->sheet || !other->sheet) return false;
  if (std::abs(own->normal.dot(other->normal)) < cos_omega) return false;
  double thick = 0, apart = std::numeric_limits<double>::infinity(), mean = 0;
  for (int i = 0; i < na; ++i) {
    thick = std::max(thick, std::abs((a[i] - own->centre).dot(own->normal)));
    apart = std::min(apart, std::abs((a[i] - other->centre).dot(other->normal)));
    mean += a[i].norm();
  }
  for (int i = 0; i < nb; ++i) {
    thick = std::max(thick, std::abs((b[i] - other->centre).dot(other->normal)));
    apart = std::min(apart, std::abs((b[i] - own->centre).dot(own->normal)));
    mean += b[i].norm();
  }
  mean /= k;
  if (!(apart > 2 * thick) || apart < kMinApart * mean) return false;
  own->centre += points[p];
  other->centre += points[p];
  return true;
}

// Whether the layers of a layered neighbour (planes `own`, `other` of `from`) explain Q_k(p): every
// sample of it and p lie within a quarter of the planes' separation of one of them, and each plane
// holds at least kMinLayer samples besides p, and kMinLayer + 1 for the plane that is not p's.
bool Inherit(const Points& points, PointId p, const PointId* row, int k, const Layered& from,
             Plane* own, Plane* other) {
  const Plane& a = from.own;
  const Plane& b = from.other;
  const double apart = std::abs((b.centre - a.centre).dot(a.normal));
  auto side = [&](const Eigen::Vector3d& x, int* which) {
    const double da = std::abs((x - a.centre).dot(a.normal));
    const double db = std::abs((x - b.centre).dot(b.normal));
    *which = da <= db ? 0 : 1;
    return std::min(da, db) < apart / 4;
  };
  int p_side = 0;
  if (!side(points[p], &p_side)) return false;
  int counts[2] = {0, 0};
  for (int i = 0; i < k; ++i) {
    int which = 0;
    if (!side(points[row[i]], &which)) return false;
    ++counts[which];
  }
  if (counts[p_side] < kMinLayer || counts[1 - p_side] < kMinLayer + 1) return false;
  *own = p_side == 0 ? a : b;
  *other = p_side == 0 ? b : a;
  return true;
}

// Largest angle between consecutive samples ids[0..count) about p in the plane of `normal`.
double LargestGap(const Points& points, PointId p, const PointId* ids, int count,
                  const Eigen::Vector3d& normal) {
  const TangentFrame frame(normal);
  double angles[kMaxRing];
  for (int i = 0; i < count; ++i) angles[i] = frame.Angle(points[ids[i]] - points[p]);
  std::sort(angles, angles + count);
  double gap = angles[0] + 2 * kPi - angles[count - 1];
  for (int i = 1; i < count; ++i) gap = std::max(gap, angles[i] - angles[i - 1]);
  return gap;
}

}  // namespace

std::size_t SeparateLayers(const Points& points, KnnGraph* knn, double omega, int threads) {
  const std::size_t n = points.size();
  const int k = knn->k;
  if (k > kMaxRing)
    throw Error(ErrorCode::kInvalidArgument,
                "SeparateLayers: k must be at most " + std::to_string(kMaxRing));
  if (knn->spatial_order.size() != n || knn->neighbors.size() != n * std::size_t(k))
    throw Error(ErrorCode::kInvalidArgument, "SeparateLayers: kNN graph does not match the cloud");
  if (n < 2 || k < 2 * kMinLayer + 2) return 0;
  const double cos_omega = std::cos(omega);
  // Layers are regions, not lone points: every kScreen-th point in spatial order is tested, then
  // the k nearest neighbours of every point found layered, until no new one is found; a
  // neighbour that fails the test on its own still has layers when those of the point that
  // queued it explain its neighbourhood (Inherit).
  struct Entry {
    PointId p;
    int source;  // index in `found` of the layered point that queued p; −1 when screened
  };
  // Per point: 0 untested, 1 screened (tested alone), 2 queued by a layered neighbour, 3 layered.
  std::vector<std::uint8_t> state(n, 0);
  std::vector<Entry> batch;
  for (std::size_t i = 0; i < n; i += kScreen) {
    batch.push_back({knn->spatial_order[i], -1});
    state[knn->spatial_order[i]] = 1;
  }
  std::vector<Layered> found;
  std::vector<std::uint8_t> ok;
  // Whether the entry's point is layered, and its planes.
  auto test = [&](const Entry& entry, Layered* f) {
    f->p = entry.p;
    const PointId* row = knn->Row(entry.p);
    return FindLayers(points, entry.p, row, k, cos_omega, &f->own, &f->other) ||
           (entry.source >= 0 &&
            Inherit(points, entry.p, row, k, found[entry.source], &f->own, &f->other));
  };
  while (!batch.empty()) {
    // Flags only: most of a batch is no layer, and its planes would be fresh memory.
    ok.assign(batch.size(), 0);
    ParallelFor(batch.size(), threads, 512, [&](std::size_t b, std::size_t e) {
      Layered f;
      for (std::size_t i = b; i < e; ++i) ok[i] = test(batch[i], &f);
    });
    const std::size_t before = found.size();
    for (std::size_t i = 0; i < batch.size(); ++i) {
      if (!ok[i]) continue;
      Layered f;
      test(batch[i], &f);
      state[f.p] = 3;
      found.push_back(f);
    }
    std::vector<Entry> grown;
    for (std::size_t f = before; f < found.size(); ++f) {
      const PointId* row = knn->Row(found[f].p);
      for (int j = 0; j < k; ++j) {
        if (state[row[j]] >= 2) continue;
        state[row[j]] = 2;
        grown.push_back({row[j], static_cast<int>(f)});
      }
    }
    batch = std::move(grown);
  }
  if (found.empty()) return 0;
  std::sort(found.begin(), found.end(),
            [](const Layered& a, const Layered& b) { return a.p < b.p; });
  std::vector<PointId> queries(found.size());
  for (std::size_t i = 0; i < found.size(); ++i) queries[i] = found[i].p;
  // p's own layer among its 3k nearest: a sample is on it when nearer its plane than the other's.
  const KnnGraph wide = ComputeKnnOf(points, *knn, queries, 3 * k, threads);
  std::vector<std::uint8_t> replaced(queries.size(), 0);
  ParallelFor(queries.size(), threads, 256, [&](std::size_t b, std::size_t e) {
    PointId keep[3 * kMaxRing];
    for (std::size_t i = b; i < e; ++i) {
      const PointId p = queries[i];
      const Plane& own = found[i].own;
      const Plane& other = found[i].other;
      const PointId* row = wide.Row(static_cast<PointId>(i));
      int m = 0;
      for (int j = 0; j < wide.k && m < k; ++j) {
        const Eigen::Vector3d& x = points[row[j]];
        if (std::abs((x - own.centre).dot(own.normal)) <
            std::abs((x - other.centre).dot(other.normal)))
          keep[m++] = row[j];
      }
      // Where p's layer ends beside p (the rim of a blade, where the layers join), the other
      // layer's samples there continue p's surface round the rim: the row stays as it is.
      if (m < k || LargestGap(points, p, keep, k, own.normal) > kPi / 2) continue;
      std::copy(keep, keep + k, knn->neighbors.data() + std::size_t(p) * k);
      if (!knn->distances.empty()) {
        for (int j = 0; j < k; ++j)
          knn->distances[std::size_t(p) * k + j] =
              static_cast<float>((points[keep[j]] - points[p]).norm());
      }
      replaced[i] = 1;
    }
  });
  return static_cast<std::size_t>(std::count(replaced.begin(), replaced.end(), 1));
}

}  // namespace ptsil
