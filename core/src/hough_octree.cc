#include "ptsil/hough_octree.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#ifdef __SSE2__
#include <emmintrin.h>
#endif

#include "ptsil/error.h"
#include "ptsil/parallel.h"
#include "ptsil/sgs.h"

namespace ptsil {
namespace {

constexpr std::uint32_t kIdMask = (1u << 29) - 1;
constexpr std::uint32_t kSigma = 1u << 30;  // the group's faces have the origin on their
                                            // positive side (d < 0)
constexpr std::uint32_t kExact = 1u << 31;  // decide with the exact predicate when reached

// Node::count flags.
constexpr std::uint32_t kLeaf = 1u << 31;
constexpr std::uint32_t kHasExact = 1u << 30;  // a group below is tested exactly when reached
constexpr std::uint32_t kCountMask = kHasExact - 1;

// Faces whose angle at p has a sine below this have a poorly defined plane: tested exactly.
constexpr double kMinSine = 1e-5;
constexpr int kMortonLevels = 10;
// Work units (one node or face dual evaluated) an exact per-point test costs, for cost models.
constexpr std::size_t kExactTestWork = 15;

std::uint32_t Spread(std::uint32_t x) {
  x &= 0x3ff;
  x = (x | (x << 16)) & 0x30000ff;
  x = (x | (x << 8)) & 0x300f00f;
  x = (x | (x << 4)) & 0x30c30c3;
  x = (x | (x << 2)) & 0x9249249;
  return x;
}

// f_v(h) = h·v − |h|², positive iff h is strictly inside the ball with diameter [0, v].
inline double Power(const Eigen::Vector3f& h, const Eigen::Vector3d& v) {
  const double x = h.x(), y = h.y(), z = h.z();
  return x * (v.x() - x) + y * (v.y() - y) + z * (v.z() - z);
}

void CheckEye(const Eigen::Vector3d& eye) {
  if (!eye.allFinite() || eye.cwiseAbs().maxCoeff() > 1e100) {
    throw Error(ErrorCode::kInvalidArgument,
                "eye: coordinates must be finite and at most 1e100 in magnitude");
  }
}

enum PointKind : std::uint8_t { kNoFaces, kIndexed, kIllConditioned };

enum class Side : std::uint8_t { kInside, kOutside, kStraddle };

// Where the box [lo, hi] lies relative to the ball B(v), up to `margin`. f_v is separable and
// concave per coordinate: its minimum over a box is at a corner, its maximum at v/2 clamped into
// the box.
inline Side Classify(const float* lo, const float* hi, const Eigen::Vector3d& v, double margin) {
  double fmin = 0, fmax = 0;
  for (int i = 0; i < 3; ++i) {
    const double l = lo[i], h = hi[i], vi = v[i];
    fmin += std::min(l * (vi - l), h * (vi - h));
    const double c = std::clamp(0.5 * vi, l, h);
    fmax += c * (vi - c);
  }
  if (fmin > margin) return Side::kInside;
  if (fmax < -margin) return Side::kOutside;
  return Side::kStraddle;
}

// Sorts point ids (< 2^29) ascending: LSD radix sort in three passes of at most 11 bits, which is
// several times faster than std::sort on the few thousand ids of a silhouette.
void SortIds(std::vector<PointId>* ids) {
  const std::size_t n = ids->size();
  if (n < 256) {
    std::sort(ids->begin(), ids->end());
    return;
  }
  std::vector<PointId> tmp(n);
  PointId* src = ids->data();
  PointId* dst = tmp.data();
  for (int shift : {0, 11, 22}) {
    std::uint32_t count[2049] = {};
    for (std::size_t i = 0; i < n; ++i) ++count[((src[i] >> shift) & 2047u) + 1];
    for (int b = 0; b < 2048; ++b) count[b + 1] += count[b];
    for (std::size_t i = 0; i < n; ++i) dst[count[(src[i] >> shift) & 2047u]++] = src[i];
    std::swap(src, dst);
  }
  // Three passes: the sorted ids are in tmp.
  ids->swap(tmp);
}

// Sorts keys (30-bit Morton code << 32 | index, indices ascending on entry) by their code, stably:
// LSD radix sort in two passes of 15 bits, which is their order as integers. std::sort of 10^6
// groups by a code read through an index took most of a second.
void SortKeys(std::vector<std::uint64_t>* keys) {
  std::vector<std::uint64_t> tmp(keys->size());
  std::uint64_t* src = keys->data();
  std::uint64_t* dst = tmp.data();
  for (int shift : {32, 47}) {
    std::vector<std::size_t> count((1u << 15) + 1, 0);
    for (std::size_t i = 0; i < keys->size(); ++i) ++count[((src[i] >> shift) & 0x7fffu) + 1];
    for (std::size_t b = 0; b + 1 < count.size(); ++b) count[b + 1] += count[b];
    for (std::size_t i = 0; i < keys->size(); ++i)
      dst[count[(src[i] >> shift) & 0x7fffu]++] = src[i];
    std::swap(src, dst);
  }
  // Two passes: the sorted keys are back in *keys.
}

void SortUniqueIds(std::vector<PointId>* ids) {
  SortIds(ids);
  ids->erase(std::unique(ids->begin(), ids->end()), ids->end());
}

}  // namespace

struct HoughOctree::Query {
  Eigen::Vector3d v;  // eye − origin
  double margin;      // |f_v| below this cannot be trusted
#ifdef __SSE2__
  // A first pass in single precision, four duals at a time: beyond `margin_f` its sign is that of
  // the double evaluation, so it decides; anything within goes to the double path.
  bool use_float = false;
  __m128 vx, vy, vz, margin_f;
  __m128 v4, half_v4, node_margin;  // (v, 0), (v/2, 0) and the margin for node boxes
#endif
};

namespace {

#ifdef __SSE2__
// Bit k of *inside: f_v(h_{f+k}) > margin_f; of *unsure: |f_v| ≤ margin_f (k < 4). Reads four
// duals from `h` (the stored array is padded).
template <typename Q>
inline void Eval4(const float* h, const Q& q, int* inside, int* unsure) {
  const __m128 r0 = _mm_loadu_ps(h), r1 = _mm_loadu_ps(h + 4), r2 = _mm_loadu_ps(h + 8);
  // x0 y0 z0 x1 | y1 z1 x2 y2 | z2 x3 y3 z3 to x, y, z of the four duals.
  const __m128 x =
      _mm_shuffle_ps(r0, _mm_shuffle_ps(r1, r2, _MM_SHUFFLE(1, 1, 2, 2)), _MM_SHUFFLE(2, 0, 3, 0));
  const __m128 y =
      _mm_shuffle_ps(_mm_shuffle_ps(r0, r1, _MM_SHUFFLE(0, 0, 1, 1)),
                     _mm_shuffle_ps(r1, r2, _MM_SHUFFLE(2, 2, 3, 3)), _MM_SHUFFLE(2, 0, 2, 0));
  const __m128 z =
      _mm_shuffle_ps(_mm_shuffle_ps(r0, r1, _MM_SHUFFLE(1, 1, 2, 2)),
                     _mm_shuffle_ps(r2, r2, _MM_SHUFFLE(3, 3, 0, 0)), _MM_SHUFFLE(2, 0, 2, 0));
  const __m128 f =
      _mm_add_ps(_mm_add_ps(_mm_mul_ps(x, _mm_sub_ps(q.vx, x)), _mm_mul_ps(y, _mm_sub_ps(q.vy, y))),
                 _mm_mul_ps(z, _mm_sub_ps(q.vz, z)));
  const __m128 abs = _mm_and_ps(f, _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff)));
  *inside = _mm_movemask_ps(_mm_cmpgt_ps(f, q.margin_f));
  *unsure = _mm_movemask_ps(_mm_cmple_ps(abs, q.margin_f));
}

