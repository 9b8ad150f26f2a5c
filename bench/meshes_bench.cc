// Quality on real meshes (issue 10): for each mesh, cloud A (its vertices) and cloud B (a
// blue-noise resampling of its surface), SGS on the §4 umbrellas against SGS on naive umbrellas
// and PCA normal thresholding at its best t, boundary detection, smooth normals and feature
// weights, against the mesh's truth (tests/quality/mesh_truth.h). Measures whatever core builds.
//
//   ptsil-bench-meshes [--dir DIR] [--meshes a,b,c|path.off] [--cloud A|B|both] [--markdown]
//                      [--threads N] [--diag] [--k K] [--gamma G] [--phi-deg D]
//                      [--omega-deg D] [--omega-t-deg D] [--eyes N] [--noise S]
//                      [--jet-smoothing N]
//
// --noise S moves every point by a Gaussian of S spacings along the surface normal after the truth
// is taken (a scan's noise); --jet-smoothing N denoises with N rounds of JetSmooth before every
// method (jet_smoothing.h).
//
// DIR defaults to $PTSIL_MESH_DIR, else <repo>/build/meshes (deploy/fetch-meshes.sh fills it).
// Meshes run in parallel on --threads workers (default: all cores), the largest first.

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <filesystem>
#include <iostream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "mesh_quality.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/parallel.h"
#include "support.h"

#ifndef PTSIL_DEFAULT_MESH_DIR
#define PTSIL_DEFAULT_MESH_DIR "build/meshes"
#endif

namespace {

using namespace ptsil::quality;

struct Flags {
  std::string dir = MeshDir(PTSIL_DEFAULT_MESH_DIR);
  std::vector<std::string> meshes = RealMeshNames();
  std::vector<ptsil::quality::CloudKind> clouds = {CloudKind::kVertices, CloudKind::kResampled};
  bool markdown = false;
  bool diag = false;
  int threads = 0;
  HarnessOptions options;
};

[[noreturn]] void Usage(const std::string& message) {
  std::fprintf(stderr,
               "ptsil-bench-meshes: %s\n"
               "usage: ptsil-bench-meshes [--dir DIR] [--meshes a,b,c|path.off] "
               "[--cloud A|B|both] [--markdown] [--threads N] [--diag] [--k K] [--gamma G] "
               "[--phi-deg D] [--omega-deg D] [--omega-t-deg D] [--eyes N] [--noise S] "
               "[--jet-smoothing N]\n",
               message.c_str());
  std::exit(2);
}

double ParseNumber(const std::string& flag, const std::string& text) {
  std::size_t used = 0;
  double value = 0;
  try {
    value = std::stod(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || !std::isfinite(value)) {
    Usage(flag + ": expected a number, got '" + text + "'");
  }
  return value;
}

int ParseCount(const std::string& flag, const std::string& text) {
  const double v = ParseNumber(flag, text);
  if (v < 0 || v != std::floor(v) || v > 1e6) {
    Usage(flag + ": expected a non-negative integer, got '" + text + "'");
  }
  return static_cast<int>(v);
}

Flags ParseFlags(int argc, char** argv) {
  Flags f;
  constexpr double kDeg = ptsil::kPi / 180;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--markdown") {
      f.markdown = true;
      continue;
    }
    if (arg == "--diag") {
      f.diag = true;
      continue;
    }
    if (arg == "--help" || arg == "-h") Usage("help");
    if (i + 1 >= argc) Usage(arg + ": unknown flag or missing value");
    const std::string value = argv[++i];
    if (arg == "--dir") {
      f.dir = value;
    } else if (arg == "--meshes") {
      f.meshes.clear();
      std::stringstream in(value);
      for (std::string m; std::getline(in, m, ',');) {
        if (!m.empty()) f.meshes.push_back(m);
      }
      if (f.meshes.empty()) Usage("--meshes: no mesh named");
    } else if (arg == "--cloud") {
      if (value == "A") {
        f.clouds = {CloudKind::kVertices};
      } else if (value == "B") {
        f.clouds = {CloudKind::kResampled};
      } else if (value != "both") {
        Usage("--cloud: expected A, B or both, got '" + value + "'");
      }
    } else if (arg == "--threads") {
      f.threads = ParseCount(arg, value);
    } else if (arg == "--k") {
      f.options.umbrella.k = ParseCount(arg, value);
    } else if (arg == "--gamma") {
      f.options.umbrella.gamma = ParseNumber(arg, value);
    } else if (arg == "--phi-deg") {
      f.options.umbrella.phi = ParseNumber(arg, value) * kDeg;
    } else if (arg == "--omega-deg") {
      f.options.umbrella.omega = ParseNumber(arg, value) * kDeg;
    } else if (arg == "--omega-t-deg") {
      f.options.umbrella.omega_t = ParseNumber(arg, value) * kDeg;
    } else if (arg == "--eyes") {
      f.options.eyes = ParseCount(arg, value);
    } else if (arg == "--noise") {
      f.options.noise = ParseNumber(arg, value);
      if (!(f.options.noise >= 0 && f.options.noise <= 1)) Usage("--noise: expected 0..1 spacings");
    } else if (arg == "--jet-smoothing") {
      f.options.jet_smoothing = ParseCount(arg, value);
    } else {
      Usage("unknown flag " + arg);
    }
  }
  try {
    ptsil::ValidateOptions(f.options.umbrella);
    ptsil::JetSmoothingOptions jo;
    jo.iterations = f.options.jet_smoothing;
    ptsil::ValidateJetSmoothing(jo);
  } catch (const std::exception& e) {
    Usage(e.what());
  }
  return f;
}

