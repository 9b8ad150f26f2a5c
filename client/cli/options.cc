// Argument parsing shared by every ptsil-client subcommand.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <iostream>

#include "commands.h"

namespace ptsil::cli {

bool HasOption(const std::vector<std::string>& args, const std::string& option) {
  return std::find(args.begin(), args.end(), option) != args.end();
}

void Usage(const std::string& message) {
  std::cerr << "ptsil-client: " << message << "\n(see ptsil-client --help)\n";
  std::exit(2);
}

Options::Options(const std::vector<std::string>& args,
                 const std::vector<std::string>& value_options,
                 const std::vector<std::string>& flags) {
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a.rfind("--", 0) != 0) {
      positional_.push_back(a);
    } else if (HasOption(flags, a)) {
      flags_[a] = true;
    } else if (HasOption(value_options, a)) {
      if (i + 1 >= args.size()) Usage("option " + a + " needs a value");
      values_[a] = args[++i];
    } else {
      Usage("unknown option '" + a + "'");
    }
  }
}

std::optional<std::string> Options::value(const std::string& name) const {
  const auto it = values_.find(name);
  if (it == values_.end()) return std::nullopt;
  return it->second;
}

std::optional<double> Options::number(const std::string& name) const {
  const auto v = value(name);
  if (!v) return std::nullopt;
  double d = 0;
  const auto [end, ec] = std::from_chars(v->data(), v->data() + v->size(), d);
  if (ec != std::errc() || end != v->data() + v->size() || !std::isfinite(d)) {
    Usage(name + " must be a number, got '" + *v + "'");
  }
  return d;
}

SilhouetteMethod Options::method() const {
  const std::string method = value("--method").value_or("sgs");
  if (method == "sgs") return SilhouetteMethod::kSgs;
  if (method == "threshold") return SilhouetteMethod::kThreshold;
  Usage("--method must be sgs or threshold, got '" + method + "'");
}

BoundaryMode Options::boundary() const {
  const std::string boundary = value("--boundary").value_or("none");
  if (boundary == "none") return BoundaryMode::kNone;
  if (boundary == "front") return BoundaryMode::kFrontFacing;
  if (boundary == "always") return BoundaryMode::kAlwaysOn;
  Usage("--boundary must be none, front or always, got '" + boundary + "'");
}

std::optional<double> Options::threshold() const {
  const auto t = value("--threshold");
  if (!t) return std::nullopt;
  double v = 0;
  const auto [end, ec] = std::from_chars(t->data(), t->data() + t->size(), v);
  if (ec != std::errc() || end != t->data() + t->size() || !(v > 0 && v < 1)) {
    Usage("--threshold must be a number in (0, 1), got '" + *t + "'");
  }
  return v;
}

}  // namespace ptsil::cli