// Set bits of a 4-bit lane mask (no popcnt instruction in the baseline ISA).
inline std::uint32_t Bits4(int mask) { return (0x4332322132212110ull >> (4 * mask)) & 15u; }

// Over the duals [fb, fe): how many are inside; false when one is within the float margin.
template <typename Q>
inline bool CountInsideFloat(const float* faces, std::uint32_t fb, std::uint32_t fe, const Q& q,
                             std::uint32_t* count) {
  std::uint32_t in = 0;
  for (std::uint32_t f = fb; f < fe; f += 4) {
    int inside, unsure;
    Eval4(faces + 3 * f, q, &inside, &unsure);
    const int lanes = (1 << std::min<std::uint32_t>(4, fe - f)) - 1;
    if (unsure & lanes) return false;
    in += Bits4(inside & lanes);
  }
  *count = in;
  return true;
}

// The same at two eyes, and whether any dual changes side.
template <typename Q>
inline bool CountInsideFloat(const float* faces, std::uint32_t fb, std::uint32_t fe, const Q& q0,
                             const Q& q1, std::uint32_t* count0, std::uint32_t* count1,
                             bool* changes) {
  std::uint32_t in0 = 0, in1 = 0;
  int changed = 0;
  for (std::uint32_t f = fb; f < fe; f += 4) {
    int i0, u0, i1, u1;
    Eval4(faces + 3 * f, q0, &i0, &u0);
    Eval4(faces + 3 * f, q1, &i1, &u1);
    const int lanes = (1 << std::min<std::uint32_t>(4, fe - f)) - 1;
    if ((u0 | u1) & lanes) return false;
    in0 += Bits4(i0 & lanes);
    in1 += Bits4(i1 & lanes);
    changed |= (i0 ^ i1) & lanes;
  }
  *count0 = in0;
  *count1 = in1;
  *changes = changed != 0;
  return true;
}

