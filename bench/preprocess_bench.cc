// Preprocessing benchmark: kNN graph, umbrellas (paper §4) and the PCA baseline on uniform
// random samples of a torus and of a cube surface, for several sizes and thread counts.
//
//   ptsil-bench-preprocess [--sizes 100000,1000000] [--threads 1,2] [--shapes torus,cube,sphere]
//                          [--k 16] [--repeats 1] [--knn-only] [--no-pca] [--markdown]
//                          [--baseline] [--leaf-sizes 8,16,32] [--engine] [--jet-smoothing N]
//
// Shapes: torus and cube surface uniform random (ids in random order), sphere a Fibonacci
// spiral (blue-noise-like, ids along the spiral).
//
// --engine adds the silhouette engine's build (Hough index, feature weights, boundary arcs) and
// ready/knn = (kNN + umbrellas + engine) / kNN, the preprocessing a dataset takes from its last
// point to READY, over kNN alone measured in the same run; ready/knn_cpu is the same in process
// CPU seconds, steadier when other work shares the machine.
//
// --jet-smoothing N adds JetSmooth's N rounds (jet_smoothing.h, the ingest parameter for noisy
// scans) and jet/pre = JetSmooth / (kNN + umbrellas), what the option adds to a dataset's
// preprocessing relative to the default, measured in the same run.
//
// Every time is the best of --repeats runs, in seconds of wall time. --baseline adds a table
// comparing ComputeKnn with plain nanoflann queried in input order (the k+1 nearest, the point
// itself dropped), measured in the same run; --leaf-sizes adds a table of kNN time per k-d tree
// leaf size.

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <ctime>
#include <functional>
#include <memory>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nanoflann.hpp>

#include "ptsil/baselines.h"
#include "ptsil/cloud.h"
#include "ptsil/error.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/knn.h"
#include "ptsil/parallel.h"
#include "ptsil/silhouette.h"
#include "ptsil/umbrella.h"

namespace {

using ptsil::Points;

struct Flags {
  std::vector<long> sizes = {100000, 1000000};
  std::vector<long> threads = {1, 2};
  std::vector<std::string> shapes = {"torus", "cube"};
  bool engine = false;
  std::vector<long> leaf_sizes;
  int k = 16;
  int repeats = 1;
  bool knn_only = false;
  bool pca = true;
  bool markdown = false;
  bool baseline = false;
  int jet_smoothing = 0;
};

[[noreturn]] void Usage(const std::string& message) {
  std::fprintf(stderr,
               "ptsil-bench-preprocess: %s\n"
               "usage: ptsil-bench-preprocess [--sizes N,N...] [--threads T,T...] "
               "[--shapes torus,cube] [--k K] [--repeats R] [--knn-only] [--no-pca] "
               "[--markdown] [--baseline] [--leaf-sizes L,L...] [--engine] [--jet-smoothing N]\n",
               message.c_str());
  std::exit(2);
}

long ParsePositive(const std::string& flag, const std::string& text) {
  std::size_t used = 0;
  long value = 0;
  try {
    value = std::stol(text, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != text.size() || value < 1)
    Usage(flag + ": expected a positive integer, got '" + text + "'");
  return value;
}

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  for (std::string part; std::getline(in, part, ',');) parts.push_back(part);
  return parts;
}

Flags ParseFlags(int argc, char** argv) {
  Flags flags;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Usage(arg + " needs a value");
      return argv[++i];
    };
    auto numbers = [&]() {
      std::vector<long> out;
      for (const auto& part : SplitCommas(value())) out.push_back(ParsePositive(arg, part));
      if (out.empty()) Usage(arg + ": empty list");
      return out;
    };
    if (arg == "--sizes") {
      flags.sizes = numbers();
    } else if (arg == "--threads") {
      flags.threads = numbers();
    } else if (arg == "--leaf-sizes") {
      flags.leaf_sizes = numbers();
    } else if (arg == "--shapes") {
      flags.shapes = SplitCommas(value());
      for (const auto& s : flags.shapes) {
        if (s != "torus" && s != "cube" && s != "sphere") {
          Usage("--shapes: unknown shape '" + s + "'");
        }
      }
    } else if (arg == "--k") {
      flags.k = static_cast<int>(ParsePositive(arg, value()));
    } else if (arg == "--repeats") {
      flags.repeats = static_cast<int>(ParsePositive(arg, value()));
    } else if (arg == "--knn-only") {
      flags.knn_only = true;
    } else if (arg == "--engine") {
      flags.engine = true;
    } else if (arg == "--no-pca") {
      flags.pca = false;
    } else if (arg == "--markdown") {
      flags.markdown = true;
    } else if (arg == "--baseline") {
      flags.baseline = true;
    } else if (arg == "--jet-smoothing") {
      flags.jet_smoothing = static_cast<int>(ParsePositive(arg, value()));
      if (flags.jet_smoothing > ptsil::kMaxJetSmoothing)
        Usage("--jet-smoothing: at most " + std::to_string(ptsil::kMaxJetSmoothing) + " rounds");
    } else {
      Usage("unknown flag '" + arg + "'");
    }
  }
  return flags;
}

