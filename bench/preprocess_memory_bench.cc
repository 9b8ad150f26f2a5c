// Preprocessing's transient memory: the peak resident memory (VmHWM) above the points while a
// dataset is preprocessed as the server does it (kNN graph, umbrella passes, then the engine with
// its Hough octree, the kNN graph freed in between), per point, for uniform-random tori and
// Fibonacci spheres. The server reserves this against --memory-budget while it preprocesses
// (server/memory_budget.h, kPreprocessBytesPerPoint).
//
//   ptsil-bench-preprocess-memory [--sizes 100000,1000000] [--shapes torus,sphere] [--threads 2]
//
// Each row: the points' bytes, the peak above the resident set before kNN started (the points
// and the program) at each stage, in bytes per point, and what the READY engine keeps. The peak
// is reset between stages through /proc/self/clear_refs (Linux).

#include <malloc.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "ptsil/knn.h"
#include "ptsil/silhouette.h"
#include "ptsil/synthetic.h"
#include "ptsil/umbrella.h"

namespace {

using ptsil::Points;

[[noreturn]] void Usage(const std::string& message) {
  std::fprintf(stderr,
               "ptsil-bench-preprocess-memory: %s\nusage: ptsil-bench-preprocess-memory "
               "[--sizes N,N...] [--shapes torus,sphere] [--threads T]\n",
               message.c_str());
  std::exit(2);
}

std::vector<std::string> SplitCommas(const std::string& text) {
  std::vector<std::string> parts;
  std::stringstream in(text);
  for (std::string part; std::getline(in, part, ',');) parts.push_back(part);
  return parts;
}

long Positive(const std::string& flag, const std::string& text) {
  char* end = nullptr;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || *end != '\0' || v < 1) Usage(flag + ": expected a positive integer");
  return v;
}

// A field of /proc/self/status in bytes (VmRSS, VmHWM).
long StatusBytes(const char* field) {
  std::ifstream in("/proc/self/status");
  const std::string key = std::string(field) + ":";
  for (std::string line; std::getline(in, line);) {
    if (line.compare(0, key.size(), key) == 0) return std::atol(line.c_str() + key.size()) * 1024;
  }
  return -1;
}

// Frees what malloc keeps, then makes VmHWM start again from VmRSS.
void ResetPeak() {
  malloc_trim(0);
  std::ofstream("/proc/self/clear_refs") << "5";
}

Points Sphere(std::size_t n) {
  Points points(n);
  const double golden = ptsil::kPi * (3 - std::sqrt(5.0));
  for (std::size_t i = 0; i < n; ++i) {
    const double z = 1 - 2 * (i + 0.5) / n, r = std::sqrt(1 - z * z);
    points[i] = Eigen::Vector3d(r * std::cos(golden * i), r * std::sin(golden * i), z);
  }
  return points;
}

Points Torus(std::size_t n) {
  ptsil::SyntheticOptions o;
  o.n = n;
  o.sampling = ptsil::Sampling::kUniform;
  o.seed = 7;
  return ptsil::MakeTorus(o).points;
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<long> sizes = {100000, 1000000};
  std::vector<std::string> shapes = {"torus", "sphere"};
  int threads = 2;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (i + 1 >= argc) Usage(arg + " needs a value");
    const std::string value = argv[++i];
    if (arg == "--sizes") {
      sizes.clear();
      for (const auto& s : SplitCommas(value)) sizes.push_back(Positive(arg, s));
    } else if (arg == "--shapes") {
      shapes = SplitCommas(value);
      for (const auto& s : shapes) {
        if (s != "torus" && s != "sphere") Usage("--shapes: unknown shape '" + s + "'");
      }
    } else if (arg == "--threads") {
      threads = static_cast<int>(Positive(arg, value));
    } else {
      Usage("unknown flag '" + arg + "'");
    }
  }
  std::printf(
      "| shape | points | points B/pt | kNN peak B/pt | umbrellas peak B/pt | engine peak "
      "B/pt | max B/pt | READY engine B/pt |\n|---|---|---|---|---|---|---|---|\n");
  for (const std::string& shape : shapes) {
    for (const long n : sizes) {
      Points points = shape == "torus" ? Torus(n) : Sphere(n);
      const double per = 1.0 / static_cast<double>(n);
      ResetPeak();
      const long base = StatusBytes("VmRSS");
      ptsil::KnnOptions knn_options;
      knn_options.threads = threads;
      ptsil::KnnGraph knn = ptsil::ComputeKnn(points, knn_options);
      const long knn_peak = StatusBytes("VmHWM") - base;
      ptsil::UmbrellaOptions options;
      options.threads = threads;
      ptsil::Umbrellas umbrellas = ptsil::BuildUmbrellas(points, knn, options);
      const long umbrella_peak = StatusBytes("VmHWM") - base;
      knn = ptsil::KnnGraph();  // as the server does before it builds the engine
      ResetPeak();
      const long engine_base = StatusBytes("VmRSS");
      ptsil::SilhouetteOptions engine_options;
      engine_options.threads = threads;
      const ptsil::SilhouetteEngine engine(std::move(points), std::move(umbrellas), engine_options);
      const long engine_peak = StatusBytes("VmHWM") - engine_base + (engine_base - base);
      const double kept =
          static_cast<double>(engine.points().size() * sizeof(Eigen::Vector3d) +
                              engine.umbrellas().MemoryBytes() + engine.IndexBytes());
      const long peak = std::max({knn_peak, umbrella_peak, engine_peak});
      std::printf("| %s | %ld | %zu | %.0f | %.0f | %.0f | %.0f | %.0f |\n", shape.c_str(), n,
                  sizeof(Eigen::Vector3d), knn_peak * per, umbrella_peak * per, engine_peak * per,
                  peak * per, kept * per);
      std::fflush(stdout);
    }
  }
  return 0;
}