// Classify in single precision: lo and hi are read as four floats each (the fourth lane holds the
// next member and is masked off); node_margin bounds the float error as for the duals.
template <typename Q>
inline Side ClassifyFloat(const float* lo, const float* hi, const Q& q) {
  const __m128 keep = _mm_castsi128_ps(_mm_setr_epi32(-1, -1, -1, 0));
  // Zero the fourth lane of hi (an integer, maybe a denormal as a float, which is slow).
  const __m128 l = _mm_loadu_ps(lo), h = _mm_and_ps(_mm_loadu_ps(hi), keep);
  const __m128 fl = _mm_mul_ps(l, _mm_sub_ps(q.v4, l)), fh = _mm_mul_ps(h, _mm_sub_ps(q.v4, h));
  const __m128 c = _mm_min_ps(_mm_max_ps(q.half_v4, l), h);
  const __m128 tmin = _mm_and_ps(_mm_min_ps(fl, fh), keep);
  const __m128 tmax = _mm_and_ps(_mm_mul_ps(c, _mm_sub_ps(q.v4, c)), keep);
  // Horizontal sums of lanes 0..2 (lane 3 is zero), both at once.
  const __m128 lo2 = _mm_movelh_ps(tmin, tmax), hi2 = _mm_movehl_ps(tmax, tmin);
  const __m128 s = _mm_add_ps(lo2, hi2);  // (min0+min2, min1+min3, max0+max2, max1+max3)
  const __m128 t = _mm_add_ps(s, _mm_shuffle_ps(s, s, _MM_SHUFFLE(2, 3, 0, 1)));
  const float fmin = _mm_cvtss_f32(t), fmax = _mm_cvtss_f32(_mm_movehl_ps(t, t));
  const float m = _mm_cvtss_f32(q.node_margin);
  if (fmin > m) return Side::kInside;
  if (fmax < -m) return Side::kOutside;
  return Side::kStraddle;
}
#endif

}  // namespace

HoughOctree::Query HoughOctree::MakeQuery(const Eigen::Vector3d& eye) const {
  CheckEye(eye);
  Query q;
  q.v = eye - origin_;
  const double vn = q.v.norm(), h = max_h_;
  // Moving h by δ changes f_v by at most δ·|v − h − h′| ≤ δ(|v| + 2H + δ); the rest covers the
  // rounding of v and of evaluating f_v in double.
  q.margin = delta_h_ * (vn + 2 * h + delta_h_) + 1e-13 * (h * vn + h * h) +
             std::numeric_limits<double>::min();
#ifdef __SSE2__
  // Rounding v to float and the five float operations of f_v stay below 5.1·2^-24·(H|v| + H²)
  // (Cauchy–Schwarz over the coordinates); 1e-36 covers underflow. Far eyes keep to double.
  if (q.v.cwiseAbs().maxCoeff() < 1e30 && h < 1e30) {
    const double m = q.margin + 4e-7 * (h * vn + h * h) + 1e-36;
    q.use_float = true;
    q.vx = _mm_set1_ps(static_cast<float>(q.v.x()));
    q.vy = _mm_set1_ps(static_cast<float>(q.v.y()));
    q.vz = _mm_set1_ps(static_cast<float>(q.v.z()));
    q.margin_f = _mm_set1_ps(static_cast<float>(m) * (1 + 1e-6f));  // rounded up
    // Box corners have coordinates up to H, so norms up to √3·H: a bound three times larger.
    const double mn = q.margin + 1.2e-6 * (h * vn + h * h) + 1e-36;
    q.v4 = _mm_setr_ps(static_cast<float>(q.v.x()), static_cast<float>(q.v.y()),
                       static_cast<float>(q.v.z()), 0);
    q.half_v4 = _mm_mul_ps(q.v4, _mm_set1_ps(0.5f));
    q.node_margin = _mm_set1_ps(static_cast<float>(mn) * (1 + 1e-6f));
  }
#endif
  return q;
}

