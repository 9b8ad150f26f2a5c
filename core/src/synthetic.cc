#include "ptsil/synthetic.h"

// How a synthetic cloud is made (one code path for every shape):
//
// A shape is a list of smooth patches (a normal function each), pieces that tile the patches
// (each sampled uniformly by area: inverse CDF or rejection), feature and boundary curves and
// corners. Curves and corners are sampled explicitly at the surface's linear density
// h = sqrt(area / n), corners included, as in clouds made of mesh vertices (the inputs of the
// paper's Table 1): without them an edge or a rim would be hit by surface samples only by chance.
//
// - kUniform: curve samples are uniform random along each curve, surface samples uniform random
//   over the whole area (pieces chosen by area), all independent; the count is exactly n.
// - kBlueNoise: curve samples are evenly spaced by arc length (a closed curve gets a random
//   phase); surface candidates closer than the blue-noise radius 0.75 * d_max to a curve sample
//   are rejected, 5x as many candidates as needed are drawn, and sample elimination (Yuksel 2015:
//   repeatedly remove the candidate with the largest weight sum_j (1 - d_ij / d_max)^8 over its
//   neighbours within d_max = 2 r_max, with an indexed max-heap) keeps the rest. Euclidean 3-D
//   distances. The count is exactly n too.
// - kDensityGradient: the same with a relative density w(p) = (1 + 3 s) / mean (s in [0, 1]
//   along the longest side of the shape's box, the mean over the area estimated once per shape by
//   a fixed-seed Monte Carlo): curve samples evenly spaced in the arc length weighted by sqrt(w),
//   candidates accepted with probability w / max w, the exclusion radius and each candidate's
//   elimination radius d_max scaled by 1 / sqrt(w) (a pair uses the mean of its two radii).
// - kAnisotropic: curve samples evenly spaced at a = h / 2; the surface is covered by families of
//   rows (a parametrisation (v, u) per patch: rows are v = const, spaced by arc length across;
//   poles are one sample each). Each row is traced in steps of about a / 4, the parts within
//   0.75 a of a curve sample or in a hole are cut off (ends found by bisection), and the remaining
//   length is shared out as whole samples over all rows (largest remainders), so the count is
//   exactly n. Rows are first laid 4a apart, then twice again 4 a' apart, a' the geometric mean of
//   the spacing they were laid for and the along-row spacing they give (total length / samples):
//   where the parametrisation shears or the curves take many samples that spacing moves off a,
//   and this keeps the rows 4x the along-row spacing apart. A row's samples are evenly spaced by
//   arc length from a random offset, then jittered by at most 0.05 a (arc length along and
//   across).
// - noise: after the truth is computed, every sample moves along its analytic normal by a
//   Gaussian of standard deviation noise * spacing (Box-Muller on the same generator).
//
// Truth: `boundary` marks the samples whose Voronoi cell meets a boundary curve. Each boundary
// curve is sampled densely (20 samples per curve spacing, endpoints included) and the cloud sample
// nearest to each dense sample (3-D Euclidean, through a grid) is marked. Near the surface the
// 3-D Voronoi cells cut the surface in (close to) its intrinsic Voronoi cells, so this is the
// paper's definition up to the dense sampling step (a twentieth of the spacing).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <optional>
#include <random>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "ptsil/error.h"
#include "ptsil/umbrella.h"  // kPi

namespace ptsil {
namespace {

using Eigen::Vector3d;

constexpr double kTwoPi = 2 * kPi;
constexpr std::size_t kMinSamples = 100;
constexpr std::size_t kMaxSamples = 100000000;
constexpr double kCandidateFactor = 5.0;      // sample elimination: candidates per output sample
constexpr double kExclusionFactor = 0.75;     // blue-noise radius, in units of d_max
constexpr int kDenseBoundaryPerSpacing = 20;  // boundary-truth samples per spacing
constexpr double kGradientMax = 4.0;          // kDensityGradient: density 1 + 3 s, s in [0, 1]
constexpr double kAnisotropy = 4.0;           // kAnisotropic: row spacing / along-row spacing
constexpr double kJitter = 0.05;              // kAnisotropic: jitter bound / along-row spacing

// mt19937_64 is specified bit for bit by the standard; the transforms below are ours, so a seed
// gives the same cloud with every standard library (std::uniform_real_distribution does not).
class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}
  // Uniform in [0, 1) from the top 53 bits.
  double Uniform() { return static_cast<double>(engine_() >> 11) * 0x1.0p-53; }
  double Uniform(double a, double b) { return a + (b - a) * Uniform(); }
  // Standard normal (Box-Muller, one of the pair).
  double Gaussian() {
    const double r = std::sqrt(-2.0 * std::log(1.0 - Uniform()));
    return r * std::cos(kTwoPi * Uniform());
  }

 private:
  std::mt19937_64 engine_;
};

using NormalFn = std::function<Vector3d(const Vector3d&)>;

// A region of one patch, sampled uniformly by area.
struct Piece {
  int patch = 0;
  int component = 0;
  double area = 0;
  std::function<Vector3d(Rng&)> sample;
};

// A feature or boundary curve, at(t) for t in [0, 1]. Open curves end at corners, which are
// listed (and sampled) separately; closed curves have at(0) == at(1).
struct Curve {
  std::function<Vector3d(double)> at;
  std::uint32_t patches = 0;
  int component = 0;
  bool boundary = false;
  bool closed = false;
};

struct Corner {
  Vector3d p;
  std::uint32_t patches = 0;
  int component = 0;
};

// kAnisotropic: a family of rows on one patch, at(v, u) for v (across rows) and u (along a row)
// in [0, 1]. Rows are spaced by the arc length of v -> at(v, 0.5); a row is v = const. The rows at
// v = 0 and v = 1 are not sampled (they are curves, or points outside the patch) unless they are
// poles (one point, one sample). Points where `hole` is true, or within 0.75 a of a curve sample,
// are not on the rows.
struct Rows {
  int patch = 0;
  int component = 0;
  std::function<Vector3d(double, double)> at;
  std::function<bool(const Vector3d&)> hole;
  bool closed_across = false;  // v = 0 and v = 1 are the same row
  bool closed_along = false;   // u = 0 and u = 1 are the same point (at is 1-periodic in u)
  bool pole_first = false;     // at(0, u) is one point for every u
  bool pole_last = false;      // at(1, u) is one point for every u
};

struct Shape {
  std::string name;
  std::vector<NormalFn> normals;  // per patch
  std::vector<Piece> pieces;
  std::vector<Curve> curves;
  std::vector<Corner> corners;
  std::vector<Rows> rows;  // covering the pieces, for kAnisotropic
  Vector3d lo, hi;         // the bounding box, for kDensityGradient
};

std::uint32_t Bit(int patch) { return std::uint32_t{1} << patch; }

int LowestPatch(std::uint32_t mask) {
  int i = 0;
  while (!(mask & 1u)) {
    mask >>= 1;
    ++i;
  }
  return i;
}

// Arc-length parametrisation of a curve by a table of chords, inverted by binary search. Points
// are always evaluated through Curve::at, so they lie exactly on the curve; only their spacing
// carries the table's (tiny) error.
// With `speed`, the arc length is weighted by speed(chord midpoint).
class ArcLength {
 public:
  ArcLength(const Curve& curve, int segments,
            const std::function<double(const Vector3d&)>& speed = nullptr)
      : s_(segments + 1, 0.0) {
    Vector3d prev = curve.at(0.0);
    for (int k = 1; k <= segments; ++k) {
      const Vector3d p = curve.at(static_cast<double>(k) / segments);
      const double ds = (p - prev).norm();
      s_[k] = s_[k - 1] + (speed ? ds * speed(0.5 * (p + prev)) : ds);
      prev = p;
    }
  }
  double length() const { return s_.back(); }
  // The parameter t at arc length s in [0, length()].
  double ParamAt(double s) const {
    const int segments = static_cast<int>(s_.size()) - 1;
    auto it = std::upper_bound(s_.begin(), s_.end(), s);
    int k = static_cast<int>(it - s_.begin()) - 1;
    k = std::clamp(k, 0, segments - 1);
    const double ds = s_[k + 1] - s_[k];
    const double f = ds > 0 ? std::clamp((s - s_[k]) / ds, 0.0, 1.0) : 0.0;
    return (k + f) / segments;
  }

 private:
  std::vector<double> s_;
};