// Uniform by area on the torus R = 1, r = 0.35 about z: the tube angle is accepted with
// probability proportional to the local circumference R + r cos v.
Points Torus(std::size_t n, std::uint64_t seed) {
  constexpr double kR = 1.0, kr = 0.35;
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> angle(0.0, 2 * ptsil::kPi), unit(0.0, 1.0);
  Points points;
  points.reserve(n);
  while (points.size() < n) {
    const double u = angle(rng), v = angle(rng);
    if (unit(rng) * (kR + kr) > kR + kr * std::cos(v)) continue;
    const double ring = kR + kr * std::cos(v);
    points.emplace_back(ring * std::cos(u), ring * std::sin(u), kr * std::sin(v));
  }
  return points;
}

// The Fibonacci spiral on the unit sphere: nearly even spacing, ids in spiral order.
Points Sphere(std::size_t n) {
  Points points(n);
  const double golden = ptsil::kPi * (3 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1 - (2 * i + 1.0) / n, r = std::sqrt(std::max(0.0, 1 - z * z));
    points[i] = {r * std::cos(golden * i), r * std::sin(golden * i), z};
  }
  return points;
}

// Uniform by area on the surface of [-1, 1]^3.
Points Cube(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> coord(-1.0, 1.0);
  std::uniform_int_distribution<int> face(0, 5);
  Points points(n);
  for (auto& p : points) {
    const int f = face(rng);
    const int axis = f / 2;
    p[axis] = f % 2 == 0 ? -1.0 : 1.0;
    p[(axis + 1) % 3] = coord(rng);
    p[(axis + 2) % 3] = coord(rng);
  }
  return points;
}

double CpuSeconds() {
  timespec t;
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
  return t.tv_sec + 1e-9 * t.tv_nsec;
}

// Wall and process CPU seconds of the fastest of `repeats` runs. The CPU time shows how much of
// the machine the run actually got: on a shared machine, cpu_s / (wall_s * threads) well below 1
// means the wall times are inflated by other load.
struct Timing {
  double wall_s = 1e300;
  double cpu_s = 0;
};

Timing Best(int repeats, const std::function<void()>& f) {
  Timing best;
  for (int r = 0; r < repeats; ++r) {
    const double cpu = CpuSeconds();
    const auto start = std::chrono::steady_clock::now();
    f();
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    if (wall < best.wall_s) best = {wall, CpuSeconds() - cpu};
  }
  return best;
}

std::string LoadAverage() {
  std::FILE* f = std::fopen("/proc/loadavg", "r");
  if (!f) return "?";
  char buffer[64] = {0};
  const bool ok = std::fgets(buffer, sizeof buffer, f) != nullptr;
  std::fclose(f);
  if (!ok) return "?";
  std::string text = buffer;
  return text.substr(0, text.find(' '));
}