struct Job {
  std::string path;
  MeshQuality result;
  std::string error;
};

std::string Pair(double a, double b, int digits = 3) {
  return (std::isnan(a) ? "-" : Fixed(a, digits)) + " / " +
         (std::isnan(b) ? "-" : Fixed(b, digits));
}

// "count (p %)": of the true boundary points, or of all points (marked "of n") without any.
std::string BoundaryCell(std::size_t count, std::size_t truth, std::size_t points) {
  const double pct = truth > 0 ? 100.0 * count / truth : points > 0 ? 100.0 * count / points : 0.0;
  return std::to_string(count) + " (" + Fixed(pct, 1) + (truth > 0 ? " %)" : " % of n)");
}

void Print(const Table& table, bool markdown) {
  if (markdown) {
    table.PrintMarkdown(std::cout);
  } else {
    table.Print(std::cout);
  }
}

// Running means over meshes of the numeric columns (NaN entries skipped).
class Means {
 public:
  void Add(std::size_t column, double v) {
    if (column >= sum_.size()) {
      sum_.resize(column + 1, 0);
      count_.resize(column + 1, 0);
    }
    if (std::isnan(v)) return;
    sum_[column] += v;
    ++count_[column];
  }
  double Get(std::size_t column) const {
    return column < sum_.size() && count_[column] > 0 ? sum_[column] / count_[column] : NAN;
  }

 private:
  std::vector<double> sum_;
  std::vector<std::size_t> count_;
};