// A uniform grid over a fixed point set for radius and nearest-neighbour queries.
class Grid {
 public:
  Grid(const Points& points, double cell) {
    const Bounds b = ComputeBounds(points);
    lo_ = b.min;
    const Vector3d extent = b.max - b.min;
    // At most 256 cells per axis: coarser cells only cost time, never correctness.
    cell = std::max(cell, extent.maxCoeff() / 256.0);
    if (!(cell > 0)) cell = 1.0;
    inv_cell_ = 1.0 / cell;
    for (int a = 0; a < 3; ++a) dims_[a] = static_cast<int>(extent[a] * inv_cell_) + 1;
    const std::size_t cells = std::size_t(dims_[0]) * dims_[1] * dims_[2];
    start_.assign(cells + 1, 0);
    std::vector<std::uint32_t> cell_of(points.size());
    for (std::size_t i = 0; i < points.size(); ++i) {
      cell_of[i] = static_cast<std::uint32_t>(CellIndex(points[i]));
      ++start_[cell_of[i] + 1];
    }
    for (std::size_t c = 0; c < cells; ++c) start_[c + 1] += start_[c];
    ids_.resize(points.size());
    std::vector<std::uint32_t> fill(start_.begin(), start_.end() - 1);
    for (std::size_t i = 0; i < points.size(); ++i) {
      ids_[fill[cell_of[i]]++] = static_cast<std::uint32_t>(i);
    }
    // A copy in cell order: queries then read memory sequentially.
    sorted_.resize(points.size());
    for (std::size_t k = 0; k < ids_.size(); ++k) sorted_[k] = points[ids_[k]];
  }

  // The point ids in cell order.
  const std::vector<std::uint32_t>& order() const { return ids_; }

  // Calls f(id, squared distance) for every point within distance r of q.
  template <typename F>
  void ForEachWithin(const Vector3d& q, double r, F&& f) const {
    if (sorted_.empty()) return;
    int lo[3], hi[3];
    for (int a = 0; a < 3; ++a) {
      lo[a] = std::clamp(static_cast<int>(std::floor((q[a] - r - lo_[a]) * inv_cell_)), 0,
                         dims_[a] - 1);
      hi[a] = std::clamp(static_cast<int>(std::floor((q[a] + r - lo_[a]) * inv_cell_)), 0,
                         dims_[a] - 1);
    }
    const double r2 = r * r;
    for (int z = lo[2]; z <= hi[2]; ++z) {
      for (int y = lo[1]; y <= hi[1]; ++y) {
        for (int x = lo[0]; x <= hi[0]; ++x) {
          const std::size_t c = (std::size_t(z) * dims_[1] + y) * dims_[0] + x;
          for (std::uint32_t k = start_[c]; k < start_[c + 1]; ++k) {
            const double d2 = (sorted_[k] - q).squaredNorm();
            if (d2 <= r2) f(ids_[k], d2);
          }
        }
      }
    }
  }

  // The point nearest to q other than `exclude` (ties: smaller id), or -1 if there is none.
  // Searches balls of growing radius, starting at `radius`; a hit within the ball is exact.
  std::int64_t Nearest(const Vector3d& q, std::int64_t exclude, double radius) const {
    const double limit = 4.0 * (dims_[0] + dims_[1] + dims_[2]) / inv_cell_;
    for (double r = radius;; r *= 2) {
      std::int64_t best = -1;
      double best_d2 = std::numeric_limits<double>::infinity();
      ForEachWithin(q, r, [&](std::uint32_t id, double d2) {
        if (id == exclude) return;
        if (d2 < best_d2 || (d2 == best_d2 && id < best)) {
          best = id;
          best_d2 = d2;
        }
      });
      if (best >= 0 || r > limit) return best;
    }
  }

 private:
  std::size_t CellIndex(const Vector3d& p) const {
    std::size_t c[3];
    for (int a = 0; a < 3; ++a) {
      c[a] = static_cast<std::size_t>(
          std::clamp(static_cast<int>((p[a] - lo_[a]) * inv_cell_), 0, dims_[a] - 1));
    }
    return (c[2] * dims_[1] + c[1]) * dims_[0] + c[0];
  }

  Points sorted_;
  Vector3d lo_;
  double inv_cell_ = 1;
  int dims_[3] = {1, 1, 1};
  std::vector<std::uint32_t> start_;
  std::vector<std::uint32_t> ids_;
};

// A binary max-heap over ids ordered by (weight, id) for sample elimination, where weights only
// decrease. Decreases are lazy: a heap key may overestimate its weight; when the top's key is
// stale it is refreshed and sifted down, so the id popped is always the true maximum (the same
// order as an eager decrease-key heap, at a fraction of the sifts).
class EliminationHeap {
 public:
  explicit EliminationHeap(const std::vector<double>& weight)
      : weight_(weight), heap_(weight.size()), removed_(weight.size(), 0) {
    for (std::size_t i = 0; i < heap_.size(); ++i) heap_[i] = {weight[i], std::uint32_t(i)};
    for (std::size_t i = heap_.size() / 2; i-- > 0;) SiftDown(i);
  }
  // Removes and returns the id of largest (weight, id); the heap must not be empty.
  std::uint32_t Pop() {
    for (;;) {
      Entry& top = heap_[0];
      if (weight_[top.id] < top.key) {
        top.key = weight_[top.id];
        SiftDown(0);
        continue;
      }
      const std::uint32_t id = top.id;
      heap_[0] = heap_.back();
      heap_.pop_back();
      if (!heap_.empty()) SiftDown(0);
      removed_[id] = 1;
      return id;
    }
  }
  bool Contains(std::uint32_t id) const { return !removed_[id]; }

 private:
  struct Entry {
    double key;  // >= weight_[id]
    std::uint32_t id;
    bool operator>(const Entry& o) const { return key > o.key || (key == o.key && id > o.id); }
  };
  void SiftDown(std::size_t slot) {
    const Entry e = heap_[slot];
    for (;;) {
      std::size_t child = 2 * slot + 1;
      if (child >= heap_.size()) break;
      if (child + 1 < heap_.size() && heap_[child + 1] > heap_[child]) ++child;
      if (!(heap_[child] > e)) break;
      heap_[slot] = heap_[child];
      slot = child;
    }
    heap_[slot] = e;
  }

  const std::vector<double>& weight_;
  std::vector<Entry> heap_;
  std::vector<std::uint8_t> removed_;
};

// Largest spacing of `count` samples over `area` in a hexagonal packing: Yuksel's 2 * r_max.
double MaxSpacing(double area, std::size_t count) {
  return std::sqrt(2.0 * area / (std::sqrt(3.0) * static_cast<double>(count)));
}

// Yuksel's sample elimination: the indices of `target` candidates, in candidate order. d_max[i]
// is candidate i's d_max = 2 r_max; a pair uses the mean of its two (one value for all candidates:
// Yuksel's method as published).
std::vector<std::uint32_t> EliminateSamples(const Points& candidates, std::size_t target,
                                            const std::vector<double>& d_max) {
  const std::size_t m = candidates.size();
  std::vector<std::uint32_t> kept;
  if (target >= m) {
    for (std::size_t i = 0; i < m; ++i) kept.push_back(std::uint32_t(i));
    return kept;
  }
  const double largest = *std::max_element(d_max.begin(), d_max.end());
  // Yuksel's weight limiting: distances below 2 r_min count as 2 r_min, so tight clusters do
  // not dominate the order of elimination.
  const double limit = 1.0 - std::pow(double(target) / double(m), 1.5);
  auto weight_of = [&](double d2, double pair_max) {
    if (d2 > pair_max * pair_max) return 0.0;
    const double d = std::max(std::sqrt(d2), pair_max * limit * 0.65);
    double x = 1.0 - d / pair_max;
    x *= x;
    x *= x;
    return x * x;
  };
  // Work in grid-cell order, so neighbours are close in memory; map back at the end.
  const std::vector<std::uint32_t> order = Grid(candidates, largest).order();
  Points sorted(m);
  std::vector<double> radius(m);
  for (std::size_t k = 0; k < m; ++k) {
    sorted[k] = candidates[order[k]];
    radius[k] = d_max[order[k]];
  }
  const Grid grid(sorted, largest);
  std::vector<double> weight(m, 0.0);
  for (std::size_t i = 0; i < m; ++i) {
    grid.ForEachWithin(sorted[i], 0.5 * (radius[i] + largest), [&](std::uint32_t j, double d2) {
      if (j != i) weight[i] += weight_of(d2, 0.5 * (radius[i] + radius[j]));
    });
  }
  EliminationHeap heap(weight);
  for (std::size_t remaining = m; remaining > target; --remaining) {
    const std::uint32_t i = heap.Pop();
    grid.ForEachWithin(sorted[i], 0.5 * (radius[i] + largest), [&](std::uint32_t j, double d2) {
      if (j == i || !heap.Contains(j)) return;
      weight[j] -= weight_of(d2, 0.5 * (radius[i] + radius[j]));
    });
  }
  for (std::size_t k = 0; k < m; ++k) {
    if (heap.Contains(std::uint32_t(k))) kept.push_back(order[k]);
  }
  std::sort(kept.begin(), kept.end());
  return kept;
}