// Extract (q1 null) visits the leaves whose box straddles the sphere of q0. Update visits those
// straddling either sphere, and those strictly between them only when a group below is tested
// exactly (its point's other group decides too); everything else keeps its status.
template <typename Visit>
void HoughOctree::Traverse(const Query& q0, const Query* q1, std::size_t* work,
                           Visit&& visit) const {
  if (nodes_.empty()) return;
  std::uint32_t stack[8 * kMortonLevels + 16];
  int top = 0;
  stack[top++] = 0;
  std::size_t visited = 0;
  auto ClassifyNode = [](const Node& node, const Query& q) {
#ifdef __SSE2__
    if (q.use_float) return ClassifyFloat(node.lo, node.hi, q);
#endif
    return Classify(node.lo, node.hi, q.v, q.margin);
  };
  // Leaves are visited a few behind their discovery, so that their groups and then their duals
  // are prefetched meanwhile: the traversal is bound by memory latency, not arithmetic.
  struct Leaf {
    std::uint32_t gb, ge;
    bool exact_only;
  };
  constexpr std::uint32_t kLag = 4, kRing = 2 * kLag;
  Leaf ring[kRing];
  std::uint32_t head = 0, tail = 0;  // leaves found; leaves visited
  auto prefetch_faces = [&](const Leaf& l) {
    const char* a = reinterpret_cast<const char*>(faces_[groups_[l.gb].face_begin].data());
    const char* e = reinterpret_cast<const char*>(faces_[groups_[l.ge].face_begin].data());
    for (; a < e + 12; a += 64) __builtin_prefetch(a);
  };
  auto push_leaf = [&](std::uint32_t gb, std::uint32_t ge, bool exact_only) {
    ring[tail % kRing] = {gb, ge, exact_only};
    __builtin_prefetch(&groups_[gb]);
    __builtin_prefetch(&groups_[ge]);
    ++tail;
    if (tail - head > kLag) prefetch_faces(ring[(tail - 1 - kLag) % kRing]);
    if (tail - head == kRing) {
      const Leaf& l = ring[head++ % kRing];
      visit(l.gb, l.ge, l.exact_only);
    }
  };
  while (top > 0) {
    const Node& node = nodes_[stack[--top]];
    ++visited;
    const Side s0 = ClassifyNode(node, q0);
    bool exact_only = false;  // strictly between the spheres: only exact groups can change
    if (s0 != Side::kStraddle) {
      if (q1 == nullptr) continue;
      const Side s1 = ClassifyNode(node, *q1);
      if (s1 == s0 || (s1 != Side::kStraddle && !(node.count & kHasExact))) continue;
      exact_only = s1 != Side::kStraddle;
    }
    const std::uint32_t count = node.count & kCountMask;
    if (node.count & kLeaf) {
      push_leaf(node.begin, node.begin + count, exact_only);
    } else {
      for (std::uint32_t c = 0; c < count; ++c) stack[top++] = node.begin + c;
    }
  }
  for (std::uint32_t i = tail > kLag ? tail - kLag : head; i < tail; ++i) {
    if (i >= head) prefetch_faces(ring[i % kRing]);
  }
  while (head < tail) {
    const Leaf& l = ring[head++ % kRing];
    visit(l.gb, l.ge, l.exact_only);
  }
  if (work != nullptr) *work += visited;
}

HoughOctree::HoughOctree(const Points& points, const Umbrellas& umbrellas,
                         const HoughOctreeOptions& options)
    : points_(&points), umbrellas_(&umbrellas) {
  ValidateUmbrellas(umbrellas, points.size());
  if (points.size() > kIdMask) {
    throw Error(ErrorCode::kResourceExhausted, "Hough index: " + std::to_string(points.size()) +
                                                   " points exceed the limit of " +
                                                   std::to_string(kIdMask));
  }
  if (options.leaf_size < 1) {
    throw Error(ErrorCode::kInvalidArgument, "Hough index: leaf_size must be at least 1");
  }
  Build(options);
}