void PrintQuality(const std::vector<Job>& jobs, CloudKind kind, const Flags& flags) {
  const std::string what = kind == CloudKind::kVertices
                               ? "cloud A (mesh vertices)"
                               : "cloud B (blue-noise resampling, max(V, 5000) points)";
  Table table("Quality on real meshes, " + what + ", " + std::to_string(flags.options.eyes) +
                  " eyes; F1 exact / tolerant (1-ring); PCA thresholding at its best t per mesh "
                  "(an oracle: an upper bound for the baseline)",
              {"mesh", "n", "true bnd", "SGS F1", "SGS P / R exact", "SGS P / R tol", "naive F1",
               "PCA-thr F1", "t", "bnd missed", "bnd extra", "normal° SGS / PCA",
               "feature AUC SGS / PCA", "s"});
  Means means;
  std::size_t rows = 0, open_truth = 0, open_missed = 0, open_extra = 0, closed_points = 0,
              closed_extra = 0;
  for (const Job& job : jobs) {
    if (!job.error.empty()) continue;
    for (const CloudQuality& q : job.result.clouds) {
      if (q.kind != kind) continue;
      const Prf se = ExactPrf(q.sgs), st = TolerantPrf(q.sgs);
      const Prf ne = ExactPrf(q.naive), nt = TolerantPrf(q.naive);
      const Prf te = ExactPrf(q.threshold), tt = TolerantPrf(q.threshold);
      const std::vector<double> values = {
          se.f1, st.f1, se.precision,  se.recall,    st.precision, st.recall, ne.f1,     nt.f1,
          te.f1, tt.f1, q.threshold_t, q.normal_sgs, q.normal_pca, q.auc_sgs, q.auc_pca, q.seconds};
      // Boundary: pooled over the meshes with a boundary (% of their true boundary points) and
      // over the closed ones (% of their points), so that a tiny hole does not dominate.
      if (q.true_boundary > 0) {
        open_truth += q.true_boundary;
        open_missed += q.boundary.missed;
        open_extra += q.boundary.extra;
      } else {
        closed_points += q.points;
        closed_extra += q.boundary.extra;
      }
      for (std::size_t c = 0; c < values.size(); ++c) means.Add(c, values[c]);
      table.AddRow(
          {job.result.name, std::to_string(q.points), std::to_string(q.true_boundary),
           Pair(se.f1, st.f1), Pair(se.precision, se.recall), Pair(st.precision, st.recall),
           Pair(ne.f1, nt.f1), Pair(te.f1, tt.f1), Fixed(q.threshold_t, 2),
           BoundaryCell(q.boundary.missed, q.true_boundary, q.points),
           BoundaryCell(q.boundary.extra, q.true_boundary, q.points),
           Pair(q.normal_sgs, q.normal_pca, 2), Pair(q.auc_sgs, q.auc_pca), Fixed(q.seconds, 2)});
      ++rows;
    }
  }
  if (rows == 0) return;
  auto m = [&](std::size_t c) { return means.Get(c); };
  auto pct = [](std::size_t a, std::size_t b) {
    return b > 0 ? Fixed(100.0 * a / b, 1) + " %" : std::string("-");
  };
  table.AddRow({"mean (" + std::to_string(rows) + ")", "", "", Pair(m(0), m(1)), Pair(m(2), m(3)),
                Pair(m(4), m(5)), Pair(m(6), m(7)), Pair(m(8), m(9)), Fixed(m(10), 2),
                "open: " + pct(open_missed, open_truth),
                "open: " + pct(open_extra, open_truth) +
                    "; closed: " + pct(closed_extra, closed_points) + " of n",
                Pair(m(11), m(12), 2), Pair(m(13), m(14)), Fixed(m(15), 2)});
  Print(table, flags.markdown);
}

void PrintFacts(const std::vector<Job>& jobs, const Flags& flags) {
  Table table(
      "Meshes (faces oriented per component through manifold edges; sharp: dihedral "
      "≥ 40°)",
      {"mesh", "V", "triangles", "components", "flipped", "conflicts", "bnd edges", "sharp edges",
       "non-manifold edges", "dup vertices", "isolated", "zero-area", "skipped faces",
       "bnd / sharp / smooth vertices", "bnd loops (small-hole vertices)"});
  for (const Job& job : jobs) {
    if (!job.error.empty()) continue;
    const MeshFacts& f = job.result.facts;
    table.AddRow(
        {job.result.name, std::to_string(f.vertices), std::to_string(f.triangles),
         std::to_string(f.components), std::to_string(f.flipped_faces),
         std::to_string(f.orientation_conflicts), std::to_string(f.boundary_edges),
         std::to_string(f.sharp_edges), std::to_string(f.non_manifold_edges),
         std::to_string(f.duplicate_vertices), std::to_string(f.isolated_vertices),
         std::to_string(f.zero_area_faces), std::to_string(f.skipped_faces),
         std::to_string(f.boundary_vertices) + " / " + std::to_string(f.sharp_vertices) + " / " +
             std::to_string(f.smooth_vertices),
         std::to_string(f.boundary_loops) + " (" + std::to_string(f.small_hole_vertices) + ")"});
  }
  Print(table, flags.markdown);
}