// One surface sample: a piece chosen by area, then a uniform point on it.
class PieceChooser {
 public:
  explicit PieceChooser(const std::vector<Piece>& pieces) {
    double sum = 0;
    for (const Piece& piece : pieces) cdf_.push_back(sum += piece.area);
    total_ = sum;
  }
  double total_area() const { return total_; }
  std::size_t Choose(Rng& rng) const {
    const double u = rng.Uniform() * total_;
    const auto it = std::upper_bound(cdf_.begin(), cdf_.end(), u);
    return std::min<std::size_t>(it - cdf_.begin(), cdf_.size() - 1);
  }

 private:
  std::vector<double> cdf_;
  double total_ = 0;
};

// kDensityGradient: the relative density w(p) = (1 + 3 s(p)) / mean, s in [0, 1] along the
// longest side of the shape's box (the first on ties); its mean over the surface is 1.
class Gradient {
 public:
  Gradient(const Shape& shape, const PieceChooser& chooser) {
    const Vector3d extent = shape.hi - shape.lo;
    for (int a = 1; a < 3; ++a) {
      if (extent[a] > extent[axis_]) axis_ = a;
    }
    lo_ = shape.lo[axis_];
    extent_ = extent[axis_];
    // The mean by Monte Carlo with a fixed seed: a property of the shape, not of the cloud.
    constexpr int kDraws = 1 << 16;
    Rng rng(0x9e3779b97f4a7c15ull);
    double sum = 0;
    for (int k = 0; k < kDraws; ++k) {
      const Piece& piece = shape.pieces[chooser.Choose(rng)];
      sum += Raw(piece.sample(rng));
    }
    mean_ = sum / kDraws;
  }
  double operator()(const Vector3d& p) const { return Raw(p) / mean_; }
  double max() const { return kGradientMax / mean_; }

 private:
  double Raw(const Vector3d& p) const {
    return 1 + (kGradientMax - 1) * std::clamp((p[axis_] - lo_) / extent_, 0.0, 1.0);
  }
  int axis_ = 0;
  double lo_ = 0, extent_ = 1, mean_ = 1;
};

using AddFn = std::function<void(const Vector3d&, std::uint32_t, int)>;

// kBlueNoise, and kDensityGradient when `density` is given: `count` surface samples by sample
// elimination, none within kExclusionFactor local blue-noise radii of a curve sample.
void EliminationSurface(const Shape& shape, const PieceChooser& chooser, const Gradient* density,
                        const Points& curve_points, std::size_t n, std::size_t count, Rng& rng,
                        const AddFn& add) {
  const double area = chooser.total_area();
  const Grid curve_grid(curve_points, std::sqrt(area / static_cast<double>(n)));
  const double exclusion = kExclusionFactor * MaxSpacing(area, n);
  const std::size_t wanted = static_cast<std::size_t>(kCandidateFactor * double(count));
  Points candidates;
  std::vector<std::uint32_t> candidate_piece;
  std::vector<double> scale;  // local spacing / mean spacing
  std::size_t drawn = 0;
  while (candidates.size() < wanted) {
    if (drawn > 100 * wanted) {
      throw Error(ErrorCode::kInternal, "synthetic shape '" + shape.name +
                                            "': curve exclusion rejects almost every sample");
    }
    ++drawn;
    const std::size_t k = chooser.Choose(rng);
    const Vector3d p = shape.pieces[k].sample(rng);
    double local = 1.0;
    if (density) {
      const double w = (*density)(p);
      if (rng.Uniform() * density->max() >= w) continue;
      local = 1.0 / std::sqrt(w);
    }
    bool near_curve = false;
    curve_grid.ForEachWithin(p, exclusion * local,
                             [&](std::uint32_t, double) { near_curve = true; });
    if (near_curve) continue;
    candidates.push_back(p);
    candidate_piece.push_back(std::uint32_t(k));
    scale.push_back(local);
  }
  // The kept area, weighted by the density: what the candidates cover.
  const double kept =
      (density ? density->max() : 1.0) * area * double(candidates.size()) / double(drawn);
  std::vector<double> d_max(candidates.size());
  for (std::size_t i = 0; i < candidates.size(); ++i) d_max[i] = MaxSpacing(kept, count) * scale[i];
  for (std::uint32_t i : EliminateSamples(candidates, count, d_max)) {
    const Piece& piece = shape.pieces[candidate_piece[i]];
    add(candidates[i], Bit(piece.patch), piece.component);
  }
}

// kAnisotropic: a part of a row on its patch: nodes (parameter u, arc length s from the start).
struct RowPart {
  std::vector<double> u, s;
  double length() const { return s.back(); }
  // The parameter at arc length t in [0, length()].
  double ParamAt(double t) const {
    auto it = std::upper_bound(s.begin(), s.end(), t);
    const std::size_t k =
        std::min<std::size_t>(std::max<std::ptrdiff_t>(it - s.begin(), 1) - 1, s.size() - 2);
    const double ds = s[k + 1] - s[k];
    const double f = ds > 0 ? std::clamp((t - s[k]) / ds, 0.0, 1.0) : 0.0;
    return u[k] + f * (u[k + 1] - u[k]);
  }
};

struct Row {
  std::size_t family = 0;
  double across = 0;  // arc length across, along v -> at(v, 0.5)
  double offset = 0;  // u of the row's start (closed rows start at a point off the patch)
  bool ring = false;  // closed along and entirely on the patch: one part, wrapping around
  std::vector<RowPart> parts;
  double length = 0;
  std::size_t count = 0;
};

// The parts of u -> at(offset + u), u in [0, 1], where `on` holds, traced in steps of at most
// `step` (at least 64); part ends are found by bisection, so every part lies on the patch.
// `outside` receives the u of the first traced point off the patch, or -1 if there is none.
std::vector<RowPart> TraceRow(const std::function<Vector3d(double)>& at,
                              const std::function<bool(const Vector3d&)>& on, double offset,
                              double step, double* outside) {
  *outside = -1;
  double coarse = 0;
  for (int k = 1; k <= 64; ++k) {
    coarse += (at(offset + k / 64.0) - at(offset + (k - 1) / 64.0)).norm();
  }
  const int segments = std::max(64, static_cast<int>(std::ceil(coarse / step)));
  auto edge = [&](double inside, double outside) {
    for (int i = 0; i < 40; ++i) {
      const double mid = 0.5 * (inside + outside);
      (on(at(offset + mid)) ? inside : outside) = mid;
    }
    return inside;
  };
  std::vector<RowPart> parts;
  bool open = false;
  double prev_u = 0;
  for (int k = 0; k <= segments; ++k) {
    const double u = static_cast<double>(k) / segments;
    const bool in = on(at(offset + u));
    if (!in && *outside < 0) *outside = u;
    if (in && !open) {
      parts.emplace_back();
      if (k > 0) parts.back().u.push_back(edge(u, prev_u));
      open = true;
    } else if (!in && open) {
      parts.back().u.push_back(edge(prev_u, u));
      open = false;
    }
    if (in) parts.back().u.push_back(u);
    prev_u = u;
  }
  std::vector<RowPart> kept;
  for (RowPart& part : parts) {
    part.s.assign(part.u.size(), 0.0);
    for (std::size_t i = 1; i < part.u.size(); ++i) {
      part.s[i] = part.s[i - 1] + (at(offset + part.u[i]) - at(offset + part.u[i - 1])).norm();
    }
    if (part.u.size() >= 2 && part.length() > 0) kept.push_back(std::move(part));
  }
  return kept;
}

