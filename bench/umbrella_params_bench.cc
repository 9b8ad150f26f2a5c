// Umbrella quality as the parameters vary: prints, per (ω_t, γ) setting and synthetic shape, the
// figures the quality suite checks at the defaults. This is how the defaults were chosen; with
// --sampling and --noise it is also the quality table for each kind of cloud.
//
//   ptsil-bench-umbrella-params [--omega-t-deg 0,2.5,5,10,15,20] [--gamma 2] [--n 4000]
//                               [--sampling blue|uniform|gradient|aniso] [--noise 0]
//                               [--shapes sphere,torus,...]

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <string>
#include <vector>

#include "ptsil/baselines.h"
#include "ptsil/error.h"
#include "ptsil/knn.h"
#include "ptsil/synthetic.h"
#include "ptsil/umbrella.h"

namespace {

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream in(s);
  std::string item;
  while (std::getline(in, item, ',')) out.push_back(item);
  return out;
}

std::vector<double> ParseList(const std::string& s) {
  std::vector<double> out;
  for (const std::string& item : Split(s)) out.push_back(std::atof(item.c_str()));
  return out;
}

double Percentile(std::vector<double> v, double q) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, static_cast<std::size_t>(q * v.size()))];
}

double AngleDeg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::min(1.0, std::abs(a.dot(b)))) * 180 / ptsil::kPi;
}