void HoughOctree::Build(const HoughOctreeOptions& options) {
  const Points& points = *points_;
  const Umbrellas& um = *umbrellas_;
  const std::size_t n = points.size();
  const int threads = options.threads;

  // The origin: the centre, unless many planes pass near it (then a shifted candidate).
  const Bounds bounds = ComputeBounds(points);
  double diag = bounds.Diagonal();
  if (!(diag > 0)) diag = 1;
  {
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> sample;  // (point, unit normal)
    const std::size_t stride = std::max<std::size_t>(1, n / 20000);
    for (std::size_t p = 0; p < n; p += stride) {
      if (um.umbrella_count[p] == 0) continue;
      bool found = false;
      ForEachFace(um, um.first_umbrella[p], [&](PointId o, PointId a, PointId b) {
        if (found) return;
        const Eigen::Vector3d nn = (points[a] - points[o]).cross(points[b] - points[o]);
        if (nn.norm() > 0) {
          sample.emplace_back(points[o], nn.normalized());
          found = true;
        }
      });
    }
    std::vector<Eigen::Vector3d> candidates{bounds.Center()};
    for (int axis = 0; axis < 3; ++axis) {
      for (double s : {0.25, -0.25}) {
        candidates.push_back(bounds.Center() + s * diag * Eigen::Vector3d::Unit(axis));
      }
    }
    std::size_t best = std::numeric_limits<std::size_t>::max();
    for (const Eigen::Vector3d& c : candidates) {
      std::size_t near = 0;
      for (const auto& [p, nn] : sample) near += std::abs(nn.dot(p - c)) < 0.01 * diag;
      if (near < best) {
        best = near;
        origin_ = c;
      }
    }
  }
  double radius = 0;
  for (const auto& p : points) radius = std::max(radius, (p - origin_).norm());
  const double tau_d = 1e-8 * std::max(radius, 1e-300);

  // Faces per point, then their duals (parallel over points). Points are taken in the order of
  // their umbrellas, which is spatial: a face reads three points, and in id order (random on many
  // clouds) nearly every read would miss the cache; in spatial order the points a face reads were
  // mostly just read for a neighbour.
  const std::size_t nu = um.num_umbrellas();
  std::vector<PointId> by_space;  // points with umbrellas, in the order of their first umbrella
                                  // (an umbrella no point lists is ignored, as in queries)
  by_space.reserve(n);
  for (std::size_t u = 0; u < nu; ++u) {
    const PointId p = um.owner[u];
    if (um.umbrella_count[p] > 0 && um.first_umbrella[p] == u) by_space.push_back(p);
  }
  stats_.without_umbrella = n - by_space.size();
  const std::size_t m = by_space.size();
  std::vector<std::uint32_t> offset(m + 1, 0);
  for (std::size_t i = 0; i < m; ++i) {
    const PointId p = by_space[i];
    std::uint32_t count = 0;
    for (std::size_t u = um.first_umbrella[p]; u < um.first_umbrella[p] + um.umbrella_count[p];
         ++u) {
      for (std::uint32_t s = um.ring_begin[u]; s < um.ring_begin[u + 1]; ++s) count += !um.open[s];
    }
    offset[i + 1] = offset[i] + count;
  }
  std::vector<Eigen::Vector3f> duals(offset[m]);
  std::vector<std::uint8_t> sigma(offset[m]);
  std::vector<std::uint8_t> kind(m, kNoFaces);
  std::vector<std::uint32_t> sigma_count(m, 0);
  ParallelFor(m, threads, 2048, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      if (offset[i] == offset[i + 1]) continue;
      const PointId p = by_space[i];
      std::uint32_t f = offset[i];
      bool ill = false;
      const Eigen::Vector3d pr = points[p] - origin_;
      for (std::size_t u = um.first_umbrella[p]; u < um.first_umbrella[p] + um.umbrella_count[p];
           ++u) {
        ForEachFace(um, u, [&](PointId o, PointId a, PointId b) {
          const Eigen::Vector3d da = points[a] - points[o], db = points[b] - points[o];
          const Eigen::Vector3d nn = da.cross(db);
          const double len = nn.norm();
          double d = 0;
          Eigen::Vector3d unit = Eigen::Vector3d::Zero();
          if (len == 0 || len < kMinSine * da.norm() * db.norm()) {
            ill = true;
          } else {
            unit = nn / len;
            d = unit.dot(pr);
            if (std::abs(d) < tau_d) ill = true;
          }
          duals[f] = (d * unit).cast<float>();
          sigma[f] = d < 0;
          ++f;
        });
      }
      kind[i] = ill ? kIllConditioned : kIndexed;
      // σ = 0 faces first, so a mixed point's two groups are contiguous ranges.
      std::uint32_t zeros = offset[i];
      for (std::uint32_t g = offset[i]; g < offset[i + 1]; ++g) {
        if (!sigma[g]) {
          std::swap(duals[g], duals[zeros]);
          std::swap(sigma[g], sigma[zeros]);
          ++zeros;
        }
      }
      sigma_count[i] = offset[i + 1] - zeros;
    }
  });
  std::vector<std::uint8_t>().swap(sigma);

  // Groups and the exact lists.
  struct Pending {
    std::uint32_t point_flags, face_begin, face_end;
  };
  std::vector<Pending> pending;
  pending.reserve(m + m / 8);
  for (std::size_t i = 0; i < m; ++i) {
    const PointId p = by_space[i];
    if (kind[i] == kNoFaces) continue;
    if (kind[i] == kIllConditioned) {
      always_exact_.push_back(p);
      continue;
    }
    const std::uint32_t nf = offset[i + 1] - offset[i], s1 = sigma_count[i];
    const bool mixed = s1 > 0 && s1 < nf;
    std::uint32_t flags = p;
    if (mixed) {
      flags |= kExact;
      exact_on_visit_.push_back(p);
    }
    const std::uint32_t split = offset[i + 1] - s1;
    if (split > offset[i]) pending.push_back({flags, offset[i], split});
    if (s1 > 0) pending.push_back({flags | kSigma, split, offset[i + 1]});
  }
  std::sort(always_exact_.begin(), always_exact_.end());
  std::sort(exact_on_visit_.begin(), exact_on_visit_.end());
  std::vector<PointId>().swap(by_space);

  // Morton order of the groups' mean duals over the duals' bounding box.
  const std::size_t num_pending = pending.size();
  std::vector<Eigen::Vector3f> mean(num_pending);
  std::vector<double> max_norm((num_pending + 8191) / 8192, 0.0);
  ParallelFor(num_pending, threads, 8192, [&](std::size_t begin, std::size_t end) {
    double largest = 0;
    for (std::size_t g = begin; g < end; ++g) {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (std::uint32_t f = pending[g].face_begin; f < pending[g].face_end; ++f) {
        sum += duals[f].cast<double>();
        largest = std::max(largest, static_cast<double>(duals[f].norm()));
      }
      mean[g] = (sum / (pending[g].face_end - pending[g].face_begin)).cast<float>();
    }
    max_norm[begin / 8192] = largest;  // blocks start at multiples of the grain
  });
  for (double v : max_norm) max_h_ = std::max(max_h_, v);
  Eigen::Vector3f lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::max());
  Eigen::Vector3f hi = -lo;
  for (const Eigen::Vector3f& c : mean) {
    lo = lo.cwiseMin(c);
    hi = hi.cwiseMax(c);
  }
  // Sort keys: the Morton code above the group's index, so that plain integer order is the
  // Morton order with ties in pending order.
  std::vector<std::uint64_t> key(num_pending);
  const Eigen::Vector3d extent = (hi - lo).cast<double>().cwiseMax(1e-300);
  ParallelFor(num_pending, threads, 16384, [&](std::size_t begin, std::size_t end) {
    for (std::size_t g = begin; g < end; ++g) {
      std::uint32_t c[3];
      for (int a = 0; a < 3; ++a) {
        const double t = (static_cast<double>(mean[g][a]) - lo[a]) / extent[a];
        c[a] = static_cast<std::uint32_t>(std::clamp(t * 1024.0, 0.0, 1023.0));
      }
      const std::uint64_t code = Spread(c[0]) | (Spread(c[1]) << 1) | (Spread(c[2]) << 2);
      key[g] = code << 32 | g;
    }
  });
  std::vector<Eigen::Vector3f>().swap(mean);
  SortKeys(&key);

  // Groups and their duals in Morton order: offsets first, then the copies in parallel.
  groups_.resize(num_pending + 1);
  std::vector<std::uint32_t> sorted_code(num_pending);
  {
    std::uint32_t at = 0;
    for (std::size_t i = 0; i < num_pending; ++i) {
      const Pending& g = pending[key[i] & 0xffffffffu];
      groups_[i] = {g.point_flags, at};
      at += g.face_end - g.face_begin;
      sorted_code[i] = static_cast<std::uint32_t>(key[i] >> 32);
    }
    groups_[num_pending] = {0, at};
  }
  faces_.resize(groups_[num_pending].face_begin + 3, Eigen::Vector3f::Zero());  // Eval4 reads up
                                                                                // to 3 past a group
  ParallelFor(num_pending, threads, 8192, [&](std::size_t begin, std::size_t end) {
    for (std::size_t i = begin; i < end; ++i) {
      const Pending& g = pending[key[i] & 0xffffffffu];
      std::copy(duals.begin() + g.face_begin, duals.begin() + g.face_end,
                faces_.begin() + groups_[i].face_begin);
    }
  });
  exact_groups_.assign(2 * exact_on_visit_.size(), 0);
  for (std::size_t i = 0; i < num_pending; ++i) {
    const std::uint32_t flags = groups_[i].point_flags;
    if (!(flags & kExact)) continue;
    const std::size_t e =
        std::lower_bound(exact_on_visit_.begin(), exact_on_visit_.end(), flags & kIdMask) -
        exact_on_visit_.begin();
    exact_groups_[2 * e + ((flags & kSigma) ? 1 : 0)] = static_cast<std::uint32_t>(i);
  }
  std::vector<std::uint64_t>().swap(key);
  std::vector<Pending>().swap(pending);
  std::vector<Eigen::Vector3f>().swap(duals);

  // The linear octree: split sorted ranges by successive octal digits of the Morton code.
  const std::uint32_t num_groups = static_cast<std::uint32_t>(num_pending);
  const std::uint32_t leaf = static_cast<std::uint32_t>(options.leaf_size);
  if (num_groups > 0) {
    struct Task {
      std::uint32_t node, begin, end;
      int level;
    };
    auto digit = [&](std::uint32_t g, int level) {
      return (sorted_code[g] >> (3 * (kMortonLevels - 1 - level))) & 7u;
    };
    std::vector<Task> tasks{{0, 0, num_groups, 0}};
    nodes_.push_back(Node{});
    for (std::size_t t = 0; t < tasks.size(); ++t) {
      Task task = tasks[t];
      while (task.end - task.begin > leaf && task.level < kMortonLevels &&
             digit(task.begin, task.level) == digit(task.end - 1, task.level)) {
        ++task.level;  // a single occupied child: no node for it
      }
      Node& node = nodes_[task.node];
      node.begin = task.begin;  // at most 2 · kIdMask groups: the count fits in 30 bits
      node.count = (task.end - task.begin) | kLeaf;
      if (task.end - task.begin <= leaf || task.level >= kMortonLevels) continue;
      const std::uint32_t child_begin = static_cast<std::uint32_t>(nodes_.size());
      std::uint32_t children = 0;
      for (std::uint32_t i = task.begin; i < task.end;) {
        std::uint32_t j = i;
        while (j < task.end && digit(j, task.level) == digit(i, task.level)) ++j;
        tasks.push_back({static_cast<std::uint32_t>(nodes_.size()), i, j, task.level + 1});
        nodes_.push_back(Node{});
        ++children;
        i = j;
      }
      nodes_[task.node].begin = child_begin;
      nodes_[task.node].count = children;
    }
    // Tight boxes and kHasExact, leaves from their groups, then parents (children always follow
    // parents).
    for (std::size_t k = nodes_.size(); k-- > 0;) {
      Node& node = nodes_[k];
      for (int a = 0; a < 3; ++a) {
        node.lo[a] = std::numeric_limits<float>::max();
        node.hi[a] = -std::numeric_limits<float>::max();
      }
      auto extend = [&](const float* l, const float* h) {
        for (int a = 0; a < 3; ++a) {
          node.lo[a] = std::min(node.lo[a], l[a]);
          node.hi[a] = std::max(node.hi[a], h[a]);
        }
      };
      const std::uint32_t count = node.count & kCountMask;
      bool exact = false;
      if (node.count & kLeaf) {
        for (std::uint32_t g = node.begin; g < node.begin + count; ++g) {
          exact |= (groups_[g].point_flags & kExact) != 0;
        }
        for (std::uint32_t f = groups_[node.begin].face_begin;
             f < groups_[node.begin + count].face_begin; ++f) {
          extend(faces_[f].data(), faces_[f].data());
        }
      } else {
        for (std::uint32_t c = 0; c < count; ++c) {
          const Node& child = nodes_[node.begin + c];
          extend(child.lo, child.hi);
          exact |= (child.count & kHasExact) != 0;
        }
      }
      if (exact) node.count |= kHasExact;
    }
  }
  // Stored duals differ from the exact ones by float rounding (≤ 2^-24·√3·|h|) and by the
  // double evaluation of the plane (≤ ~10ε/sine·radius with sine ≥ kMinSine): both covered.
  delta_h_ = 2e-7 * max_h_ + 1e-9 * radius;

  stats_.groups = num_groups;
  stats_.faces = groups_.back().face_begin;
  nodes_.shrink_to_fit();  // grown by doubling
  stats_.nodes = nodes_.size();
  stats_.always_exact = always_exact_.size();
  stats_.exact_on_visit = exact_on_visit_.size();
}