// kAnisotropic: the rows of every family, `row_spacing` apart by arc length across (see Rows),
// traced in steps of `step`; `phases` offsets the rows of families closed across.
std::vector<Row> LayRows(const Shape& shape, const std::vector<ArcLength>& profiles,
                         const std::vector<double>& phases, double row_spacing, double step,
                         const std::function<bool(const Rows&, const Vector3d&)>& on) {
  std::vector<Row> rows;
  for (std::size_t f = 0; f < shape.rows.size(); ++f) {
    const Rows& family = shape.rows[f];
    const double across = profiles[f].length();
    std::vector<double> positions;
    const double steps = std::round(across / row_spacing);
    if (family.closed_across) {
      const std::size_t m = std::max<std::size_t>(3, std::size_t(steps));
      for (std::size_t j = 0; j < m; ++j) {
        positions.push_back((double(j) + phases[f]) * across / double(m));
      }
    } else {
      const std::size_t m = std::max<std::size_t>(2, std::size_t(steps));
      for (std::size_t j = 1; j < m; ++j) positions.push_back(double(j) * across / double(m));
    }
    const auto on_family = [&](const Vector3d& p) { return on(family, p); };
    for (double position : positions) {
      const double v = profiles[f].ParamAt(position);
      const auto at = [&family, v](double u) { return family.at(v, u); };
      Row row;
      row.family = f;
      row.across = position;
      double outside;
      row.parts = TraceRow(at, on_family, 0.0, step, &outside);
      if (family.closed_along && outside < 0) {
        row.ring = true;
      } else if (family.closed_along && row.parts.size() >= 2 &&
                 row.parts.front().u.front() == 0.0 && row.parts.back().u.back() == 1.0) {
        // A part wraps around u = 1: start at a point off the patch instead.
        row.offset = outside;
        row.parts = TraceRow(at, on_family, row.offset, step, &outside);
      }
      for (const RowPart& part : row.parts) row.length += part.length();
      rows.push_back(std::move(row));
    }
  }
  return rows;
}

// kAnisotropic: `count` surface samples on the shape's rows, none within kExclusionFactor * a of
// a curve sample (a: the curves' spacing).
void RowSurface(const Shape& shape, double a, const Points& curve_points, std::size_t count,
                Rng& rng, const AddFn& add) {
  const Grid curve_grid(curve_points, a);
  const double margin = kExclusionFactor * a, jitter = kJitter * a / std::sqrt(2.0);
  const auto on = [&](const Rows& family, const Vector3d& p) {
    if (family.hole && family.hole(p)) return false;
    bool near_curve = false;
    curve_grid.ForEachWithin(p, margin, [&](std::uint32_t, double) { near_curve = true; });
    return !near_curve;
  };
  std::vector<ArcLength> profiles;
  std::vector<double> phases;
  std::size_t poles = 0;
  for (const Rows& family : shape.rows) {
    Curve profile;
    profile.at = [&family](double v) { return family.at(v, 0.5); };
    profiles.emplace_back(profile, 4096);
    phases.push_back(family.closed_across ? rng.Uniform() : 0.0);
    poles += family.pole_first + family.pole_last;
  }
  if (count < poles) {
    throw Error(ErrorCode::kInternal, "synthetic shape '" + shape.name + "': too many poles");
  }
  const std::size_t target = count - poles;
  // Rows laid out for the along-row spacing a leave the samples a different spacing where the
  // parametrisation is not orthogonal (the saddle) or the curves take their share: lay them out
  // again for the spacing they give, so that rows stay kAnisotropy x the along-row spacing apart.
  std::vector<Row> rows;
  double along = a, total = 0;
  for (int pass = 0; pass < 3; ++pass) {
    rows = LayRows(shape, profiles, phases, kAnisotropy * along, a / 4, on);
    total = 0;
    for (const Row& row : rows) total += row.length;
    if (!(total > 0)) {
      throw Error(ErrorCode::kInternal, "synthetic shape '" + shape.name + "': no rows");
    }
    if (target > 0) along = std::sqrt(total * along / double(target));
  }
  // Share out the samples: floor of length / spacing, then one more for the largest remainders.
  std::size_t given = 0;
  std::vector<std::pair<double, std::size_t>> remainders;
  for (std::size_t r = 0; r < rows.size(); ++r) {
    const double ideal = rows[r].length * double(target) / total;
    rows[r].count = std::min(target - given, static_cast<std::size_t>(std::floor(ideal)));
    given += rows[r].count;
    if (rows[r].length > 0) remainders.push_back({-(ideal - std::floor(ideal)), r});
  }
  std::stable_sort(remainders.begin(), remainders.end(),
                   [](const auto& x, const auto& y) { return x.first < y.first; });
  for (std::size_t k = 0; given < target; ++k, ++given) {
    ++rows[remainders[k % remainders.size()].second].count;
  }

  for (std::size_t f = 0; f < shape.rows.size(); ++f) {
    const Rows& family = shape.rows[f];
    const double across = profiles[f].length();
    for (const bool first : {true, false}) {
      if (!(first ? family.pole_first : family.pole_last)) continue;
      const double t = rng.Uniform(0, jitter);
      const Vector3d p = family.at(profiles[f].ParamAt(first ? t : across - t), rng.Uniform());
      add(p, Bit(family.patch), family.component);
    }
  }
  for (const Row& row : rows) {
    if (row.count == 0) continue;
    const Rows& family = shape.rows[row.family];
    const double across = profiles[row.family].length();
    const double phase = rng.Uniform(), spacing = row.length / double(row.count);
    for (std::size_t k = 0; k < row.count; ++k) {
      double t = (double(k) + phase) * spacing + rng.Uniform(-jitter, jitter);
      double u;
      if (row.ring) {
        t -= row.length * std::floor(t / row.length);
        u = row.parts[0].ParamAt(t);
      } else {
        // The part that holds the unjittered position; the jitter stays within it.
        double start = 0, centre = (double(k) + phase) * spacing;
        std::size_t i = 0;
        while (i + 1 < row.parts.size() && centre >= start + row.parts[i].length()) {
          start += row.parts[i].length();
          ++i;
        }
        u = row.offset + row.parts[i].ParamAt(std::clamp(t - start, 0.0, row.parts[i].length()));
      }
      double s = row.across + rng.Uniform(-jitter, jitter);
      s = family.closed_across ? s - across * std::floor(s / across) : std::clamp(s, 0.0, across);
      add(family.at(profiles[row.family].ParamAt(s), u), Bit(family.patch), family.component);
    }
  }
}

std::string FormatNumber(double x) {
  std::ostringstream out;
  out << x;
  return out.str();
}

