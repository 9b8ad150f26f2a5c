#include "mesh_quality.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <numeric>
#include <random>

#include "ptsil/baselines.h"
#include "ptsil/features.h"
#include "ptsil/gabriel.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/knn.h"
#include "ptsil/naive_umbrella.h"
#include "ptsil/onering.h"
#include "ptsil/sgs.h"
#include "ptsil/threshold.h"

namespace ptsil::quality {
namespace {

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

double Ratio(std::size_t num, std::size_t den, std::size_t none) {
  if (den == 0) return none == 0 ? 1.0 : 0.0;
  return static_cast<double>(num) / static_cast<double>(den);
}

Prf MakePrf(double precision, double recall) {
  Prf p;
  p.precision = precision;
  p.recall = recall;
  p.f1 = precision + recall > 0 ? 2 * precision * recall / (precision + recall) : 0.0;
  return p;
}

// Whether x or a 1-ring neighbour of x is set in `flags`.
bool NearFlag(const PointGraph& graph, const std::vector<std::uint8_t>& flags, PointId x) {
  if (flags[x]) return true;
  for (std::uint32_t i = graph.begin[x]; i < graph.begin[x + 1]; ++i) {
    if (flags[graph.adjacent[i]]) return true;
  }
  return false;
}

double MedianNormalError(const CloudTruth& cloud, const std::vector<Eigen::Vector3f>& normals) {
  std::vector<double> errors;
  for (std::size_t i = 0; i < cloud.points.size(); ++i) {
    if (cloud.smooth[i])
      errors.push_back(NormalAngleDeg(normals[i].cast<double>(), cloud.normals[i]));
  }
  return Median(std::move(errors));
}

// The t of `grid` with the best exact F1 of thresholding over the eyes (the first such t).
// Thresholding is monotone in t, so each point's smallest passing t is found by bisection with
// IsThresholdSilhouette and the counts for every t follow by accumulation.
double BestThreshold(const CloudTruth& cloud, const std::vector<Eigen::Vector3f>& normals,
                     const std::vector<std::vector<std::uint8_t>>& truth,
                     const std::vector<Eigen::Vector3d>& eyes, std::vector<double> grid) {
  std::sort(grid.begin(), grid.end());
  if (grid.empty()) return 0;
  // predicted[i] (hits[i]): points (true points) whose smallest passing t is grid[i].
  std::vector<std::size_t> predicted(grid.size() + 1, 0), hits(grid.size() + 1, 0);
  std::size_t true_points = 0;
  for (std::size_t v = 0; v < eyes.size(); ++v) {
    for (PointId p = 0; p < cloud.points.size(); ++p) {
      std::size_t lo = 0, hi = grid.size();  // the first passing index is in [lo, hi]
      while (lo < hi) {
        const std::size_t mid = (lo + hi) / 2;
        if (IsThresholdSilhouette(cloud.points[p], normals[p], eyes[v], grid[mid])) {
          hi = mid;
        } else {
          lo = mid + 1;
        }
      }
      ++predicted[lo];
      hits[lo] += truth[v][p] != 0;
      true_points += truth[v][p] != 0;
    }
  }
  double best_f1 = -1, best_t = grid[0];
  SetCounts c;
  c.truth = true_points;
  for (std::size_t i = 0; i < grid.size(); ++i) {
    c.predicted += predicted[i];
    c.hits += hits[i];
    const double f1 = ExactPrf(c).f1;
    if (f1 > best_f1) {
      best_f1 = f1;
      best_t = grid[i];
    }
  }
  return best_t;
}

}  // namespace

SetCounts& SetCounts::operator+=(const SetCounts& o) {
  predicted += o.predicted;
  truth += o.truth;
  hits += o.hits;
  correct += o.correct;
  found += o.found;
  return *this;
}

Prf ExactPrf(const SetCounts& c) {
  return MakePrf(Ratio(c.hits, c.predicted, c.truth), Ratio(c.hits, c.truth, c.predicted));
}

Prf TolerantPrf(const SetCounts& c) {
  return MakePrf(Ratio(c.correct, c.predicted, c.truth), Ratio(c.found, c.truth, c.predicted));
}

SetCounts CompareSets(const PointGraph& graph, const std::vector<std::uint8_t>& truth,
                      const std::vector<PointId>& predicted) {
  SetCounts c;
  std::vector<std::uint8_t> flags(truth.size(), 0);
  for (PointId p : predicted) flags[p] = 1;
  c.predicted = predicted.size();
  for (PointId p : predicted) {
    c.hits += truth[p] != 0;
    c.correct += NearFlag(graph, truth, p);
  }
  for (PointId x = 0; x < truth.size(); ++x) {
    if (!truth[x]) continue;
    ++c.truth;
    c.found += NearFlag(graph, flags, x);
  }
  return c;
}

RingAgreement CompareRings(const CloudTruth& cloud, const KnnGraph& knn, const Umbrellas& umbrellas,
                           const UmbrellaOptions& options) {
  RingAgreement r;
  const PointGraph& mesh = cloud.one_ring;
  const int k = std::min(options.k, knn.k);
  std::vector<PointId> ring, kept(std::max(k, 1));
  for (PointId p = 0; p < umbrellas.num_points(); ++p) {
    ring.clear();
    const std::size_t u0 = umbrellas.first_umbrella[p];
    for (std::size_t u = u0; u < u0 + umbrellas.umbrella_count[p]; ++u) {
      for (std::uint32_t j = umbrellas.ring_begin[u]; j < umbrellas.ring_begin[u + 1]; ++j)
        ring.push_back(umbrellas.ring[j]);
    }
    std::sort(ring.begin(), ring.end());
    ring.erase(std::unique(ring.begin(), ring.end()), ring.end());
    const PointId* begin = mesh.adjacent.data() + mesh.begin[p];
    const PointId* end = mesh.adjacent.data() + mesh.begin[p + 1];
    r.mesh += end - begin;
    r.ring += ring.size();
    std::size_t held = 0;
    for (const PointId* q = begin; q != end; ++q)
      held += std::binary_search(ring.begin(), ring.end(), *q);
    r.held += held;
    r.equal += held == ring.size() && held == static_cast<std::size_t>(end - begin);
    if (held == static_cast<std::size_t>(end - begin)) continue;
    // The lost ones: which step lost them.
    const PointId* row = knn.Row(p);
    const Eigen::Vector3d normal = umbrellas.normals[p].cast<double>();
    int num_kept = 0;
    if (normal.squaredNorm() > 0) {
      const GabrielTriangle tg = CanonicalGabrielTriangle(cloud.points, p, row, k);
      num_kept =
          FilterNeighbours(cloud.points, p, row, k, normal, tg.circumradius, options, kept.data());
    }
    for (const PointId* q = begin; q != end; ++q) {
      if (std::binary_search(ring.begin(), ring.end(), *q)) continue;
      if (std::find(row, row + k, *q) == row + k) {
        ++r.not_in_knn;
      } else if (normal.squaredNorm() > 0 &&
                 std::find(kept.begin(), kept.begin() + num_kept, *q) == kept.begin() + num_kept) {
        ++r.filtered;
      }
    }
  }
  return r;
}

double RocAuc(const std::vector<float>& scores, const std::vector<std::uint8_t>& positive) {
  std::vector<float> score = scores;  // a NaN score ranks lowest (and keeps the sort well-defined)
  for (float& s : score) {
    if (std::isnan(s)) s = -std::numeric_limits<float>::infinity();
  }
  std::vector<std::uint32_t> order(score.size());
  std::iota(order.begin(), order.end(), 0);
  std::sort(order.begin(), order.end(),
            [&](std::uint32_t a, std::uint32_t b) { return score[a] < score[b]; });
  // Sum over positives of (negatives below + half the negatives tied), by runs of equal scores.
  double wins = 0;
  std::size_t negatives_below = 0, positives = 0;
  for (std::size_t i = 0; i < order.size();) {
    std::size_t j = i, pos = 0, neg = 0;
    for (; j < order.size() && score[order[j]] == score[order[i]]; ++j) {
      (positive[order[j]] ? pos : neg) += 1;
    }
    wins += static_cast<double>(pos) *
            (static_cast<double>(negatives_below) + 0.5 * static_cast<double>(neg));
    negatives_below += neg;
    positives += pos;
    i = j;
  }
  if (positives == 0 || negatives_below == 0) return std::numeric_limits<double>::quiet_NaN();
  return wins / (static_cast<double>(positives) * static_cast<double>(negatives_below));
}

std::vector<double> DefaultThresholds() {
  std::vector<double> t;
  for (int i = 1; i <= 50; ++i) t.push_back(i / 100.0);
  return t;
}

SetCounts ScoreSgs(const CloudTruth& cloud, const Umbrellas& umbrellas,
                   const std::vector<std::vector<std::uint8_t>>& truth,
                   const std::vector<Eigen::Vector3d>& eyes, int threads,
                   const std::vector<std::uint8_t>* excluded, SetCounts* without) {
  SetCounts sum;
  if (without) *without = SetCounts();
  std::vector<std::uint8_t> kept_truth;
  for (std::size_t v = 0; v < eyes.size(); ++v) {
    std::vector<PointId> predicted =
        BruteForceSilhouette(cloud.points, umbrellas, eyes[v], BoundaryMode::kNone, threads);
    sum += CompareSets(cloud.one_ring, truth[v], predicted);
    if (!excluded || !without) continue;
    kept_truth = truth[v];
    for (std::size_t i = 0; i < kept_truth.size(); ++i)
      if ((*excluded)[i]) kept_truth[i] = 0;
    predicted.erase(std::remove_if(predicted.begin(), predicted.end(),
                                   [&](PointId p) { return (*excluded)[p] != 0; }),
                    predicted.end());
    *without += CompareSets(cloud.one_ring, kept_truth, predicted);
  }
  return sum;
}

std::vector<std::uint8_t> SteadySilhouettes(const std::vector<std::vector<std::uint8_t>>& truth) {
  const std::size_t n = truth.empty() ? 0 : truth[0].size();
  std::vector<std::uint8_t> steady(n, 0);
  if (truth.size() < 8) return steady;
  const std::size_t needed = truth.size() - truth.size() / 8;
  for (std::size_t i = 0; i < n; ++i) {
    std::size_t eyes = 0;
    for (const std::vector<std::uint8_t>& t : truth) eyes += t[i] != 0;
    steady[i] = eyes >= needed;
  }
  return steady;
}

namespace {

// Moves every point of `cloud` by a Gaussian of `noise` × its spacing along the truth's normal
// there (see HarnessOptions::noise); points without one stay.
void AddNoise(const MeshTruth& truth, double noise, CloudTruth* cloud) {
  // Box-Muller on mt19937_64 (specified bit for bit, unlike std::normal_distribution).
  std::mt19937_64 rng(7);
  auto uniform = [&rng] { return static_cast<double>(rng() >> 11) * 0x1.0p-53; };
  for (std::size_t i = 0; i < cloud->points.size(); ++i) {
    const Eigen::Vector3d& n = cloud->kind == CloudKind::kVertices
                                   ? truth.vertex_normals[i]
                                   : truth.face_normals[cloud->sample_faces[i]];
    const double r = std::sqrt(-2 * std::log(1 - uniform()));
    cloud->points[i] += noise * cloud->spacing * r * std::cos(2 * kPi * uniform()) * n;
  }
}

}  // namespace

CloudQuality MeasureCloud(const MeshTruth& truth, const CloudTruth& cloud,
                          const std::vector<Eigen::Vector3d>& eyes, const HarnessOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  const int threads = std::max(1, options.threads);
  CloudQuality q;
  q.kind = cloud.kind;
  q.points = cloud.points.size();
  q.spacing = cloud.spacing;
  for (std::size_t i = 0; i < q.points; ++i) {
    q.true_boundary += cloud.boundary[i] != 0;
    q.true_crease += cloud.crease[i] != 0;
    q.smooth += cloud.smooth[i] != 0;
  }
  std::vector<std::vector<std::uint8_t>> silhouettes;
  for (const Eigen::Vector3d& eye : eyes) silhouettes.push_back(TrueSilhouette(truth, cloud, eye));

  UmbrellaOptions uo = options.umbrella;
  uo.threads = threads;
  // What the methods see: the cloud, or its noisy and / or smoothed positions (same ids, truth).
  CloudTruth processed;
  if (options.noise > 0 || options.jet_smoothing > 0) {
    processed = cloud;
    if (options.noise > 0) AddNoise(truth, options.noise, &processed);
    JetSmoothingOptions jo;
    jo.iterations = options.jet_smoothing;
    jo.threads = threads;
    if (jo.iterations > 0) processed.points = JetSmooth(processed.points, uo, jo);
  }
  const CloudTruth& seen = processed.points.empty() ? cloud : processed;
  KnnOptions ko;
  ko.k = uo.k;
  ko.threads = threads;
  const KnnGraph knn = ComputeKnn(seen.points, ko);
  const auto umbrella_start = std::chrono::steady_clock::now();
  const Umbrellas umbrellas = BuildUmbrellas(seen.points, knn, uo);
  q.umbrella_seconds = Seconds(umbrella_start);
  const Umbrellas naive = BuildNaiveUmbrellas(seen.points, knn, uo.k, threads);
  PcaOptions po;
  po.k = uo.k;
  po.threads = threads;
  const PcaResult pca = ComputePca(seen.points, knn, po);

  const std::vector<std::uint8_t> steady = SteadySilhouettes(silhouettes);
  q.steady = static_cast<std::size_t>(std::count(steady.begin(), steady.end(), 1));
  q.sgs = ScoreSgs(seen, umbrellas, silhouettes, eyes, threads, &steady, &q.sgs_unsteady);
  q.naive = ScoreSgs(seen, naive, silhouettes, eyes, threads, &steady, &q.naive_unsteady);

  q.threshold_t = BestThreshold(seen, pca.normals, silhouettes, eyes, options.thresholds);
  for (std::size_t v = 0; v < eyes.size() && !options.thresholds.empty(); ++v) {
    q.threshold +=
        CompareSets(cloud.one_ring, silhouettes[v],
                    ThresholdSilhouette(seen.points, pca.normals, eyes[v], q.threshold_t, threads));
  }

  std::vector<std::uint8_t> detected(q.points);
  for (std::size_t i = 0; i < q.points; ++i) detected[i] = (umbrellas.flags[i] & kBoundary) != 0;
  q.boundary = ScoreBoundary(cloud.boundary, detected);
  if (cloud.kind == CloudKind::kVertices) {
    for (PointId i = 0; i < q.points; ++i)
      q.missed_small_holes += cloud.boundary[i] && !detected[i] && truth.small_hole[i];
    q.rings_sgs = CompareRings(seen, knn, umbrellas, uo);
    q.rings_naive = CompareRings(seen, knn, naive, uo);
  }
  q.normal_sgs = MedianNormalError(cloud, umbrellas.normals);
  q.normal_pca = MedianNormalError(cloud, pca.normals);
  q.auc_sgs = RocAuc(FeatureWeights(seen.points, umbrellas, threads), cloud.crease);
  q.auc_pca = RocAuc(pca.surface_variation, cloud.crease);
  if (q.true_crease == 0) q.auc_sgs = q.auc_pca = std::numeric_limits<double>::quiet_NaN();

  q.stats = ComputeStats(umbrellas);
  for (PointId i = 0; i < q.points; ++i) {
    const int count = umbrellas.umbrella_count[i];
    q.smooth_one_complete +=
        cloud.smooth[i] && count == 1 && umbrellas.IsComplete(umbrellas.first_umbrella[i]);
    q.crease_multi += cloud.crease[i] && count >= 2;
  }
  q.seconds = Seconds(start);
  return q;
}

MeshQuality MeasureMesh(const std::string& path, const std::vector<CloudKind>& kinds,
                        const HarnessOptions& options) {
  const auto start = std::chrono::steady_clock::now();
  MeshQuality m;
  std::string name = path.substr(path.find_last_of('/') + 1);
  if (name.size() > 4 && name.compare(name.size() - 4, 4, ".off") == 0)
    name.resize(name.size() - 4);
  m.name = name;
  const MeshTruth truth = AnalyzeMesh(ReadOffMesh(path));
  m.facts = truth.facts;
  const std::vector<Eigen::Vector3d> eyes = RandomEyes(truth, options.eyes);
  for (CloudKind kind : kinds) {
    const CloudTruth cloud = kind == CloudKind::kVertices
                                 ? VerticesCloud(truth)
                                 : ResampledCloud(truth, ResampledSize(truth));
    m.clouds.push_back(MeasureCloud(truth, cloud, eyes, options));
  }
  m.seconds = Seconds(start);
  return m;
}

const std::vector<std::string>& RealMeshNames() {
  static const std::vector<std::string> names = {"bear",
                                                 "diplodocus",
                                                 "refined_elephant",
                                                 "man",
                                                 "homer",
                                                 "dino",
                                                 "cow",
                                                 "triceratops",
                                                 "femur",
                                                 "knot1",
                                                 "anchor_dense",
                                                 "turbine",
                                                 "rotor_small",
                                                 "couplingdown",
                                                 "mannequin-devil",
                                                 "cylinder_locally_refined",
                                                 "horizons",
                                                 "mushroom",
                                                 "ALSTOM_TEST4",
                                                 "blobby_3cc",
                                                 "polygon_mesh",
                                                 "b9_mesh",
                                                 "ChineseDragon-10kv"};
  return names;
}

std::string MeshDir(const std::string& fallback) {
  const char* env = std::getenv("PTSIL_MESH_DIR");
  return env != nullptr && *env != '\0' ? std::string(env) : fallback;
}

std::string MeshPath(const std::string& dir, const std::string& name) {
  const bool is_file = name.find('/') != std::string::npos ||
                       (name.size() > 4 && name.compare(name.size() - 4, 4, ".off") == 0);
  return is_file ? name : dir + "/" + name + ".off";
}

const char* CloudName(CloudKind kind) { return kind == CloudKind::kVertices ? "A" : "B"; }

}  // namespace ptsil::quality