// A mixed point's status from its two stored groups, without the exact test when no dual is
// within the margin: front-facing iff inside XOR σ, a silhouette iff both facings occur.
int HoughOctree::DecideExact(std::size_t e, const Query& q) const {
  bool front = false, back = false;
  for (int k = 0; k < 2; ++k) {
    const std::uint32_t g = exact_groups_[2 * e + k];
    const bool sigma = (groups_[g].point_flags & kSigma) != 0;
    for (std::uint32_t f = groups_[g].face_begin; f < groups_[g + 1].face_begin; ++f) {
      const double p = Power(faces_[f], q.v);
      if (std::abs(p) <= q.margin) return -1;
      ((p > 0) != sigma ? front : back) = true;
    }
  }
  return front && back ? 1 : 0;
}

std::vector<PointId> HoughOctree::Extract(const Eigen::Vector3d& eye) const {
  return Extract(eye, nullptr);
}

std::vector<PointId> HoughOctree::Extract(const Eigen::Vector3d& eye, std::size_t* work) const {
  const Query q = MakeQuery(eye);
  std::vector<PointId> result, exact;
  std::size_t faces = 0;
  Traverse(q, nullptr, work, [&](std::uint32_t gb, std::uint32_t ge, bool) {
    faces += groups_[ge].face_begin - groups_[gb].face_begin;
    for (std::uint32_t g = gb; g < ge; ++g) {
      const std::uint32_t flags = groups_[g].point_flags;
      if (flags & kExact) continue;  // from the list below
      const std::uint32_t fb = groups_[g].face_begin, fe = groups_[g + 1].face_begin;
      std::uint32_t inside = 0;
#ifdef __SSE2__
      if (q.use_float && CountInsideFloat(faces_[0].data(), fb, fe, q, &inside)) {
        if (inside > 0 && inside < fe - fb) result.push_back(flags & kIdMask);
        continue;
      }
      inside = 0;
#endif
      bool ambiguous = false;
      for (std::uint32_t f = fb; f < fe; ++f) {
        const double p = Power(faces_[f], q.v);
        if (std::abs(p) <= q.margin) {
          ambiguous = true;
          break;
        }
        inside += p > 0;
      }
      if (ambiguous) {
        exact.push_back(flags & kIdMask);
      } else if (inside > 0 && inside < fe - fb) {
        result.push_back(flags & kIdMask);  // σ is uniform: mixed inside-ness is mixed facing
      }
    }
  });
  // Ambiguous groups, ill-conditioned points and undecided mixed points (disjoint sets).
  exact.insert(exact.end(), always_exact_.begin(), always_exact_.end());
  for (std::size_t e = 0; e < exact_on_visit_.size(); ++e) {
    const int d = DecideExact(e, q);
    if (d < 0) {
      exact.push_back(exact_on_visit_[e]);
    } else if (d > 0) {
      result.push_back(exact_on_visit_[e]);
    }
  }
  SortIds(&exact);
  if (work != nullptr) {
    *work += faces + 2 * exact_on_visit_.size() + kExactTestWork * exact.size();
  }
  for (PointId p : exact) {
    if (IsSgsSilhouette(*points_, *umbrellas_, p, eye, BoundaryMode::kNone)) result.push_back(p);
  }
  SortIds(&result);
  return result;
}