SyntheticCloud Generate(const Shape& shape, const SyntheticOptions& o) {
  const std::string what = "synthetic shape '" + shape.name + "': ";
  if (o.n < kMinSamples || o.n > kMaxSamples) {
    throw Error(ErrorCode::kInvalidArgument, what + "n = " + std::to_string(o.n) + " is outside [" +
                                                 std::to_string(kMinSamples) + ", " +
                                                 std::to_string(kMaxSamples) + "]");
  }
  if (!(o.noise >= 0 && o.noise <= 1)) {
    throw Error(ErrorCode::kInvalidArgument,
                what + "noise = " + FormatNumber(o.noise) + " is outside [0, 1]");
  }
  switch (o.sampling) {
    case Sampling::kUniform:
    case Sampling::kBlueNoise:
    case Sampling::kDensityGradient:
    case Sampling::kAnisotropic:
      break;
    default:
      throw Error(ErrorCode::kInvalidArgument,
                  what + "unknown sampling " + std::to_string(static_cast<int>(o.sampling)));
  }
  const bool even = o.sampling != Sampling::kUniform;  // curve samples evenly spaced
  Rng rng(o.seed);
  const PieceChooser chooser(shape.pieces);
  const double area = chooser.total_area();
  const double h = std::sqrt(area / static_cast<double>(o.n));
  // The curves' spacing: the surface's (locally, for the gradient), along the rows for
  // kAnisotropic.
  const double spacing = o.sampling == Sampling::kAnisotropic ? h / std::sqrt(kAnisotropy) : h;
  std::optional<Gradient> gradient;
  std::function<double(const Vector3d&)> speed;  // arc length per unit of curve length
  if (o.sampling == Sampling::kDensityGradient) {
    gradient.emplace(shape, chooser);
    speed = [&gradient](const Vector3d& p) { return std::sqrt((*gradient)(p)); };
  }

  SyntheticCloud cloud;
  cloud.name = shape.name;
  const AddFn add = [&](const Vector3d& p, std::uint32_t patches, int component) {
    cloud.points.push_back(p);
    cloud.normals.push_back(shape.normals[LowestPatch(patches)](p).normalized());
    cloud.patches.push_back(patches);
    cloud.component.push_back(static_cast<std::uint8_t>(component));
  };

  // Curves and corners at linear density 1 / spacing.
  std::vector<ArcLength> arcs;
  std::size_t curve_samples = shape.corners.size();
  std::vector<std::size_t> per_curve;
  for (const Curve& curve : shape.curves) {
    arcs.emplace_back(curve, 4096, speed);
    const double steps = std::round(arcs.back().length() / spacing);
    const std::size_t m = curve.closed ? std::max<std::size_t>(3, std::size_t(steps))
                                       : std::size_t(std::max(0.0, steps - 1));
    per_curve.push_back(m);
    curve_samples += m;
  }
  if (curve_samples * 2 > o.n) {
    throw Error(ErrorCode::kInvalidArgument,
                what + "n = " + std::to_string(o.n) +
                    " is too small: its feature and boundary curves alone take " +
                    std::to_string(curve_samples) + " samples");
  }
  for (const Corner& corner : shape.corners) add(corner.p, corner.patches, corner.component);
  for (std::size_t c = 0; c < shape.curves.size(); ++c) {
    const Curve& curve = shape.curves[c];
    const double length = arcs[c].length();
    const std::size_t m = per_curve[c];
    const double phase = curve.closed && even ? rng.Uniform() : 0.0;
    for (std::size_t k = 0; k < m; ++k) {
      double s;
      if (!even) {
        s = rng.Uniform() * length;
      } else if (curve.closed) {
        s = (static_cast<double>(k) + phase) * length / static_cast<double>(m);
      } else {
        s = static_cast<double>(k + 1) * length / static_cast<double>(m + 1);
      }
      add(curve.at(arcs[c].ParamAt(s)), curve.patches, curve.component);
    }
  }

  // Surface samples.
  const std::size_t surface = o.n - cloud.points.size();
  const Points curve_points = cloud.points;
  switch (o.sampling) {
    case Sampling::kUniform: {
      Points samples;
      std::vector<std::uint32_t> piece_of;
      for (std::size_t i = 0; i < surface; ++i) {
        const std::size_t k = chooser.Choose(rng);
        samples.push_back(shape.pieces[k].sample(rng));
        piece_of.push_back(std::uint32_t(k));
      }
      for (std::size_t i = 0; i < samples.size(); ++i) {
        const Piece& piece = shape.pieces[piece_of[i]];
        add(samples[i], Bit(piece.patch), piece.component);
      }
      break;
    }
    case Sampling::kBlueNoise:
    case Sampling::kDensityGradient:
      EliminationSurface(shape, chooser, gradient ? &*gradient : nullptr, curve_points, o.n,
                         surface, rng, add);
      break;
    case Sampling::kAnisotropic:
      RowSurface(shape, spacing, curve_points, surface, rng, add);
      break;
  }

  // Truth: boundary cells, then the mean nearest-neighbour distance.
  const Grid grid(cloud.points, h);
  cloud.boundary.assign(cloud.points.size(), 0);
  for (std::size_t c = 0; c < shape.curves.size(); ++c) {
    if (!shape.curves[c].boundary) continue;
    const double length = arcs[c].length();
    const std::size_t dense =
        static_cast<std::size_t>(std::ceil(kDenseBoundaryPerSpacing * length / spacing)) + 1;
    for (std::size_t k = 0; k < dense; ++k) {
      const double s = length * static_cast<double>(k) / static_cast<double>(dense - 1);
      const std::int64_t id = grid.Nearest(shape.curves[c].at(arcs[c].ParamAt(s)), -1, h);
      if (id >= 0) cloud.boundary[id] = 1;
    }
  }
  double sum = 0;
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    const std::int64_t j = grid.Nearest(cloud.points[i], std::int64_t(i), h);
    if (j >= 0) sum += (cloud.points[j] - cloud.points[i]).norm();
  }
  cloud.spacing = sum / static_cast<double>(cloud.points.size());

  if (o.noise > 0) {
    const double sigma = o.noise * cloud.spacing;
    for (std::size_t i = 0; i < cloud.points.size(); ++i) {
      cloud.points[i] += sigma * rng.Gaussian() * cloud.normals[i];
    }
  }
  return cloud;
}

// ---- Building blocks of the shapes.

Vector3d SpherePoint(double z, double phi) {
  const double s = std::sqrt(std::max(0.0, 1.0 - z * z));
  return Vector3d(s * std::cos(phi), s * std::sin(phi), z);
}

// A rectangle in a coordinate plane: coordinate `axis` fixed at `value`, the other two (in
// increasing axis order) over [a0, a1] x [b0, b1]; points where `hole` is true are rejected.
Piece Rectangle(int patch, int axis, double value, double a0, double a1, double b0, double b1,
                double area, std::function<bool(const Vector3d&)> hole = {}) {
  Piece piece;
  piece.patch = patch;
  piece.area = area;
  const int ia = axis == 0 ? 1 : 0, ib = axis == 2 ? 1 : 2;
  piece.sample = [=](Rng& rng) {
    for (;;) {
      Vector3d p;
      p[axis] = value;
      p[ia] = rng.Uniform(a0, a1);
      p[ib] = rng.Uniform(b0, b1);
      if (!hole || !hole(p)) return p;
    }
  };
  return piece;
}

// The rectangle's rows (kAnisotropic): along its first coordinate, across its second.
Rows RectangleRows(int patch, int axis, double value, double a0, double a1, double b0, double b1,
                   std::function<bool(const Vector3d&)> hole = {}) {
  Rows rows;
  rows.patch = patch;
  rows.hole = std::move(hole);
  const int ia = axis == 0 ? 1 : 0, ib = axis == 2 ? 1 : 2;
  rows.at = [=](double v, double u) {
    Vector3d p;
    p[axis] = value;
    p[ia] = a0 + (a1 - a0) * u;
    p[ib] = b0 + (b1 - b0) * v;
    return p;
  };
  return rows;
}

// A rectangle piece (see Rectangle) and its rows.
void AddRectangle(Shape& s, int patch, int axis, double value, double a0, double a1, double b0,
                  double b1, double area, std::function<bool(const Vector3d&)> hole = {}) {
  s.pieces.push_back(Rectangle(patch, axis, value, a0, a1, b0, b1, area, hole));
  s.rows.push_back(RectangleRows(patch, axis, value, a0, a1, b0, b1, std::move(hole)));
}

// Rows along x over the disk of radius r about (cx, cy) at height z.
Rows DiskRows(int patch, double cx, double cy, double z, double r) {
  Rows rows;
  rows.patch = patch;
  rows.at = [=](double v, double u) {
    return Vector3d(cx + r * (2 * u - 1), cy + r * (2 * v - 1), z);
  };
  rows.hole = [=](const Vector3d& p) { return std::hypot(p.x() - cx, p.y() - cy) > r; };
  return rows;
}

// Rings about the vertical axis through (cx, cy) of a surface of revolution whose profile
// v -> (radius, z) is given.
Rows RevolutionRows(int patch, double cx, double cy,
                    std::function<Eigen::Vector2d(double)> profile) {
  Rows rows;
  rows.patch = patch;
  rows.closed_along = true;
  rows.at = [=](double v, double u) {
    const Eigen::Vector2d rz = profile(v);
    return Vector3d(cx + rz[0] * std::cos(kTwoPi * u), cy + rz[0] * std::sin(kTwoPi * u), rz[1]);
  };
  return rows;
}

NormalFn Constant(const Vector3d& n) {
  return [n](const Vector3d&) { return n; };
}

Vector3d Axis(int axis, double sign) {
  Vector3d n = Vector3d::Zero();
  n[axis] = sign;
  return n;
}

// A straight segment from a to b.
Curve Segment(const Vector3d& a, const Vector3d& b, std::uint32_t patches, bool boundary = false,
              int component = 0) {
  Curve c;
  c.at = [a, b](double t) -> Vector3d { return a + t * (b - a); };
  c.patches = patches;
  c.boundary = boundary;
  c.component = component;
  return c;
}

// A horizontal circle of radius r about (cx, cy) at height z.
Curve HorizontalCircle(double cx, double cy, double z, double r, std::uint32_t patches,
                       bool boundary) {
  Curve c;
  c.at = [=](double t) {
    const double phi = kTwoPi * t;
    return Vector3d(cx + r * std::cos(phi), cy + r * std::sin(phi), z);
  };
  c.patches = patches;
  c.boundary = boundary;
  c.closed = true;
  return c;
}

// ---- The shapes.

