#include "dataset_info.h"

#include <cstdio>
#include <map>
#include <sstream>
#include <vector>

namespace ptsil::server {
namespace {

// The fields, in the file's order, each a list of numbers.
std::map<std::string, std::vector<double>> Fields(const DatasetStatus& s) {
  const UmbrellaOptions& o = s.options;
  const UmbrellaStats& t = s.stats;
  return {
      {"options", {double(o.k), o.omega, o.omega_t, o.phi, o.gamma}},
      {"jet_smoothing", {double(o.jet_smoothing)}},  // absent from files before it: 0
      {"points", {double(s.points)}},
      {"stats",
       {double(t.points), double(t.umbrellas), double(t.faces), double(t.without_umbrella),
        double(t.trusted), double(t.boundary), double(t.multi_umbrella)}},
      {"preprocess_seconds", {s.preprocess_seconds}},
      {"bounds",
       {s.bounds.min.x(), s.bounds.min.y(), s.bounds.min.z(), s.bounds.max.x(), s.bounds.max.y(),
        s.bounds.max.z()}},
  };
}

}  // namespace

std::string EncodeDatasetInfo(const DatasetStatus& status) {
  std::string text = "ptsil-dataset-info 1\n";
  for (const auto& [key, values] : Fields(status)) {
    text += key;
    for (double v : values) {
      char buf[40];
      std::snprintf(buf, sizeof buf, " %.17g", v);
      text += buf;
    }
    text += "\n";
  }
  return text;
}

std::optional<DatasetStatus> DecodeDatasetInfo(const std::string& text) {
  std::istringstream in(text);
  std::string line;
  if (!std::getline(in, line) || line != "ptsil-dataset-info 1") return std::nullopt;
  std::map<std::string, std::vector<double>> read;
  while (std::getline(in, line)) {
    std::istringstream fields(line);
    std::string key;
    fields >> key;
    double v;
    while (fields >> v) read[key].push_back(v);
    if (!fields.eof()) return std::nullopt;
  }
  if (!read.count("jet_smoothing")) read["jet_smoothing"] = {0};
  const auto expected = Fields(DatasetStatus{});
  for (const auto& [key, values] : expected) {
    if (read[key].size() != values.size()) return std::nullopt;
  }
  auto n = [](double v) { return static_cast<std::size_t>(v); };
  DatasetStatus s;
  const auto& o = read["options"];
  s.options.k = static_cast<int>(o[0]);
  s.options.omega = o[1];
  s.options.omega_t = o[2];
  s.options.phi = o[3];
  s.options.gamma = o[4];
  const double jet = read["jet_smoothing"][0];
  if (!(jet >= 0 && jet <= kMaxJetSmoothing)) return std::nullopt;
  s.options.jet_smoothing = static_cast<int>(jet);
  s.points = n(read["points"][0]);
  const auto& t = read["stats"];
  s.stats = {n(t[0]), n(t[1]), n(t[2]), n(t[3]), n(t[4]), n(t[5]), n(t[6])};
  s.preprocess_seconds = read["preprocess_seconds"][0];
  const auto& b = read["bounds"];
  s.bounds.min = Eigen::Vector3d(b[0], b[1], b[2]);
  s.bounds.max = Eigen::Vector3d(b[3], b[4], b[5]);
  s.state = DatasetState::kReady;
  s.progress = 1;
  return s;
}

}  // namespace ptsil::server