void PrintUsage(std::FILE* out) {
  std::fprintf(
      out,
      "usage: ptsil-bench-umbrella-params [flags]\n"
      "  --omega-t-deg LIST  ω_t values in degrees, comma-separated (default 0,2.5,5,10,15,20)\n"
      "  --gamma LIST        γ values, comma-separated (default 2)\n"
      "  --n N               samples per shape (default 4000)\n"
      "  --sampling NAME     uniform | blue | gradient | aniso (default blue): uniform random,\n"
      "                      blue noise, blue noise with a 4:1 density gradient along the\n"
      "                      longest side, mesh-vertex-like rows 4x denser along than across\n"
      "  --noise X           Gaussian noise along the normals, standard deviation X x the\n"
      "                      mean nearest-neighbour distance, X in [0, 1] (default 0)\n"
      "  --shapes LIST       shapes, comma-separated (default sphere,torus,disk,saddle,\n"
      "                      hemisphere,cube,csg,two_sheets,fingers)\n"
      "  --help              this text\n"
      "Prints a markdown table: one row per shape and (ω_t, γ).\n");
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<double> omega_t = {0, 2.5, 5, 10, 15, 20}, gammas = {2};
  std::size_t n = 4000;
  ptsil::Sampling sampling = ptsil::Sampling::kBlueNoise;
  double noise = 0;
  std::vector<std::string> shapes = {"sphere", "torus", "disk",       "saddle", "hemisphere",
                                     "cube",   "csg",   "two_sheets", "fingers"};
  for (int i = 1; i < argc; i += 2) {
    const std::string flag = argv[i];
    if (flag == "--help") {
      PrintUsage(stdout);
      return 0;
    }
    if (i + 1 >= argc) {
      std::fprintf(stderr, "flag %s needs a value\n", flag.c_str());
      PrintUsage(stderr);
      return 2;
    }
    const std::string value = argv[i + 1];
    try {
      if (flag == "--omega-t-deg") {
        omega_t = ParseList(value);
      } else if (flag == "--gamma") {
        gammas = ParseList(value);
      } else if (flag == "--n") {
        n = std::strtoul(value.c_str(), nullptr, 10);
      } else if (flag == "--sampling") {
        sampling = ptsil::ParseSampling(value);
      } else if (flag == "--noise") {
        char* end = nullptr;
        noise = std::strtod(value.c_str(), &end);
        if (end == value.c_str() || *end != '\0') {
          std::fprintf(stderr, "--noise: '%s' is not a number\n", value.c_str());
          return 2;
        }
      } else if (flag == "--shapes") {
        shapes = Split(value);
      } else {
        std::fprintf(stderr, "unknown flag %s\n", flag.c_str());
        PrintUsage(stderr);
        return 2;
      }
    } catch (const ptsil::Error& e) {
      std::fprintf(stderr, "%s: %s\n", flag.c_str(), e.what());
      return 2;
    }
  }
  if (!(noise >= 0 && noise <= 1)) {
    std::fprintf(stderr, "--noise: %g is outside [0, 1]\n", noise);
    return 2;
  }
  for (const std::string& shape : shapes) {
    const std::vector<std::string>& known = ptsil::ShapeNames();
    if (std::find(known.begin(), known.end(), shape) == known.end()) {
      std::fprintf(stderr, "--shapes: unknown shape '%s'\n", shape.c_str());
      return 2;
    }
  }
  std::printf("Sampling %s, noise %g, n = %zu:\n\n", ptsil::SamplingShortName(sampling), noise, n);
  std::printf(
      "| ω_t° | γ | shape | 1 complete %% | bnd missed %% | bnd extra %% | edge 2 umb %% | "
      "corner 3 umb %% | spanning faces | mixing faces | normal err median ours / PCA (°) |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (const std::string& shape : shapes) {
    ptsil::SyntheticOptions so;
    so.n = n;
    so.sampling = sampling;
    so.noise = noise;
    ptsil::SyntheticCloud c;
    try {
      c = ptsil::MakeShape(shape, so);
    } catch (const ptsil::Error& e) {
      std::fprintf(stderr, "%s\n", e.what());
      return 2;
    }
    const ptsil::KnnGraph knn = ptsil::ComputeKnn(c.points);
    const ptsil::PcaResult pca = ptsil::ComputePca(c.points, knn);
    for (double gamma : gammas) {
      for (double ot : omega_t) {
        ptsil::UmbrellaOptions uo;
        uo.omega_t = ot * ptsil::kPi / 180;
        uo.gamma = gamma;
        const ptsil::Umbrellas u = ptsil::BuildUmbrellas(c.points, knn, uo);
        std::size_t complete = 0, truth = 0, missed = 0, extra = 0, edge = 0, edge2 = 0, corner = 0,
                    corner3 = 0, spanning = 0, mixing = 0;
        std::vector<double> ours, base;
        for (ptsil::PointId p = 0; p < c.points.size(); ++p) {
          const int count = u.umbrella_count[p];
          complete += count == 1 && u.IsComplete(u.first_umbrella[p]);
          const bool detected = (u.flags[p] & ptsil::kBoundary) != 0;
          truth += c.boundary[p];
          missed += c.boundary[p] && !detected;
          extra += !c.boundary[p] && detected;
          const int patches = __builtin_popcount(c.patches[p]);
          edge += patches == 2;
          edge2 += patches == 2 && count == 2;
          corner += patches >= 3;
          corner3 += patches >= 3 && count == 3;
          if (patches == 1) {
            if (count > 0) ours.push_back(AngleDeg(u.normals[p].cast<double>(), c.normals[p]));
            base.push_back(AngleDeg(pca.normals[p].cast<double>(), c.normals[p]));
          }
          for (int a = 0; a < count; ++a) {
            ptsil::ForEachFace(u, u.first_umbrella[p] + a,
                               [&](ptsil::PointId x, ptsil::PointId y, ptsil::PointId z) {
                                 spanning += (c.patches[x] & c.patches[y] & c.patches[z]) == 0;
                                 mixing += c.component[x] != c.component[y] ||
                                           c.component[x] != c.component[z];
                               });
          }
        }
        auto pct = [](std::size_t a, std::size_t b) { return b ? 100.0 * a / b : 0.0; };
        std::printf(
            "| %g | %g | %s | %.2f | %.1f | %.1f | %.1f | %.1f | %zu | %zu | %.2f / %.2f |\n", ot,
            gamma, shape.c_str(), pct(complete, c.points.size()), pct(missed, truth),
            pct(extra, truth), pct(edge2, edge), pct(corner3, corner), spanning, mixing,
            Percentile(ours, 0.5), Percentile(base, 0.5));
      }
    }
  }
  return 0;
}