Shape Sphere() {
  Shape s;
  s.name = "sphere";
  s.normals = {[](const Vector3d& p) { return p; }};
  Piece piece;
  piece.area = 4 * kPi;
  // Archimedes: z uniform in [-1, 1] and the azimuth uniform give uniform area.
  piece.sample = [](Rng& rng) { return SpherePoint(rng.Uniform(-1, 1), kTwoPi * rng.Uniform()); };
  s.pieces = {piece};
  Rows rings = RevolutionRows(
      0, 0, 0, [](double v) { return Eigen::Vector2d(std::sin(kPi * v), std::cos(kPi * v)); });
  rings.pole_first = rings.pole_last = true;
  s.rows = {rings};
  s.lo = Vector3d::Constant(-1);
  s.hi = Vector3d::Constant(1);
  return s;
}

constexpr double kTorusR = 1.0, kTorusTube = 0.35;

Shape Torus() {
  Shape s;
  s.name = "torus";
  s.normals = {[](const Vector3d& p) {
    const Vector3d c = kTorusR * Vector3d(p.x(), p.y(), 0).normalized();
    return Vector3d(p - c);
  }};
  Piece piece;
  piece.area = 4 * kPi * kPi * kTorusR * kTorusTube;
  // Uniform azimuth; the tube angle by rejection with density proportional to R + r cos(theta).
  piece.sample = [](Rng& rng) {
    const double phi = kTwoPi * rng.Uniform();
    double theta;
    do {
      theta = kTwoPi * rng.Uniform();
    } while (rng.Uniform() * (kTorusR + kTorusTube) > kTorusR + kTorusTube * std::cos(theta));
    const double rho = kTorusR + kTorusTube * std::cos(theta);
    return Vector3d(rho * std::cos(phi), rho * std::sin(phi), kTorusTube * std::sin(theta));
  };
  s.pieces = {piece};
  Rows rings = RevolutionRows(0, 0, 0, [](double v) {
    return Eigen::Vector2d(kTorusR + kTorusTube * std::cos(kTwoPi * v),
                           kTorusTube * std::sin(kTwoPi * v));
  });
  rings.closed_across = true;
  s.rows = {rings};
  s.hi = Vector3d(kTorusR + kTorusTube, kTorusR + kTorusTube, kTorusTube);
  s.lo = -s.hi;
  return s;
}

Shape Disk() {
  Shape s;
  s.name = "disk";
  s.normals = {Constant(Vector3d::UnitZ())};
  Piece piece;
  piece.area = kPi;
  piece.sample = [](Rng& rng) {
    const double r = std::sqrt(rng.Uniform()), phi = kTwoPi * rng.Uniform();
    return Vector3d(r * std::cos(phi), r * std::sin(phi), 0);
  };
  s.pieces = {piece};
  s.curves = {HorizontalCircle(0, 0, 0, 1, Bit(0), true)};
  s.rows = {DiskRows(0, 0, 0, 0, 1)};
  s.lo = Vector3d(-1, -1, 0);
  s.hi = Vector3d(1, 1, 0);
  return s;
}

Shape Saddle() {
  Shape s;
  s.name = "saddle";
  s.normals = {[](const Vector3d& p) { return Vector3d(-2 * p.x(), 2 * p.y(), 1); }};
  auto height = [](double x, double y) { return x * x - y * y; };
  auto jacobian = [](double x, double y) { return std::sqrt(1 + 4 * x * x + 4 * y * y); };
  Piece piece;
  // Area by the midpoint rule (only used for the density; 0.01 % accurate).
  const int kCells = 400;
  for (int i = 0; i < kCells; ++i) {
    for (int j = 0; j < kCells; ++j) {
      piece.area += jacobian(-1 + (i + 0.5) * 2.0 / kCells, -1 + (j + 0.5) * 2.0 / kCells);
    }
  }
  piece.area *= 4.0 / (kCells * kCells);
  // Rejection on the area element sqrt(1 + 4x² + 4y²) <= 3 over the square.
  piece.sample = [=](Rng& rng) {
    for (;;) {
      const double x = rng.Uniform(-1, 1), y = rng.Uniform(-1, 1);
      if (rng.Uniform() * 3.0 <= jacobian(x, y)) return Vector3d(x, y, height(x, y));
    }
  };
  s.pieces = {piece};
  Rows rows;
  rows.at = [=](double v, double u) {
    const double x = 2 * u - 1, y = 2 * v - 1;
    return Vector3d(x, y, height(x, y));
  };
  s.rows = {rows};
  s.lo = Vector3d::Constant(-1);
  s.hi = Vector3d::Constant(1);
  for (double side : {-1.0, 1.0}) {
    Curve along_y;
    along_y.at = [=](double t) {
      const double y = -1 + 2 * t;
      return Vector3d(side, y, 1 - y * y);
    };
    Curve along_x;
    along_x.at = [=](double t) {
      const double x = -1 + 2 * t;
      return Vector3d(x, side, x * x - 1);
    };
    for (Curve* c : {&along_y, &along_x}) {
      c->patches = Bit(0);
      c->boundary = true;
      s.curves.push_back(*c);
    }
    for (double other : {-1.0, 1.0}) s.corners.push_back({Vector3d(side, other, 0), Bit(0), 0});
  }
  return s;
}

Shape Hemisphere() {
  Shape s;
  s.name = "hemisphere";
  s.normals = {[](const Vector3d& p) { return p; }};
  Piece piece;
  piece.area = kTwoPi;
  piece.sample = [](Rng& rng) { return SpherePoint(rng.Uniform(), kTwoPi * rng.Uniform()); };
  s.pieces = {piece};
  s.curves = {HorizontalCircle(0, 0, 0, 1, Bit(0), true)};
  Rows rings = RevolutionRows(0, 0, 0, [](double v) {
    return Eigen::Vector2d(std::sin(0.5 * kPi * v), std::cos(0.5 * kPi * v));
  });
  rings.pole_first = true;
  s.rows = {rings};
  s.lo = Vector3d(-1, -1, 0);
  s.hi = Vector3d::Constant(1);
  return s;
}

// Cube patches: 2 * axis + (sign > 0), i.e. -x, +x, -y, +y, -z, +z.
int CubePatch(int axis, double sign) { return 2 * axis + (sign > 0 ? 1 : 0); }

Shape Cube() {
  Shape s;
  s.name = "cube";
  for (int axis = 0; axis < 3; ++axis) {
    for (double sign : {-1.0, 1.0}) {
      s.normals.push_back(Constant(Axis(axis, sign)));
      AddRectangle(s, CubePatch(axis, sign), axis, sign, -1, 1, -1, 1, 4.0);
    }
  }
  for (int axis = 0; axis < 3; ++axis) {
    const int b = (axis + 1) % 3, c = (axis + 2) % 3;
    for (double sb : {-1.0, 1.0}) {
      for (double sc : {-1.0, 1.0}) {
        Vector3d from, to;
        from[axis] = -1;
        to[axis] = 1;
        from[b] = to[b] = sb;
        from[c] = to[c] = sc;
        s.curves.push_back(Segment(from, to, Bit(CubePatch(b, sb)) | Bit(CubePatch(c, sc))));
      }
    }
  }
  for (double x : {-1.0, 1.0}) {
    for (double y : {-1.0, 1.0}) {
      for (double z : {-1.0, 1.0}) {
        s.corners.push_back({Vector3d(x, y, z),
                             Bit(CubePatch(0, x)) | Bit(CubePatch(1, y)) | Bit(CubePatch(2, z)),
                             0});
      }
    }
  }
  s.lo = Vector3d::Constant(-1);
  s.hi = Vector3d::Constant(1);
  return s;
}

// The fandisk-like CSG solid (and, without its bottom face, the demo solid):
//   box [-1, 1] x [-1, 1] x [0, 0.8]
//   minus a cylindrical groove along x: axis y = -0.4, z = 0.8, radius 0.3 (the lower half
//     cylinder is the groove's floor; it notches the faces x = ±1 with half-disks)
//   plus a conical frustum on the top: vertical axis through (0.2, 0.45), radius 0.4 at z = 0.8
//     narrowing to 0.2 at z = 1.2, closed by a flat disk.
// Sharp edges: the box's edges, the groove's two straight rims (90°, concave), its two
// semicircular ends (curved, 90°), the cone's foot circle (concave, 63.4°) and its top circle
// (convex, 63.4°). Corners (three patches): the box's 8, and the 4 where a groove rim meets a
// groove end.
// Patches: 0 bottom z = 0, 1 x = -1, 2 x = +1, 3 y = -1, 4 y = +1, 5 top strip y < -0.7,
// 6 top y > -0.1 (around the cone's foot), 7 groove, 8 cone, 9 cone top disk.
namespace csg {
constexpr double kTop = 0.8;
constexpr double kGrooveY = -0.4, kGrooveR = 0.3;
constexpr double kConeX = 0.2, kConeY = 0.45, kConeFootR = 0.4, kConeTopR = 0.2, kConeTopZ = 1.2;
// Cone: radius + 0.5 z = 0.8, i.e. r(z) = kConeFootR - 0.5 (z - kTop).
constexpr double kConeSlope = (kConeFootR - kConeTopR) / (kConeTopZ - kTop);
enum Patch { kBottom, kXMinus, kXPlus, kYMinus, kYPlus, kTopFront, kTopBack, kGroove, kCone, kCap };
}  // namespace csg