HoughChange HoughOctree::Update(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                                bool want_touched) const {
  const Query q0 = MakeQuery(from), q1 = MakeQuery(to);
  HoughChange out;
  std::vector<PointId> exact;
  std::size_t faces = 0;
  Traverse(q0, &q1, &out.work, [&](std::uint32_t gb, std::uint32_t ge, bool exact_only) {
    for (std::uint32_t g = gb; g < ge; ++g) {
      if (exact_only && !(groups_[g].point_flags & kExact)) continue;
      const std::uint32_t fb = groups_[g].face_begin, fe = groups_[g + 1].face_begin;
      std::uint32_t in0 = 0, in1 = 0;
      bool ambiguous = false, changes = false;
      faces += fe - fb;
      bool decided = false;
#ifdef __SSE2__
      decided = q0.use_float && q1.use_float &&
                CountInsideFloat(faces_[0].data(), fb, fe, q0, q1, &in0, &in1, &changes);
#endif
      for (std::uint32_t f = fb; f < fe && !decided; ++f) {
        const double p0 = Power(faces_[f], q0.v), p1 = Power(faces_[f], q1.v);
        if (std::abs(p0) <= q0.margin || std::abs(p1) <= q1.margin) {
          ambiguous = true;
          break;
        }
        in0 += p0 > 0;
        in1 += p1 > 0;
        changes |= (p0 > 0) != (p1 > 0);
      }
      if (!ambiguous && !changes) continue;
      const std::uint32_t flags = groups_[g].point_flags;
      const PointId id = flags & kIdMask;
      if (ambiguous || (flags & kExact)) {
        exact.push_back(id);
        if (want_touched) out.touched.push_back(id);
        continue;
      }
      const std::uint32_t nf = fe - fb;
      const bool was = in0 > 0 && in0<nf, is = in1> 0 && in1 < nf;
      if (want_touched && (was || is)) out.touched.push_back(id);
      if (was != is) (is ? out.entered : out.left).push_back(id);
    }
  });
  exact.insert(exact.end(), always_exact_.begin(), always_exact_.end());
  SortUniqueIds(&exact);
  std::size_t tests = 0;
  for (PointId p : exact) {
    const auto it = std::lower_bound(exact_on_visit_.begin(), exact_on_visit_.end(), p);
    int was = -1, is = -1;
    if (it != exact_on_visit_.end() && *it == p) {
      was = DecideExact(it - exact_on_visit_.begin(), q0);
      is = DecideExact(it - exact_on_visit_.begin(), q1);
    }
    if (was < 0)
      was = IsSgsSilhouette(*points_, *umbrellas_, p, from, BoundaryMode::kNone), ++tests;
    if (is < 0) is = IsSgsSilhouette(*points_, *umbrellas_, p, to, BoundaryMode::kNone), ++tests;
    if (was != is) (is ? out.entered : out.left).push_back(p);
  }
  out.work += faces + 2 * exact.size() + kExactTestWork * tests;
  SortIds(&out.entered);
  SortIds(&out.left);
  if (want_touched) {
    out.touched.insert(out.touched.end(), always_exact_.begin(), always_exact_.end());
    SortUniqueIds(&out.touched);
  }
  return out;
}