// The reference point for ComputeKnn: nanoflann's own result set on a tree over the points in
// input order, queried in input order, parallel over blocks of ids.
struct InputOrderCloud {
  const Points* points;
  std::size_t kdtree_get_point_count() const { return points->size(); }
  double kdtree_get_pt(std::uint32_t i, std::size_t axis) const { return (*points)[i][axis]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

Timing PlainNanoflann(const Points& points, int k, int threads, int repeats) {
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<
      nanoflann::L2_Simple_Adaptor<double, InputOrderCloud, double, std::uint32_t>, InputOrderCloud,
      3, std::uint32_t>;
  const std::size_t n = points.size();
  return Best(repeats, [&] {
    std::vector<std::uint32_t> neighbors(n * k);  // the same output as a KnnGraph
    std::vector<float> distances(n * k);
    const InputOrderCloud cloud{&points};
    Tree tree(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    ptsil::ParallelFor(n, threads, 2048, [&](std::size_t begin, std::size_t end) {
      std::vector<std::uint32_t> ids(k + 1);
      std::vector<double> d2(k + 1);
      for (std::size_t i = begin; i < end; ++i) {
        nanoflann::KNNResultSet<double, std::uint32_t> result(k + 1);
        result.init(ids.data(), d2.data());
        tree.findNeighbors(result, points[i].data(), nanoflann::SearchParams());
        for (int t = 0, out = 0; t <= k && out < k; ++t) {
          if (ids[t] == i) continue;
          neighbors[i * k + out] = ids[t];
          distances[i * k + out++] = static_cast<float>(std::sqrt(d2[t]));
        }
      }
    });
  });
}

// A table printed either aligned for a terminal or as a markdown table.
class Table {
 public:
  Table(std::vector<std::string> header, bool markdown)
      : header_(std::move(header)), markdown_(markdown) {}
  void Add(std::vector<std::string> row) { rows_.push_back(std::move(row)); }
  std::vector<std::string>& LastRow() { return rows_.back(); }
  void Print() const {
    std::vector<std::size_t> width(header_.size());
    for (std::size_t c = 0; c < header_.size(); ++c) {
      width[c] = header_[c].size();
      for (const auto& r : rows_) width[c] = std::max(width[c], r[c].size());
    }
    auto line = [&](const std::vector<std::string>& cells) {
      std::string out = markdown_ ? "|" : "";
      for (std::size_t c = 0; c < cells.size(); ++c) {
        const std::string pad(width[c] - cells[c].size(), ' ');
        out += markdown_ ? " " + cells[c] + pad + " |" : (c ? "  " : "") + pad + cells[c];
      }
      std::printf("%s\n", out.c_str());
    };
    line(header_);
    if (markdown_) {
      std::vector<std::string> rule;
      for (std::size_t c = 0; c < width.size(); ++c) rule.push_back(std::string(width[c], '-'));
      line(rule);
    }
    for (const auto& r : rows_) line(r);
    std::fflush(stdout);
  }

 private:
  std::vector<std::string> header_;
  std::vector<std::vector<std::string>> rows_;
  bool markdown_;
};

std::string Fixed(double v, int decimals) {
  char buffer[64];
  std::snprintf(buffer, sizeof buffer, "%.*f", decimals, v);
  return buffer;
}

std::string Count(double v) {
  char buffer[64];
  if (v >= 1e6) {
    std::snprintf(buffer, sizeof buffer, "%.2fM", v / 1e6);
  } else {
    std::snprintf(buffer, sizeof buffer, "%.0fk", v / 1e3);
  }
  return buffer;
}

}  // namespace

int main(int argc, char** argv) {
  const Flags flags = ParseFlags(argc, argv);
  const bool umbrellas = !flags.knn_only;
  std::printf("# ptsil preprocessing: k = %d, best of %d, %d hardware threads, load average %s\n",
              flags.k, flags.repeats, ptsil::ResolveThreads(0), LoadAverage().c_str());
  // cpu_use: CPU seconds / (wall seconds x threads) of kNN + umbrellas; near 1 when the run had
  // its cores to itself.
  std::vector<std::string> columns = {"shape",         "n",       "threads",     "knn_s",
                                      "umbrellas_s",   "pca_s",   "total_s",     "points_per_s",
                                      "umbrellas/knn", "cpu_use", "boundary_pct"};
  if (flags.engine) {
    for (const char* c : {"engine_s", "ready/knn", "ready/knn_cpu"}) columns.push_back(c);
  }
  if (flags.jet_smoothing > 0) {
    for (const char* c : {"jet_s", "jet/pre"}) columns.push_back(c);
  }
  Table main_table(columns, flags.markdown);
  Table baseline_table({"shape", "n", "threads", "nanoflann_input_order_s", "knn_s", "speedup"},
                       flags.markdown);
  Table leaf_table({"shape", "n", "threads", "leaf_size", "knn_s"}, flags.markdown);
  try {
    for (const auto& shape : flags.shapes) {
      for (long n : flags.sizes) {
        const Points points =
            shape == "torus" ? Torus(n, 1) : (shape == "sphere" ? Sphere(n) : Cube(n, 1));
        for (long threads : flags.threads) {
          ptsil::KnnOptions knn_options;
          knn_options.k = flags.k;
          knn_options.threads = static_cast<int>(threads);
          ptsil::KnnGraph knn;
          const Timing knn_t =
              Best(flags.repeats, [&] { knn = ptsil::ComputeKnn(points, knn_options); });
          Timing umbrellas_t{0, 0}, engine_t;
          double boundary_pct = 0;  // points flagged kBoundary; both shapes are closed surfaces
          if (umbrellas) {
            ptsil::UmbrellaOptions options;
            options.k = flags.k;
            options.threads = static_cast<int>(threads);
            ptsil::Umbrellas built;
            umbrellas_t =
                Best(flags.repeats, [&] { built = ptsil::BuildUmbrellas(points, knn, options); });
            boundary_pct = 100.0 * ptsil::ComputeStats(built).boundary / std::max(1L, n);
            if (flags.engine) {
              ptsil::SilhouetteOptions engine_options;
              engine_options.threads = static_cast<int>(threads);
              // The server moves its points and umbrellas into the engine: copies are made
              // outside the timing, and the engine is freed outside it too.
              for (int r = 0; r < flags.repeats; ++r) {
                Points p = points;
                ptsil::Umbrellas u = built;
                std::unique_ptr<ptsil::SilhouetteEngine> engine;
                const Timing t = Best(1, [&] {
                  engine = std::make_unique<ptsil::SilhouetteEngine>(std::move(p), std::move(u),
                                                                     engine_options);
                });
                if (t.wall_s < engine_t.wall_s) engine_t = t;
              }
            }
          }
          Timing pca_t{0, 0};
          if (flags.pca) {
            ptsil::PcaOptions options;
            options.threads = static_cast<int>(threads);
            pca_t = Best(flags.repeats, [&] { ptsil::ComputePca(points, knn, options); });
          }
          const double total_s = knn_t.wall_s + umbrellas_t.wall_s;
          const double cpu_use = (knn_t.cpu_s + umbrellas_t.cpu_s) / (total_s * threads);
          main_table.Add({shape, Count(n), std::to_string(threads), Fixed(knn_t.wall_s, 3),
                          umbrellas ? Fixed(umbrellas_t.wall_s, 3) : "-",
                          flags.pca ? Fixed(pca_t.wall_s, 3) : "-", Fixed(total_s, 3),
                          Count(n / total_s),
                          umbrellas ? Fixed(umbrellas_t.wall_s / knn_t.wall_s, 2) : "-",
                          Fixed(cpu_use, 2), umbrellas ? Fixed(boundary_pct, 2) : "-"});
          if (flags.engine && umbrellas) {
            auto& row = main_table.LastRow();
            row.push_back(Fixed(engine_t.wall_s, 3));
            row.push_back(Fixed((total_s + engine_t.wall_s) / knn_t.wall_s, 2));
            row.push_back(
                Fixed((knn_t.cpu_s + umbrellas_t.cpu_s + engine_t.cpu_s) / knn_t.cpu_s, 2));
          } else if (flags.engine) {
            for (int c = 0; c < 3; ++c) main_table.LastRow().push_back("-");
          }
          if (flags.jet_smoothing > 0) {
            ptsil::UmbrellaOptions options;
            options.k = flags.k;
            ptsil::JetSmoothingOptions jet;
            jet.iterations = flags.jet_smoothing;
            jet.threads = static_cast<int>(threads);
            const Timing t = Best(flags.repeats, [&] { ptsil::JetSmooth(points, options, jet); });
            main_table.LastRow().push_back(Fixed(t.wall_s, 3));
            main_table.LastRow().push_back(umbrellas ? Fixed(t.wall_s / total_s, 2) : "-");
          }
          if (flags.baseline) {
            const Timing plain =
                PlainNanoflann(points, flags.k, static_cast<int>(threads), flags.repeats);
            baseline_table.Add({shape, Count(n), std::to_string(threads), Fixed(plain.wall_s, 3),
                                Fixed(knn_t.wall_s, 3), Fixed(plain.wall_s / knn_t.wall_s, 2)});
          }
          for (long leaf : flags.leaf_sizes) {
            knn_options.leaf_size = static_cast<int>(leaf);
            const Timing t = Best(flags.repeats, [&] { ptsil::ComputeKnn(points, knn_options); });
            leaf_table.Add({shape, Count(n), std::to_string(threads), std::to_string(leaf),
                            Fixed(t.wall_s, 3)});
          }
        }
      }
    }
  } catch (const ptsil::Error& e) {
    std::fprintf(stderr, "ptsil-bench-preprocess: %s\n", e.what());
    return 1;
  }
  std::printf("\n");
  main_table.Print();
  if (flags.baseline) {
    std::printf("\n# kNN: plain nanoflann (input order, leaf 10) vs ComputeKnn\n");
    baseline_table.Print();
  }
  if (!flags.leaf_sizes.empty()) {
    std::printf("\n# kNN time by k-d tree leaf size\n");
    leaf_table.Print();
  }
  std::printf("\n# load average at the end: %s\n", LoadAverage().c_str());
  return 0;
}