void PrintDiag(const std::vector<Job>& jobs, CloudKind kind, const Flags& flags) {
  const bool vertices = kind == CloudKind::kVertices;
  std::vector<std::string> header = {"mesh",
                                     "n",
                                     "no umbrella",
                                     "multi-umbrella",
                                     "untrusted",
                                     "boundary",
                                     "smooth: 1 complete %",
                                     "crease: ≥ 2 umbrellas %",
                                     "bnd missed on small holes",
                                     "steady silhouettes",
                                     "F1 without them: SGS vs naive",
                                     "umbrellas s"};
  if (vertices) {
    // The rings against the mesh's 1-rings (CompareRings, mesh_quality.h).
    for (const char* h : {"mesh-ring vertices held % SGS / naive", "rings = mesh's % SGS / naive",
                          "SGS lost: not in Q_k / ω filter / later"})
      header.push_back(h);
  }
  Table table(std::string("SGS umbrellas per point, cloud ") + CloudName(kind), header);
  for (const Job& job : jobs) {
    if (!job.error.empty()) continue;
    for (const CloudQuality& q : job.result.clouds) {
      if (q.kind != kind) continue;
      auto pct = [](std::size_t a, std::size_t b) {
        return b > 0 ? Fixed(100.0 * a / b, 2) : std::string("-");
      };
      std::vector<std::string> row = {
          job.result.name,
          std::to_string(q.points),
          std::to_string(q.stats.without_umbrella),
          std::to_string(q.stats.multi_umbrella),
          std::to_string(q.points - q.stats.trusted),
          std::to_string(q.stats.boundary),
          pct(q.smooth_one_complete, q.smooth),
          pct(q.crease_multi, q.true_crease),
          vertices
              ? std::to_string(q.missed_small_holes) + " of " + std::to_string(q.boundary.missed)
              : std::string("-"),
          std::to_string(q.steady),
          Pair(ExactPrf(q.sgs_unsteady).f1, TolerantPrf(q.sgs_unsteady).f1) + " vs " +
              Pair(ExactPrf(q.naive_unsteady).f1, TolerantPrf(q.naive_unsteady).f1),
          Fixed(q.umbrella_seconds, 3)};
      if (vertices) {
        const RingAgreement &s = q.rings_sgs, &v = q.rings_naive;
        row.push_back(pct(s.held, s.mesh) + " / " + pct(v.held, v.mesh));
        row.push_back(pct(s.equal, q.points) + " / " + pct(v.equal, q.points));
        row.push_back(std::to_string(s.not_in_knn) + " / " + std::to_string(s.filtered) + " / " +
                      std::to_string(s.mesh - s.held - s.not_in_knn - s.filtered));
      }
      table.AddRow(row);
    }
  }
  Print(table, flags.markdown);
}

}  // namespace

int main(int argc, char** argv) {
  const Flags flags = ParseFlags(argc, argv);
  const auto start = std::chrono::steady_clock::now();
  std::vector<Job> jobs;
  for (const std::string& name : flags.meshes) {
    Job job;
    job.path = MeshPath(flags.dir, name);
    if (!std::filesystem::is_regular_file(job.path)) {
      std::fprintf(stderr,
                   "ptsil-bench-meshes: %s not found; run deploy/fetch-meshes.sh [DIR] to fetch "
                   "the meshes, then pass --dir DIR or set PTSIL_MESH_DIR\n",
                   job.path.c_str());
      return 2;
    }
    jobs.push_back(std::move(job));
  }
  // Largest files first, so that the last mesh to finish is a small one.
  std::vector<std::size_t> order(jobs.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    return std::filesystem::file_size(jobs[a].path) > std::filesystem::file_size(jobs[b].path);
  });
  const int threads = ptsil::ResolveThreads(flags.threads);
  const int workers = std::max(1, std::min<int>(threads, static_cast<int>(jobs.size())));
  HarnessOptions options = flags.options;
  options.threads = std::max(1, threads / workers);
  std::atomic<std::size_t> next{0};
  auto work = [&] {
    for (std::size_t i; (i = next++) < order.size();) {
      Job& job = jobs[order[i]];
      try {
        job.result = MeasureMesh(job.path, flags.clouds, options);
      } catch (const std::exception& e) {
        job.error = e.what();
      }
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(work);
  work();
  for (std::thread& t : pool) t.join();

  PrintFacts(jobs, flags);
  for (CloudKind kind : flags.clouds) {
    PrintQuality(jobs, kind, flags);
    if (flags.diag) PrintDiag(jobs, kind, flags);
  }
  int failed = 0;
  for (const Job& job : jobs) {
    if (job.error.empty()) continue;
    const bool named = job.error.compare(0, job.path.size(), job.path) == 0;
    std::fprintf(stderr, "ptsil-bench-meshes: %s%s%s\n", named ? "" : job.path.c_str(),
                 named ? "" : ": ", job.error.c_str());
    ++failed;
  }
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("\n%zu meshes in %.1f s wall on %d worker(s) x %d thread(s)\n", jobs.size(), seconds,
              workers, options.threads);
  return failed == 0 ? 0 : 1;
}