Shape CsgSolid(bool with_bottom) {
  using namespace csg;
  Shape s;
  s.name = with_bottom ? "csg" : "demo";
  s.normals.resize(10);
  s.normals[kBottom] = Constant(-Vector3d::UnitZ());
  s.normals[kXMinus] = Constant(-Vector3d::UnitX());
  s.normals[kXPlus] = Constant(Vector3d::UnitX());
  s.normals[kYMinus] = Constant(-Vector3d::UnitY());
  s.normals[kYPlus] = Constant(Vector3d::UnitY());
  s.normals[kTopFront] = s.normals[kTopBack] = s.normals[kCap] = Constant(Vector3d::UnitZ());
  // Outward from the solid is towards the groove's axis.
  s.normals[kGroove] = [](const Vector3d& p) {
    return Vector3d(0, kGrooveY - p.y(), kTop - p.z());
  };
  s.normals[kCone] = [](const Vector3d& p) {
    const Eigen::Vector2d radial = Eigen::Vector2d(p.x() - kConeX, p.y() - kConeY).normalized();
    return Vector3d(radial.x(), radial.y(), kConeSlope);
  };

  const double notch = 0.5 * kPi * kGrooveR * kGrooveR;
  auto in_notch = [](const Vector3d& p) {
    return std::hypot(p.y() - kGrooveY, p.z() - kTop) < kGrooveR;
  };
  auto in_cone_foot = [](const Vector3d& p) {
    return std::hypot(p.x() - kConeX, p.y() - kConeY) < kConeFootR;
  };
  const double front_y = kGrooveY - kGrooveR, back_y = kGrooveY + kGrooveR;
  if (with_bottom) AddRectangle(s, kBottom, 2, 0, -1, 1, -1, 1, 4.0);
  AddRectangle(s, kXMinus, 0, -1, -1, 1, 0, kTop, 2 * kTop - notch, in_notch);
  AddRectangle(s, kXPlus, 0, 1, -1, 1, 0, kTop, 2 * kTop - notch, in_notch);
  AddRectangle(s, kYMinus, 1, -1, -1, 1, 0, kTop, 2 * kTop);
  AddRectangle(s, kYPlus, 1, 1, -1, 1, 0, kTop, 2 * kTop);
  AddRectangle(s, kTopFront, 2, kTop, -1, 1, -1, front_y, 2 * (front_y + 1));
  AddRectangle(s, kTopBack, 2, kTop, -1, 1, back_y, 1,
               2 * (1 - back_y) - kPi * kConeFootR * kConeFootR, in_cone_foot);
  Piece groove;
  groove.patch = kGroove;
  groove.area = kPi * kGrooveR * 2;
  groove.sample = [](Rng& rng) {
    const double theta = kPi + kPi * rng.Uniform();  // the lower half: z <= kTop
    return Vector3d(rng.Uniform(-1, 1), kGrooveY + kGrooveR * std::cos(theta),
                    kTop + kGrooveR * std::sin(theta));
  };
  s.pieces.push_back(groove);
  Rows groove_rows;  // along x, across the half circle
  groove_rows.patch = kGroove;
  groove_rows.at = [](double v, double u) {
    const double theta = kPi + kPi * v;
    return Vector3d(2 * u - 1, kGrooveY + kGrooveR * std::cos(theta),
                    kTop + kGrooveR * std::sin(theta));
  };
  s.rows.push_back(groove_rows);
  Piece cone;
  cone.patch = kCone;
  const double slant = std::hypot(kConeFootR - kConeTopR, kConeTopZ - kTop);
  cone.area = kPi * (kConeFootR + kConeTopR) * slant;
  // The area element grows linearly with the radius: r = sqrt(uniform in [r1², r0²]).
  cone.sample = [](Rng& rng) {
    const double r = std::sqrt(kConeTopR * kConeTopR +
                               rng.Uniform() * (kConeFootR * kConeFootR - kConeTopR * kConeTopR));
    const double phi = kTwoPi * rng.Uniform();
    return Vector3d(kConeX + r * std::cos(phi), kConeY + r * std::sin(phi),
                    kTop + (kConeFootR - r) / kConeSlope);
  };
  s.pieces.push_back(cone);
  s.rows.push_back(RevolutionRows(kCone, kConeX, kConeY, [](double v) {
    const double r = kConeFootR + (kConeTopR - kConeFootR) * v;
    return Eigen::Vector2d(r, kTop + (kConeFootR - r) / kConeSlope);
  }));
  Piece cap;
  cap.patch = kCap;
  cap.area = kPi * kConeTopR * kConeTopR;
  cap.sample = [](Rng& rng) {
    const double r = kConeTopR * std::sqrt(rng.Uniform()), phi = kTwoPi * rng.Uniform();
    return Vector3d(kConeX + r * std::cos(phi), kConeY + r * std::sin(phi), kConeTopZ);
  };
  s.pieces.push_back(cap);
  s.rows.push_back(DiskRows(kCap, kConeX, kConeY, kConeTopZ, kConeTopR));
  s.lo = Vector3d(-1, -1, 0);
  s.hi = Vector3d(1, 1, kConeTopZ);

  // Box edges. Bottom rim: feature edges, or boundary curves of the open demo solid.
  const bool open = !with_bottom;
  const std::uint32_t bottom = with_bottom ? Bit(kBottom) : 0;
  for (double x : {-1.0, 1.0}) {
    const int px = x < 0 ? kXMinus : kXPlus;
    s.curves.push_back(Segment({x, -1, 0}, {x, 1, 0}, Bit(px) | bottom, open));
    s.curves.push_back(Segment({x, -1, 0}, {x, -1, kTop}, Bit(px) | Bit(kYMinus)));
    s.curves.push_back(Segment({x, 1, 0}, {x, 1, kTop}, Bit(px) | Bit(kYPlus)));
    s.curves.push_back(Segment({x, -1, kTop}, {x, front_y, kTop}, Bit(px) | Bit(kTopFront)));
    s.curves.push_back(Segment({x, back_y, kTop}, {x, 1, kTop}, Bit(px) | Bit(kTopBack)));
    Curve end;  // the groove's semicircular end on face x
    end.at = [x](double t) {
      const double theta = kPi + kPi * t;
      return Vector3d(x, kGrooveY + kGrooveR * std::cos(theta), kTop + kGrooveR * std::sin(theta));
    };
    end.patches = Bit(px) | Bit(kGroove);
    s.curves.push_back(end);
    s.corners.push_back({{x, -1, 0}, Bit(px) | Bit(kYMinus) | bottom, 0});
    s.corners.push_back({{x, 1, 0}, Bit(px) | Bit(kYPlus) | bottom, 0});
    s.corners.push_back({{x, -1, kTop}, Bit(px) | Bit(kYMinus) | Bit(kTopFront), 0});
    s.corners.push_back({{x, 1, kTop}, Bit(px) | Bit(kYPlus) | Bit(kTopBack), 0});
    s.corners.push_back({{x, front_y, kTop}, Bit(px) | Bit(kTopFront) | Bit(kGroove), 0});
    s.corners.push_back({{x, back_y, kTop}, Bit(px) | Bit(kTopBack) | Bit(kGroove), 0});
  }
  s.curves.push_back(Segment({-1, -1, 0}, {1, -1, 0}, Bit(kYMinus) | bottom, open));
  s.curves.push_back(Segment({-1, 1, 0}, {1, 1, 0}, Bit(kYPlus) | bottom, open));
  s.curves.push_back(Segment({-1, -1, kTop}, {1, -1, kTop}, Bit(kYMinus) | Bit(kTopFront)));
  s.curves.push_back(Segment({-1, 1, kTop}, {1, 1, kTop}, Bit(kYPlus) | Bit(kTopBack)));
  s.curves.push_back(
      Segment({-1, front_y, kTop}, {1, front_y, kTop}, Bit(kTopFront) | Bit(kGroove)));
  s.curves.push_back(Segment({-1, back_y, kTop}, {1, back_y, kTop}, Bit(kTopBack) | Bit(kGroove)));
  s.curves.push_back(
      HorizontalCircle(kConeX, kConeY, kTop, kConeFootR, Bit(kTopBack) | Bit(kCone), false));
  s.curves.push_back(
      HorizontalCircle(kConeX, kConeY, kConeTopZ, kConeTopR, Bit(kCone) | Bit(kCap), false));
  return s;
}

