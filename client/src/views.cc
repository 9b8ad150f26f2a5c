// The views file (CONTRACT.md "Views file") and its lines; no drawing, so the fuzz target links
// this alone.

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "ptsil/error.h"
#include "ptsil/render.h"

namespace ptsil {

Camera ParseCamera(const std::string& text, const std::string& what) {
  std::istringstream tokens(text);
  std::vector<double> v;
  std::string token;
  while (tokens >> token) {
    double d = 0;
    const auto [end, ec] = std::from_chars(token.data(), token.data() + token.size(), d);
    if (ec != std::errc() || end != token.data() + token.size() || !std::isfinite(d)) {
      throw Error(ErrorCode::kInvalidArgument, what + ": '" + token + "' is not a finite number");
    }
    v.push_back(d);
  }
  const std::size_t c = v.size();
  if (c != 3 && c != 6 && c != 9 && c != 10) {
    throw Error(ErrorCode::kInvalidArgument,
                what + ": expected 3, 6, 9 or 10 numbers (ex ey ez [tx ty tz [ux uy uz " +
                    "[fov_deg]]]), got " + std::to_string(c));
  }
  Camera camera;
  camera.eye = Eigen::Vector3d(v[0], v[1], v[2]);
  if (c >= 6) camera.target = Eigen::Vector3d(v[3], v[4], v[5]);
  if (c >= 9) {
    camera.up = Eigen::Vector3d(v[6], v[7], v[8]);
    if (!(camera.up.norm() > 0)) {
      throw Error(ErrorCode::kInvalidArgument, what + ": the up vector is zero");
    }
  }
  if (c == 10) {
    if (!(v[9] > 0 && v[9] < 180)) {
      throw Error(ErrorCode::kInvalidArgument, what + ": fov_deg " + token + " is not in (0, 180)");
    }
    camera.fov_deg = v[9];
  }
  if (camera.target && (*camera.target - camera.eye).norm() == 0) {
    throw Error(ErrorCode::kInvalidArgument, what + ": the eye is at the target");
  }
  return camera;
}

std::vector<Camera> ReadViewsFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(ErrorCode::kInvalidArgument, "cannot open views file " + path);
  std::vector<Camera> cameras;
  std::string line;
  for (int number = 1; std::getline(in, line); ++number) {
    const std::size_t hash = line.find('#');
    if (hash != std::string::npos) line.resize(hash);
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    cameras.push_back(ParseCamera(line, path + ":" + std::to_string(number)));
  }
  if (cameras.empty()) {
    throw Error(ErrorCode::kInvalidArgument,
                path + ": no views (every line is blank or a comment)");
  }
  return cameras;
}

}  // namespace ptsil
