#include "ptsil/silhouette.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <iterator>
#include <string>
#include <utility>

#include "ptsil/arcs.h"
#include "ptsil/error.h"
#include "ptsil/features.h"
#include "ptsil/hough_octree.h"
#include "ptsil/sgs.h"
#include "ptsil/threshold.h"

namespace ptsil {

namespace {

void CheckEye(const Eigen::Vector3d& eye) {
  if (!eye.allFinite() || eye.cwiseAbs().maxCoeff() > 1e100) {
    throw Error(ErrorCode::kInvalidArgument,
                "eye: coordinates must be finite and at most 1e100 in magnitude");
  }
}

bool Contains(const std::vector<PointId>& sorted, PointId id) {
  return std::binary_search(sorted.begin(), sorted.end(), id);
}

template <typename T>
std::vector<T> Difference(const std::vector<T>& a, const std::vector<T>& b) {
  std::vector<T> out;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
  return out;
}

// The ids of `ids` that are (in = true) or are not in the sorted `set`, in order; by binary search,
// since `ids` (a change) is usually much smaller than `set` (the boundary points).
std::vector<PointId> Select(const std::vector<PointId>& ids, const std::vector<PointId>& set,
                            bool in) {
  std::vector<PointId> out;
  for (PointId id : ids) {
    if (Contains(set, id) == in) out.push_back(id);
  }
  return out;
}

template <typename T>
std::vector<T> Union(const std::vector<T>& a, const std::vector<T>& b) {
  std::vector<T> out;
  out.reserve(a.size() + b.size());
  std::set_union(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
  return out;
}

// Index work units (one octree node or face dual evaluated) per boundary face facing test and per
// exact point test, for the tracker's cost model.
constexpr std::size_t kBoundaryFaceWork = 2;

// A stored boundary face (p, a, b): a and b, with BoundaryFace::decides in the top bit of a (ids
// are below 2^29, the Hough index's limit).
constexpr PointId kDecides = 1u << 31;
constexpr std::size_t kExactTestWork = 15;

}  // namespace

struct SilhouetteEngine::Impl {
  Impl(Points p, Umbrellas u) : points(std::move(p)), umbrellas(std::move(u)) {}

  // Over B at eye e0 (and e1, if given): the sorted boundary points with a front-facing deciding
  // boundary face (kFrontFacing's addition to sil_none) at each eye, and, with `flipped`, those
  // with a boundary face that changes facing between the two. Returns the faces tested.
  std::size_t FrontBoundary(const Eigen::Vector3d& e0, const Eigen::Vector3d* e1,
                            std::vector<PointId>* front0, std::vector<PointId>* front1,
                            std::vector<PointId>* flipped) const;