// Radius of the disk holding the 16 nearest neighbours at `density` samples per unit area.
double KnnRadius16(double density) { return std::sqrt(16.0 / (kPi * density)); }

Shape TwoSheets(std::size_t n) {
  Shape s;
  s.name = "two_sheets";
  // Sheet 0 is the unit square, sheet 1 the square inset by 0.1 on every side, so its rim lies
  // over sheet 0's interior (a boundary approaching another sheet, §4.5). The gap is 0.75 of the
  // 16-NN radius: about half of each point's 16 neighbours lie on the other sheet, yet the gap
  // stays above the sample spacing (≈ 1.7 spacings), as the sampling condition of §4.1 requires
  // (spacing small against the local feature size, here half the gap).
  const double inset = 0.1, area1 = (1 - 2 * inset) * (1 - 2 * inset);
  const double gap = 0.75 * KnnRadius16(static_cast<double>(n) / (1 + area1));
  for (int sheet = 0; sheet < 2; ++sheet) {
    const double z = sheet * gap, lo = sheet * inset, hi = 1 - sheet * inset;
    s.normals.push_back(Constant(Vector3d::UnitZ()));
    AddRectangle(s, sheet, 2, z, lo, hi, lo, hi, (hi - lo) * (hi - lo));
    s.pieces.back().component = s.rows.back().component = sheet;
    const Vector3d c[4] = {{lo, lo, z}, {hi, lo, z}, {hi, hi, z}, {lo, hi, z}};
    for (int k = 0; k < 4; ++k) {
      s.curves.push_back(Segment(c[k], c[(k + 1) % 4], Bit(sheet), true, sheet));
      s.corners.push_back({c[k], Bit(sheet), sheet});
    }
  }
  s.lo = Vector3d::Zero();
  s.hi = Vector3d(1, 1, gap);
  return s;
}

// Fingers: three capsules (cylinders closed by hemispherical caps; smooth, so one patch each),
// axes along z through x = -d, 0, d, radius 0.25, cylinder length 1.5, with gaps of 0.75 of the
// 16-NN radius between neighbouring capsules (closer than the kNN radius, wider than the spacing,
// as for the two sheets).
constexpr double kFingerR = 0.25, kFingerHalfLength = 0.75;

Shape Fingers(std::size_t n) {
  Shape s;
  s.name = "fingers";
  const double capsule_area =
      kTwoPi * kFingerR * 2 * kFingerHalfLength + 4 * kPi * kFingerR * kFingerR;
  const double gap = 0.75 * KnnRadius16(static_cast<double>(n) / (3 * capsule_area));
  for (int f = 0; f < 3; ++f) {
    const double cx = (f - 1) * (2 * kFingerR + gap);
    s.normals.push_back([cx](const Vector3d& p) {
      const double z = std::clamp(p.z(), -kFingerHalfLength, kFingerHalfLength);
      return Vector3d(p - Vector3d(cx, 0, z));
    });
    Piece side;
    side.patch = side.component = f;
    side.area = kTwoPi * kFingerR * 2 * kFingerHalfLength;
    side.sample = [cx](Rng& rng) {
      const double phi = kTwoPi * rng.Uniform();
      return Vector3d(cx + kFingerR * std::cos(phi), kFingerR * std::sin(phi),
                      rng.Uniform(-kFingerHalfLength, kFingerHalfLength));
    };
    s.pieces.push_back(side);
    for (double sign : {-1.0, 1.0}) {
      Piece cap;
      cap.patch = cap.component = f;
      cap.area = kTwoPi * kFingerR * kFingerR;
      cap.sample = [cx, sign](Rng& rng) {
        const Vector3d u = SpherePoint(sign * rng.Uniform(), kTwoPi * rng.Uniform());
        return Vector3d(Vector3d(cx, 0, sign * kFingerHalfLength) + kFingerR * u);
      };
      s.pieces.push_back(cap);
    }
    // Rings from the bottom pole to the top one, spaced by arc length along the profile.
    Rows rings = RevolutionRows(f, cx, 0, [](double v) {
      const double quarter = 0.5 * kPi * kFingerR, side = 2 * kFingerHalfLength;
      const double t = v * (2 * quarter + side);
      if (t < quarter) {
        const double alpha = t / kFingerR;
        return Eigen::Vector2d(kFingerR * std::sin(alpha),
                               -kFingerHalfLength - kFingerR * std::cos(alpha));
      }
      if (t < quarter + side) return Eigen::Vector2d(kFingerR, -kFingerHalfLength + (t - quarter));
      const double alpha = (t - quarter - side) / kFingerR;
      return Eigen::Vector2d(kFingerR * std::cos(alpha),
                             kFingerHalfLength + kFingerR * std::sin(alpha));
    });
    rings.component = f;
    rings.pole_first = rings.pole_last = true;
    s.rows.push_back(rings);
  }
  const double reach = 2 * kFingerR + gap + kFingerR;
  s.lo = Vector3d(-reach, -kFingerR, -kFingerHalfLength - kFingerR);
  s.hi = -s.lo;
  return s;
}

}  // namespace

SyntheticCloud MakeSphere(const SyntheticOptions& o) { return Generate(Sphere(), o); }
SyntheticCloud MakeTorus(const SyntheticOptions& o) { return Generate(Torus(), o); }
SyntheticCloud MakeDisk(const SyntheticOptions& o) { return Generate(Disk(), o); }
SyntheticCloud MakeSaddle(const SyntheticOptions& o) { return Generate(Saddle(), o); }
SyntheticCloud MakeHemisphere(const SyntheticOptions& o) { return Generate(Hemisphere(), o); }
SyntheticCloud MakeCube(const SyntheticOptions& o) { return Generate(Cube(), o); }
SyntheticCloud MakeCsgSolid(const SyntheticOptions& o) { return Generate(CsgSolid(true), o); }
SyntheticCloud MakeTwoSheets(const SyntheticOptions& o) { return Generate(TwoSheets(o.n), o); }
SyntheticCloud MakeFingers(const SyntheticOptions& o) { return Generate(Fingers(o.n), o); }
SyntheticCloud MakeDemoSolid(const SyntheticOptions& o) { return Generate(CsgSolid(false), o); }

const char* SamplingShortName(Sampling sampling) {
  switch (sampling) {
    case Sampling::kUniform:
      return "uniform";
    case Sampling::kBlueNoise:
      return "blue";
    case Sampling::kDensityGradient:
      return "gradient";
    case Sampling::kAnisotropic:
      return "aniso";
  }
  return "unknown";
}

Sampling ParseSampling(const std::string& name) {
  std::string known;
  for (Sampling s : {Sampling::kUniform, Sampling::kBlueNoise, Sampling::kDensityGradient,
                     Sampling::kAnisotropic}) {
    if (name == SamplingShortName(s)) return s;
    known += (known.empty() ? "" : ", ") + std::string(SamplingShortName(s));
  }
  throw Error(ErrorCode::kInvalidArgument,
              "unknown sampling '" + name + "' (known: " + known + ")");
}

const std::vector<std::string>& ShapeNames() {
  static const std::vector<std::string> names = {"sphere",     "torus", "disk", "saddle",
                                                 "hemisphere", "cube",  "csg",  "two_sheets",
                                                 "fingers",    "demo"};
  return names;
}

SyntheticCloud MakeShape(const std::string& name, const SyntheticOptions& o) {
  if (name == "sphere") return MakeSphere(o);
  if (name == "torus") return MakeTorus(o);
  if (name == "disk") return MakeDisk(o);
  if (name == "saddle") return MakeSaddle(o);
  if (name == "hemisphere") return MakeHemisphere(o);
  if (name == "cube") return MakeCube(o);
  if (name == "csg") return MakeCsgSolid(o);
  if (name == "two_sheets") return MakeTwoSheets(o);
  if (name == "fingers") return MakeFingers(o);
  if (name == "demo") return MakeDemoSolid(o);
  std::string known;
  for (const std::string& n : ShapeNames()) known += (known.empty() ? "" : ", ") + n;
  throw Error(ErrorCode::kInvalidArgument,
              "unknown synthetic shape '" + name + "' (known: " + known + ")");
}

}  // namespace ptsil