std::vector<PointId> HoughOctree::Candidates(const Eigen::Vector3d& from,
                                             const Eigen::Vector3d& to) const {
  const Query q0 = MakeQuery(from), q1 = MakeQuery(to);
  std::vector<PointId> out;
  Traverse(q0, &q1, nullptr, [&](std::uint32_t gb, std::uint32_t ge, bool exact_only) {
    for (std::uint32_t g = gb; g < ge; ++g) {
      const std::uint32_t flags = groups_[g].point_flags;
      if (exact_only && !(flags & kExact)) continue;
      for (std::uint32_t f = groups_[g].face_begin; f < groups_[g + 1].face_begin; ++f) {
        const double p0 = Power(faces_[f], q0.v), p1 = Power(faces_[f], q1.v);
        if (std::abs(p0) <= q0.margin || std::abs(p1) <= q1.margin || (p0 > 0) != (p1 > 0)) {
          out.push_back(flags & kIdMask);
          break;
        }
      }
    }
  });
  out.insert(out.end(), always_exact_.begin(), always_exact_.end());
  SortUniqueIds(&out);
  return out;
}

std::size_t HoughOctree::MemoryBytes() const {
  return sizeof(*this) + faces_.capacity() * sizeof(Eigen::Vector3f) +
         groups_.capacity() * sizeof(Group) + nodes_.capacity() * sizeof(Node) +
         (always_exact_.capacity() + exact_on_visit_.capacity()) * sizeof(PointId) +
         exact_groups_.capacity() * sizeof(std::uint32_t);
}

}  // namespace ptsil