  Points points;
  Umbrellas umbrellas;
  std::vector<Eigen::Vector3f> normals;  // umbrella normals, zero where missing
  std::vector<float> features;
  std::vector<Arc> boundary_arcs;
  std::vector<PointId> boundary;                   // B, sorted
  std::vector<std::uint32_t> boundary_face_begin;  // per B point into boundary_faces, plus the end
  std::vector<std::array<PointId, 2>> boundary_faces;  // BoundaryFaces of each B point (kDecides)
  std::unique_ptr<HoughOctree> index;                  // points to `points` and `umbrellas` above
};

std::size_t SilhouetteEngine::Impl::FrontBoundary(const Eigen::Vector3d& e0,
                                                  const Eigen::Vector3d* e1,
                                                  std::vector<PointId>* front0,
                                                  std::vector<PointId>* front1,
                                                  std::vector<PointId>* flipped) const {
  for (std::size_t i = 0; i < boundary.size(); ++i) {
    const Eigen::Vector3d& p = points[boundary[i]];
    bool f0 = false, f1 = false, flip = false;
    for (std::uint32_t k = boundary_face_begin[i]; k < boundary_face_begin[i + 1]; ++k) {
      const bool decides = (boundary_faces[k][0] & kDecides) != 0;
      const Eigen::Vector3d& qa = points[boundary_faces[k][0] & ~kDecides];
      const Eigen::Vector3d& qb = points[boundary_faces[k][1]];
      const bool a = FrontFacing(p, qa, qb, e0);
      f0 |= decides && a;
      if (e1 == nullptr) continue;
      const bool b = FrontFacing(p, qa, qb, *e1);
      f1 |= decides && b;
      flip |= a != b;
    }
    if (f0) front0->push_back(boundary[i]);
    if (f1) front1->push_back(boundary[i]);
    if (flip && flipped != nullptr) flipped->push_back(boundary[i]);
  }
  return boundary_faces.size() * (e1 != nullptr ? 2 : 1);
}

SilhouetteEngine::SilhouetteEngine(Points points, Umbrellas umbrellas,
                                   const SilhouetteOptions& options)
    : impl_(std::make_unique<Impl>(std::move(points), std::move(umbrellas))) {
  Impl& m = *impl_;
  ValidatePoints(m.points);
  ValidateUmbrellas(m.umbrellas, m.points.size());
  m.normals = m.umbrellas.normals;
  if (m.normals.size() != m.points.size())
    m.normals.assign(m.points.size(), Eigen::Vector3f::Zero());
  HoughOctreeOptions index_options;
  index_options.threads = options.threads;
  m.index = std::make_unique<HoughOctree>(m.points, m.umbrellas, index_options);
  m.features = FeatureWeights(m.points, m.umbrellas, options.threads);
  m.boundary_arcs = BoundaryArcs(m.umbrellas);
  std::vector<BoundaryFace> faces;
  m.boundary_face_begin.push_back(0);
  for (PointId p = 0; p < m.points.size(); ++p) {
    if (!HasBoundaryEdge(m.umbrellas, p)) continue;
    BoundaryFaces(m.umbrellas, p, &faces);
    m.boundary.push_back(p);
    for (const BoundaryFace& f : faces) {
      m.boundary_faces.push_back({f.a | (f.decides ? kDecides : 0), f.b});
    }
    m.boundary_face_begin.push_back(static_cast<std::uint32_t>(m.boundary_faces.size()));
  }
  m.boundary.shrink_to_fit();
  m.boundary_face_begin.shrink_to_fit();
  m.boundary_faces.shrink_to_fit();
}

SilhouetteEngine::~SilhouetteEngine() = default;

const Points& SilhouetteEngine::points() const { return impl_->points; }
const Umbrellas& SilhouetteEngine::umbrellas() const { return impl_->umbrellas; }
const std::vector<float>& SilhouetteEngine::feature_weights() const { return impl_->features; }
const std::vector<Arc>& SilhouetteEngine::boundary_arcs() const { return impl_->boundary_arcs; }
const std::vector<PointId>& SilhouetteEngine::boundary_points() const { return impl_->boundary; }
std::size_t SilhouetteEngine::IndexBytes() const {
  return impl_->index->MemoryBytes() +
         (impl_->boundary.capacity() + impl_->boundary_face_begin.capacity()) *
             sizeof(std::uint32_t) +
         impl_->boundary_faces.capacity() * sizeof(impl_->boundary_faces[0]);
}
std::size_t SilhouetteEngine::points_without_umbrella() const {
  return impl_->index->stats().without_umbrella;
}
const HoughOctreeStats& SilhouetteEngine::index_stats() const { return impl_->index->stats(); }

bool SilhouetteEngine::IsSilhouette(PointId p, const Eigen::Vector3d& eye,
                                    BoundaryMode mode) const {
  if (p >= impl_->points.size()) {
    throw Error(ErrorCode::kInvalidArgument, "point id " + std::to_string(p) + " out of range (" +
                                                 std::to_string(impl_->points.size()) + " points)");
  }
  CheckEye(eye);
  return IsSgsSilhouette(impl_->points, impl_->umbrellas, p, eye, mode);
}

std::vector<PointId> SilhouetteEngine::BruteForce(const Eigen::Vector3d& eye,
                                                  BoundaryMode mode) const {
  CheckEye(eye);
  return BruteForceSilhouette(impl_->points, impl_->umbrellas, eye, mode, 1);
}

std::vector<PointId> SilhouetteEngine::Extract(const Eigen::Vector3d& eye, BoundaryMode mode,
                                               std::size_t* work) const {
  const Impl& m = *impl_;
  std::vector<PointId> contour = m.index->Extract(eye, work);  // checks the eye
  switch (mode) {
    case BoundaryMode::kNone:
      return contour;
    case BoundaryMode::kAlwaysOn:
      return Union(contour, m.boundary);
    case BoundaryMode::kFrontFacing:
      break;
  }
  std::vector<PointId> front;
  const std::size_t faces = m.FrontBoundary(eye, nullptr, &front, nullptr, nullptr);
  if (work != nullptr) *work += kBoundaryFaceWork * faces;
  return Union(contour, front);
}

const Eigen::Vector3d& SilhouetteEngine::index_origin() const { return impl_->index->origin(); }

std::vector<PointId> SilhouetteEngine::Candidates(const Eigen::Vector3d& from,
                                                  const Eigen::Vector3d& to,
                                                  BoundaryMode mode) const {
  std::vector<PointId> candidates = impl_->index->Candidates(from, to);
  if (mode != BoundaryMode::kFrontFacing) return candidates;  // B's other additions are constant
  return Union(candidates, impl_->boundary);
}

void SilhouetteEngine::Changes(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                               BoundaryMode mode, std::vector<PointId>* entered,
                               std::vector<PointId>* left, std::vector<PointId>* touched,
                               std::size_t* work) const {
  const Impl& m = *impl_;
  HoughChange change = m.index->Update(from, to, touched != nullptr);  // checks the eyes
  std::size_t cost = change.work;
  if (mode == BoundaryMode::kNone) {
    *entered = std::move(change.entered);
    *left = std::move(change.left);
  } else if (mode == BoundaryMode::kAlwaysOn) {
    // B is on the silhouette at both eyes; its points' silhouette edges change only when a face
    // changes facing at a point on sil_none at either eye, as the index's touched set says.
    *entered = Select(change.entered, m.boundary, false);
    *left = Select(change.left, m.boundary, false);
  } else {
    // sil(b) = sil_none(b) || b ∈ F for b ∈ B: only points in F(from) Δ F(to), or whose
    // sil_none changes, may change.
    std::vector<PointId> front0, front1, flipped;
    cost += kBoundaryFaceWork *
            m.FrontBoundary(from, &to, &front0, &front1, touched != nullptr ? &flipped : nullptr);
    std::vector<PointId> maybe;
    std::set_symmetric_difference(front0.begin(), front0.end(), front1.begin(), front1.end(),
                                  std::back_inserter(maybe));
    for (const std::vector<PointId>* changed : {&change.entered, &change.left}) {
      const std::vector<PointId> b = Select(*changed, m.boundary, true);
      maybe.insert(maybe.end(), b.begin(), b.end());
    }
    std::sort(maybe.begin(), maybe.end());
    maybe.erase(std::unique(maybe.begin(), maybe.end()), maybe.end());
    std::vector<PointId> boundary_entered, boundary_left;
    for (PointId b : maybe) {
      bool none0, none1;
      if (Contains(change.entered, b)) {
        none0 = false, none1 = true;
      } else if (Contains(change.left, b)) {
        none0 = true, none1 = false;
      } else {  // sil_none(b) is the same at both eyes, and b is in exactly one of F(from), F(to)
        none0 = none1 = IsSgsSilhouette(m.points, m.umbrellas, b, from, BoundaryMode::kNone);
        cost += kExactTestWork;
      }
      const bool was = none0 || Contains(front0, b), is = none1 || Contains(front1, b);
      if (was != is) (is ? boundary_entered : boundary_left).push_back(b);
    }
    *entered = Union(Select(change.entered, m.boundary, false), boundary_entered);
    *left = Union(Select(change.left, m.boundary, false), boundary_left);
    // A boundary point's silhouette edges also change when one of its boundary faces changes
    // facing (a boundary edge counts when a face touching it is front-facing).
    if (touched != nullptr) change.touched = Union(change.touched, flipped);
  }
  if (touched != nullptr) *touched = std::move(change.touched);
  if (work != nullptr) *work += cost;
}

bool SilhouetteEngine::IsLongJump(const Eigen::Vector3d& from, const Eigen::Vector3d& to) const {
  const Eigen::Vector3d a = from - impl_->index->origin(), b = to - impl_->index->origin();
  const double na = a.norm(), nb = b.norm();
  if (na == 0 || nb == 0) return true;
  if (std::abs(nb - na) > 0.1 * std::max(na, nb)) return true;
  return a.dot(b) < std::cos(4 * kPi / 180) * na * nb;
}

std::vector<PointId> SilhouetteEngine::Threshold(const Eigen::Vector3d& eye, double t) const {
  CheckEye(eye);
  return ThresholdSilhouette(impl_->points, impl_->normals, eye, t, 1);
}

std::vector<Arc> SilhouetteEngine::ConsensusArcs(const std::vector<PointId>& silhouette,
                                                 const Eigen::Vector3d& eye,
                                                 BoundaryMode mode) const {
  CheckEye(eye);
  return ptsil::ConsensusArcs(impl_->points, impl_->umbrellas, silhouette, eye, mode);
}

std::vector<Arc> SilhouetteEngine::ConsensusArcsAt(const std::vector<PointId>& at,
                                                   const std::vector<PointId>& silhouette,
                                                   const Eigen::Vector3d& eye,
                                                   BoundaryMode mode) const {
  CheckEye(eye);
  return ptsil::ConsensusArcsAt(impl_->points, impl_->umbrellas, at, silhouette, eye, mode);
}

SilhouetteTracker::SilhouetteTracker(std::shared_ptr<const SilhouetteEngine> engine,
                                     SilhouetteMethod method, double threshold, bool track_arcs,
                                     BoundaryMode boundary)
    : engine_(std::move(engine)),
      method_(method),
      threshold_(threshold),
      track_arcs_(track_arcs),
      boundary_(boundary) {
  if (!engine_) throw Error(ErrorCode::kInvalidArgument, "tracker: no engine");
  if (method_ == SilhouetteMethod::kThreshold && !(threshold_ >= 0 && threshold_ <= 1)) {
    throw Error(ErrorCode::kInvalidArgument,
                "tracker: threshold " + std::to_string(threshold_) + " is not in [0, 1]");
  }
}

namespace {

// *added = after \ before, *removed = before \ after (all sorted), in one merge pass.
template <typename T>
void Diff(const std::vector<T>& before, const std::vector<T>& after, std::vector<T>* added,
          std::vector<T>* removed) {
  added->clear();
  removed->clear();
  auto b = before.begin(), a = after.begin();
  while (b != before.end() && a != after.end()) {
    if (*b < *a) {
      removed->push_back(*b++);
    } else if (*a < *b) {
      added->push_back(*a++);
    } else {
      ++a, ++b;
    }
  }
  removed->insert(removed->end(), b, before.end());
  added->insert(added->end(), a, after.end());
}

// (set \ removed) ∪ added, all sorted, removed ⊆ set, added ∩ set = ∅.
template <typename T>
void Apply(std::vector<T>* set, const std::vector<T>& added, const std::vector<T>& removed) {
  std::vector<T> kept = Difference(*set, removed);
  set->clear();
  set->reserve(kept.size() + added.size());
  std::merge(kept.begin(), kept.end(), added.begin(), added.end(), std::back_inserter(*set));
}

// Cost model weights in index work units (one octree node or face dual evaluated, about 10 ns):
// sorting and diffing one silhouette id after an extraction, and finding the silhouette edges of
// one point for consensus arcs (SilhouetteEdges on its umbrellas).
constexpr double kIdCost = 2;
constexpr double kArcPointCost = 20;
constexpr double kBandCostDecay = 0.95;

bool Touches(const Arc& a, const std::vector<PointId>& sorted) {
  return std::binary_search(sorted.begin(), sorted.end(), a[0]) ||
         std::binary_search(sorted.begin(), sorted.end(), a[1]);
}

}  // namespace

SilhouetteDelta SilhouetteTracker::Update(const Eigen::Vector3d& eye) {
  CheckEye(eye);
  const SilhouetteEngine& engine = *engine_;
  SilhouetteDelta delta;
  if (method_ == SilhouetteMethod::kThreshold) {
    std::vector<PointId> now = engine.Threshold(eye, threshold_);
    Diff(silhouette_, now, &delta.added, &delta.removed);
    silhouette_ = std::move(now);
    if (track_arcs_) {
      std::vector<Arc> arcs = MutualEdgeArcs(engine.umbrellas(), silhouette_);
      Diff(arcs_, arcs, &delta.arcs_added, &delta.arcs_removed);
      arcs_ = std::move(arcs);
    }
  } else if (!has_eye_ || engine.IsLongJump(eye_, eye) || !PreferIncremental(eye)) {
    std::size_t work = 0;
    std::vector<PointId> now = engine.Extract(eye, boundary_, &work);
    Diff(silhouette_, now, &delta.added, &delta.removed);
    silhouette_ = std::move(now);
    if (track_arcs_) {
      std::vector<Arc> arcs = engine.ConsensusArcs(silhouette_, eye, boundary_);
      Diff(arcs_, arcs, &delta.arcs_added, &delta.arcs_removed);
      arcs_ = std::move(arcs);
    }
    extract_work_ = static_cast<double>(work);
    band_cost_ *= kBandCostDecay;
    ++extractions_;
  } else {
    std::vector<PointId> touched;
    std::size_t work = 0;
    engine.Changes(eye_, eye, boundary_, &delta.added, &delta.removed,
                   track_arcs_ ? &touched : nullptr, &work);
    Apply(&silhouette_, delta.added, delta.removed);
    if (track_arcs_) {
      std::vector<Arc> before;
      for (const Arc& a : arcs_) {
        if (Touches(a, touched)) before.push_back(a);
      }
      const std::vector<Arc> after = engine.ConsensusArcsAt(touched, silhouette_, eye, boundary_);
      Diff(before, after, &delta.arcs_added, &delta.arcs_removed);
      Apply(&arcs_, delta.arcs_added, delta.arcs_removed);
    }
    const double step = RelativeStep(eye);
    const double cost = static_cast<double>(work) + kArcPointCost * touched.size() +
                        kIdCost * (delta.added.size() + delta.removed.size());
    // Averaged with the previous estimate: one costly step (the eye crossing many coincident
    // planes) should not make the tracker extract for long.
    if (step > 0) band_cost_ = 0.5 * (band_cost_ + std::max(0.0, cost - extract_work_) / step);
    ++incremental_;
  }
  has_eye_ = true;
  eye_ = eye;
  return delta;
}

double SilhouetteTracker::RelativeStep(const Eigen::Vector3d& eye) const {
  const double r = (eye_ - engine_->index_origin()).norm();
  return r > 0 ? (eye - eye_).norm() / r : 0;
}

// Both paths are exact; this only picks the cheaper. An extraction costs its traversal plus
// sorting and diffing the silhouette (and all its arcs); an incremental update costs about the
// same traversal (the nodes straddling both spheres nearly coincide for small steps) plus the
// band between the spheres, which grows with the step.
bool SilhouetteTracker::PreferIncremental(const Eigen::Vector3d& eye) const {
  const double per_id = kIdCost + (track_arcs_ ? kArcPointCost : 0);
  return band_cost_ * RelativeStep(eye) < per_id * silhouette_.size();
}

void SilhouetteTracker::Reset() {
  has_eye_ = false;
  silhouette_.clear();
  silhouette_.shrink_to_fit();
  arcs_.clear();
  arcs_.shrink_to_fit();
}

std::size_t SilhouetteTracker::MemoryBytes() const {
  return sizeof(*this) + silhouette_.capacity() * sizeof(PointId) + arcs_.capacity() * sizeof(Arc);
}

}  // namespace ptsil
