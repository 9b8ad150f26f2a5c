#include "ptsil/osculating_jet.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include <Eigen/Geometry>

#include "neighbour_set.h"
#include "ptsil/parallel.h"

namespace ptsil {
namespace {

// Most two-rings hold about 19 points; beyond this many the fit is determined anyway.
constexpr int kMaxJetPoints = 64;
// The ids a point's gathering has looked at (some 36 in practice) go into a NeighbourSet, whose
// load stays at most one half: gathering stops after this many ids.
constexpr int kMaxSeen = NeighbourSet::kSlots / 2;

// Above this F statistic the cubic jet's residual is smaller than the quadric's by more than noise
// explains (about the 0.1 % level for the two-ring's sizes), so the cubic is used: on noise-free
// patches whose two-ring is lopsided (fillets of CAD tessellations) the quadric's slope at p is
// biased; under noise the cubic fits the noise and its slope is the less stable.
constexpr double kCubicF = 10;

// Columns [From, To) of the Cholesky factor L of the N × N symmetric positive definite matrix a,
// in place (lower triangle read and written), the columns before From done already; false when a
// pivot is not positive. Column by column, the factor of a leading block is finished before the
// next column is touched, so the quadric's fit is ready before the cubic's is attempted. Written
// out with fixed sizes, which the compiler unrolls: Eigen's general code costs several times the
// arithmetic at these sizes.
template <int N, int From, int To>
bool CholeskyColumns(double (&a)[10][10], double (&inv_diagonal)[10]) {
#pragma GCC unroll 10
  for (int j = From; j < To; ++j) {
    double d = a[j][j];
#pragma GCC unroll 10
    for (int k = 0; k < j; ++k) d -= a[j][k] * a[j][k];
    if (!(d > 0)) return false;
    a[j][j] = std::sqrt(d);
    const double inv = inv_diagonal[j] = 1 / a[j][j];
#pragma GCC unroll 10
    for (int i = j + 1; i < N; ++i) {
      double s = a[i][j];
#pragma GCC unroll 10
      for (int k = 0; k < j; ++k) s -= a[i][k] * a[j][k];
      a[i][j] = s * inv;
    }
  }
  return true;
}

// Solves L Lᵀ c = rhs for the leading N × N block of a Cholesky factor L (with the reciprocals of
// its diagonal); returns cᵀ rhs.
template <int N>
double SolveLeading(const double (&l)[10][10], const double (&inv_diagonal)[10], const double* rhs,
                    double* c) {
  double y[N];
#pragma GCC unroll 10
  for (int i = 0; i < N; ++i) {
    double s = rhs[i];
#pragma GCC unroll 10
    for (int k = 0; k < i; ++k) s -= l[i][k] * y[k];
    y[i] = s * inv_diagonal[i];
  }
  double dot = 0;
#pragma GCC unroll 10
  for (int i = N - 1; i >= 0; --i) {
    double s = y[i];
#pragma GCC unroll 10
    for (int k = i + 1; k < N; ++k) s -= l[k][i] * c[k];
    c[i] = s * inv_diagonal[i];
    dot += y[i] * y[i];  // cᵀ rhs = yᵀ y
  }
  return dot;
}

// Whether the leading n × n block of a Cholesky factor is well enough conditioned for its fit to
// mean something: its diagonal spans at most 10⁶.
bool WellConditioned(const double (&l)[10][10], int n) {
  double lo = l[0][0], hi = l[0][0];
  for (int i = 1; i < n; ++i) lo = std::min(lo, l[i][i]), hi = std::max(hi, l[i][i]);
  return lo > 1e-6 * hi;
}

// Adds u^i v^j (i + j ≤ 6) to mom and w u^i v^j (i + j ≤ 3) to wmom.
inline void AddMoments(double u, double v, double w, double (&mom)[7][7], double (&wmom)[4][4]) {
  double up[7], vp[7];
  up[0] = vp[0] = 1;
#pragma GCC unroll 7
  for (int e = 1; e < 7; ++e) up[e] = up[e - 1] * u, vp[e] = vp[e - 1] * v;
#pragma GCC unroll 7
  for (int i = 0; i < 7; ++i) {
#pragma GCC unroll 7
    for (int j = 0; i + j < 7; ++j) mom[i][j] += up[i] * vp[j];
  }
#pragma GCC unroll 4
  for (int i = 0; i < 4; ++i) {
#pragma GCC unroll 4
    for (int j = 0; i + j < 4; ++j) wmom[i][j] += w * up[i] * vp[j];
  }
}

// Monomial k of the jet as (power of u, power of v): 1, u, v, u², uv, v², u³, u²v, uv², v³. The
// quadric's six lead, so one Cholesky factor serves both fits.
constexpr int kPowers[10][2] = {{0, 0}, {1, 0}, {0, 1}, {2, 0}, {1, 1},
                                {0, 2}, {3, 0}, {2, 1}, {1, 2}, {0, 3}};

// The lower triangle of the normal equations' matrix and their right-hand side for the first
// `terms` (6 or 10) monomials, from the sums of AddMoments.
void FillNormalEquations(const double (&mom)[7][7], const double (&wmom)[4][4], int terms,
                         double (&l)[10][10], double (&rhs)[10]) {
#pragma GCC unroll 10
  for (int r = 0; r < terms; ++r) {
    rhs[r] = wmom[kPowers[r][0]][kPowers[r][1]];
#pragma GCC unroll 10
    for (int c = 0; c <= r; ++c)
      l[r][c] = mom[kPowers[r][0] + kPowers[c][0]][kPowers[r][1] + kPowers[c][1]];
  }
}

// The jet's normal at p, or false when p keeps its ring normal.
bool JetNormal(const Points& points, PointId p, const PointId* s, int count,
               const Eigen::Vector3d& z, double cos_omega, Eigen::Vector3d* normal) {
  const Eigen::Vector3d x =
      (std::abs(z.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY())
          .cross(z)
          .normalized();
  const Eigen::Vector3d y = z.cross(x);
  // Offsets in the frame (x, y, z), then scaled to [−1, 1] so that the normal equations are well
  // conditioned at any size.
  const Eigen::Vector3d& P = points[p];
  double local[kMaxJetPoints][3];
  double scale = 0;
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d d = points[s[i]] - P;
    local[i][0] = d.dot(x), local[i][1] = d.dot(y), local[i][2] = d.dot(z);
    scale = std::max(scale, d.squaredNorm());
  }
  if (!(scale > 0)) return false;
  scale = 1 / std::sqrt(scale);
  // Normal equations of the cubic jet from the sums of u^i v^j (i + j ≤ 6) and of w u^i v^j
  // (i + j ≤ 3), in the order of kPowers. p itself adds 1 to the constant's sum.
  double mom[7][7] = {};
  double wmom[4][4] = {};
  double ww = 0;
  mom[0][0] = 1;
  for (int i = 0; i < count; ++i) {
    const double u = local[i][0] * scale, v = local[i][1] * scale, w = local[i][2] * scale;
    AddMoments(u, v, w, mom, wmom);
    ww += w * w;
  }
  // The cubic needs some residual degrees of freedom (the points are count + 1).
  const int dof3 = count + 1 - 10;
  const int terms = dof3 >= 6 ? 10 : 6;
  double l[10][10], rhs[10] = {};
  FillNormalEquations(mom, wmom, terms, l, rhs);
  double inv_diagonal[10];
  const bool quadric = terms == 10 ? CholeskyColumns<10, 0, 6>(l, inv_diagonal)
                                   : CholeskyColumns<6, 0, 6>(l, inv_diagonal);
  if (!quadric || !WellConditioned(l, 6)) return false;
  double c2[6];
  const double rss2 = std::max(0.0, ww - SolveLeading<6>(l, inv_diagonal, rhs, c2));
  double du = c2[1], dv = c2[2];
  if (terms == 10 && rss2 > 0 && CholeskyColumns<10, 6, 10>(l, inv_diagonal) &&
      WellConditioned(l, 10)) {
    double c3[10];
    const double rss3 = std::max(0.0, ww - SolveLeading<10>(l, inv_diagonal, rhs, c3));
    const double f = (rss2 - rss3) / 4 / std::max(rss3 / dof3, 1e-300);
    if (f > kCubicF) du = c3[1], dv = c3[2];
  }
  if (!(std::isfinite(du) && std::isfinite(dv))) return false;
  const Eigen::Vector3d n = (z - du * x - dv * y).normalized();
  if (!(n.dot(z) >= cos_omega)) return false;
  *normal = n;
  return true;
}

}  // namespace

void JetNormals(const Points& points, const Umbrellas& umbrellas,
                const std::vector<Eigen::Vector3f>& ring_normals, double omega, int threads,
                std::vector<Eigen::Vector3f>* normals) {
  const std::size_t n = points.size();
  std::vector<Eigen::Vector3f>& out = *normals;
  out.resize(n);
  const double cos_omega = std::cos(omega);
  ParallelFor(n, threads, 4096, [&](std::size_t begin, std::size_t end) {
    PointId s[kMaxJetPoints];
    NeighbourSet seen(begin, n);
    for (std::size_t i = begin; i < end; ++i) {
      const PointId p = static_cast<PointId>(i);
      out[p] = ring_normals[p];
      if (umbrellas.umbrella_count[p] != 1 || ring_normals[p].isZero()) continue;
      const Eigen::Vector3d z = ring_normals[p].cast<double>();
      int count = 0;
      // q joins once, when it has an umbrella whose normal lies within ω of p's (same patch).
      // The ids looked at go into a small open-addressing set, so that a repeat (most of the
      // second ring) costs neither a search nor a second load of its normal.
      int num_seen = 0;
      auto add = [&](PointId q) {
        if (q == p || count == kMaxJetPoints || num_seen == kMaxSeen) return;
        if (!seen.Insert(p, q)) return;
        ++num_seen;
        // (A point without umbrella has a zero normal, which fails this too: cos ω > 0.)
        const Eigen::Vector3f& nq = ring_normals[q];
        if (std::abs(nq.x() * z.x() + nq.y() * z.y() + nq.z() * z.z()) < cos_omega) return;
        s[count++] = q;
      };
      const std::size_t u = umbrellas.first_umbrella[p];
      for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1]; ++j)
        add(umbrellas.ring[j]);
      const int first_ring = count;
      for (int r = 0; r < first_ring; ++r) {
        const PointId q = s[r];
        if (umbrellas.umbrella_count[q] != 1) continue;
        const std::size_t uq = umbrellas.first_umbrella[q];
        for (std::uint32_t j = umbrellas.ring_begin[uq]; j < umbrellas.ring_begin[uq + 1]; ++j)
          add(umbrellas.ring[j]);
      }
      if (count < kJetMinNeighbours) continue;
      Eigen::Vector3d normal;
      if (JetNormal(points, p, s, count, z, cos_omega, &normal)) out[p] = normal.cast<float>();
    }
  });
}

}  // namespace ptsil
