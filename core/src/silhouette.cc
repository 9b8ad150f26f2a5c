#include "ptsil/silhouette.h"

#include <algorithm>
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

struct SilhouetteEngine::Impl {
  Impl(Points p, Umbrellas u, const SilhouetteOptions& o)
      : points(std::move(p)), umbrellas(std::move(u)), options(o) {}
  Points points;
  Umbrellas umbrellas;
  SilhouetteOptions options;
  std::vector<Eigen::Vector3f> normals;  // umbrella normals, zero where missing
  std::vector<float> features;
  std::vector<Arc> boundary_arcs;
  std::unique_ptr<HoughOctree> index;  // points to `points` and `umbrellas` above
};

SilhouetteEngine::SilhouetteEngine(Points points, Umbrellas umbrellas,
                                   const SilhouetteOptions& options)
    : impl_(std::make_unique<Impl>(std::move(points), std::move(umbrellas), options)) {
  Impl& m = *impl_;
  ValidatePoints(m.points);
  ValidateUmbrellas(m.umbrellas, m.points.size());
  m.normals = m.umbrellas.normals;
  if (m.normals.size() != m.points.size())
    m.normals.assign(m.points.size(), Eigen::Vector3f::Zero());
  HoughOctreeOptions index_options;
  index_options.boundary_mode = options.boundary_mode;
  index_options.threads = options.threads;
  m.index = std::make_unique<HoughOctree>(m.points, m.umbrellas, index_options);
  m.features = FeatureWeights(m.points, m.umbrellas, options.threads);
  m.boundary_arcs = BoundaryArcs(m.umbrellas);
}

SilhouetteEngine::~SilhouetteEngine() = default;

const Points& SilhouetteEngine::points() const { return impl_->points; }
const Umbrellas& SilhouetteEngine::umbrellas() const { return impl_->umbrellas; }
const std::vector<float>& SilhouetteEngine::feature_weights() const { return impl_->features; }
const std::vector<Arc>& SilhouetteEngine::boundary_arcs() const { return impl_->boundary_arcs; }
std::size_t SilhouetteEngine::IndexBytes() const { return impl_->index->MemoryBytes(); }
BoundaryMode SilhouetteEngine::boundary_mode() const { return impl_->options.boundary_mode; }
std::size_t SilhouetteEngine::points_without_umbrella() const {
  return impl_->index->stats().without_umbrella;
}
const HoughOctreeStats& SilhouetteEngine::index_stats() const { return impl_->index->stats(); }

namespace {
void CheckEye(const Eigen::Vector3d& eye) {
  if (!eye.allFinite() || eye.cwiseAbs().maxCoeff() > 1e100) {
    throw Error(ErrorCode::kInvalidArgument,
                "eye: coordinates must be finite and at most 1e100 in magnitude");
  }
}
}  // namespace

bool SilhouetteEngine::IsSilhouette(PointId p, const Eigen::Vector3d& eye) const {
  if (p >= impl_->points.size()) {
    throw Error(ErrorCode::kInvalidArgument, "point id " + std::to_string(p) + " out of range (" +
                                                 std::to_string(impl_->points.size()) + " points)");
  }
  CheckEye(eye);
  return IsSgsSilhouette(impl_->points, impl_->umbrellas, p, eye, impl_->options.boundary_mode);
}

std::vector<PointId> SilhouetteEngine::BruteForce(const Eigen::Vector3d& eye) const {
  CheckEye(eye);
  return BruteForceSilhouette(impl_->points, impl_->umbrellas, eye, impl_->options.boundary_mode,
                              1);
}

std::vector<PointId> SilhouetteEngine::Extract(const Eigen::Vector3d& eye) const {
  return impl_->index->Extract(eye);
}

std::vector<PointId> SilhouetteEngine::Extract(const Eigen::Vector3d& eye,
                                               std::size_t* work) const {
  return impl_->index->Extract(eye, work);
}

const Eigen::Vector3d& SilhouetteEngine::index_origin() const { return impl_->index->origin(); }

std::vector<PointId> SilhouetteEngine::Candidates(const Eigen::Vector3d& from,
                                                  const Eigen::Vector3d& to) const {
  return impl_->index->Candidates(from, to);
}

void SilhouetteEngine::Changes(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                               std::vector<PointId>* entered, std::vector<PointId>* left,
                               std::vector<PointId>* touched) const {
  Changes(from, to, entered, left, touched, nullptr);
}

void SilhouetteEngine::Changes(const Eigen::Vector3d& from, const Eigen::Vector3d& to,
                               std::vector<PointId>* entered, std::vector<PointId>* left,
                               std::vector<PointId>* touched, std::size_t* work) const {
  HoughChange change = impl_->index->Update(from, to, touched != nullptr);
  *entered = std::move(change.entered);
  *left = std::move(change.left);
  if (touched != nullptr) *touched = std::move(change.touched);
  if (work != nullptr) *work += change.work;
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
                                                 const Eigen::Vector3d& eye) const {
  CheckEye(eye);
  return ptsil::ConsensusArcs(impl_->points, impl_->umbrellas, silhouette, eye,
                              impl_->options.boundary_mode);
}

std::vector<Arc> SilhouetteEngine::ConsensusArcsAt(const std::vector<PointId>& at,
                                                   const std::vector<PointId>& silhouette,
                                                   const Eigen::Vector3d& eye) const {
  CheckEye(eye);
  return ptsil::ConsensusArcsAt(impl_->points, impl_->umbrellas, at, silhouette, eye,
                                impl_->options.boundary_mode);
}

SilhouetteTracker::SilhouetteTracker(std::shared_ptr<const SilhouetteEngine> engine,
                                     SilhouetteMethod method, double threshold, bool track_arcs)
    : engine_(std::move(engine)), method_(method), threshold_(threshold), track_arcs_(track_arcs) {
  if (!engine_) throw Error(ErrorCode::kInvalidArgument, "tracker: no engine");
  if (method_ == SilhouetteMethod::kThreshold && !(threshold_ >= 0 && threshold_ <= 1)) {
    throw Error(ErrorCode::kInvalidArgument,
                "tracker: threshold " + std::to_string(threshold_) + " is not in [0, 1]");
  }
}

namespace {

template <typename T>
std::vector<T> Difference(const std::vector<T>& a, const std::vector<T>& b) {
  std::vector<T> out;
  std::set_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(out));
  return out;
}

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
    std::vector<PointId> now = engine.Extract(eye, &work);
    Diff(silhouette_, now, &delta.added, &delta.removed);
    silhouette_ = std::move(now);
    if (track_arcs_) {
      std::vector<Arc> arcs = engine.ConsensusArcs(silhouette_, eye);
      Diff(arcs_, arcs, &delta.arcs_added, &delta.arcs_removed);
      arcs_ = std::move(arcs);
    }
    extract_work_ = static_cast<double>(work);
    band_cost_ *= kBandCostDecay;
    ++extractions_;
  } else {
    std::vector<PointId> touched;
    std::size_t work = 0;
    engine.Changes(eye_, eye, &delta.added, &delta.removed, track_arcs_ ? &touched : nullptr,
                   &work);
    Apply(&silhouette_, delta.added, delta.removed);
    if (track_arcs_) {
      std::vector<Arc> before;
      for (const Arc& a : arcs_) {
        if (Touches(a, touched)) before.push_back(a);
      }
      const std::vector<Arc> after = engine.ConsensusArcsAt(touched, silhouette_, eye);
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
