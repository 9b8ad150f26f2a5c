#include "ingest_decoder.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "ptsil/error.h"

namespace ptsil::server {
namespace {

[[noreturn]] void Invalid(const std::string& message) {
  throw Error(ErrorCode::kInvalidArgument, message);
}

constexpr double kDegree = kPi / 180.0;

}  // namespace

UmbrellaOptions OptionsFromProto(const v1::UmbrellaParameters& p) {
  UmbrellaOptions o;
  if (p.has_k()) {
    if (p.k() < 3 || p.k() > 64) {
      Invalid("field 'parameters.k' is " + std::to_string(p.k()) + ", must be in [3, 64]");
    }
    o.k = static_cast<int>(p.k());
  }
  auto angle = [](bool has, double deg, double lo, double hi, bool hi_inclusive, const char* name,
                  double* out) {
    if (!has) return;
    const bool ok = std::isfinite(deg) && deg > lo && (hi_inclusive ? deg <= hi : deg < hi);
    if (!ok) {
      Invalid(std::string("field 'parameters.") + name + "' is " + std::to_string(deg) +
              ", must be in (" + std::to_string(static_cast<int>(lo)) + ", " +
              std::to_string(static_cast<int>(hi)) + (hi_inclusive ? "]" : ")"));
    }
    *out = deg * kDegree;
  };
  angle(p.has_omega_deg(), p.omega_deg(), 0, 90, false, "omega_deg", &o.omega);
  if (p.has_omega_t_deg()) {
    const double d = p.omega_t_deg();
    if (!std::isfinite(d) || d < 0 || d * kDegree >= o.omega) {
      Invalid("field 'parameters.omega_t_deg' is " + std::to_string(d) +
              ", must be in [0, omega_deg)");
    }
    o.omega_t = d * kDegree;
  }
  angle(p.has_phi_deg(), p.phi_deg(), 90, 180, true, "phi_deg", &o.phi);
  if (p.has_gamma()) {
    if (!std::isfinite(p.gamma()) || p.gamma() <= 1) {
      Invalid("field 'parameters.gamma' is " + std::to_string(p.gamma()) + ", must be > 1");
    }
    o.gamma = p.gamma();
  }
  if (p.has_jet_smoothing()) {
    if (p.jet_smoothing() > static_cast<std::uint32_t>(kMaxJetSmoothing)) {
      Invalid("field 'parameters.jet_smoothing' is " + std::to_string(p.jet_smoothing()) +
              ", must be in [0, " + std::to_string(kMaxJetSmoothing) + "]");
    }
    o.jet_smoothing = static_cast<int>(p.jet_smoothing());
  }
  ValidateOptions(o);
  return o;
}

std::string IngestDecoder::Where() const {
  return "message " + std::to_string(message_index_) + ": ";
}

IngestHeaderInfo IngestDecoder::Header(const v1::IngestRequest& request) {
  if (has_header_) Invalid(Where() + "a second 'header'; only chunks may follow");
  if (!request.has_header()) {
    Invalid(Where() + "the first Ingest message must carry 'header' (name and parameters)");
  }
  const v1::IngestHeader& h = request.header();
  IngestHeaderInfo info;
  info.options = OptionsFromProto(h.parameters());
  if (h.expected_points() > max_points_) {
    throw Error(ErrorCode::kResourceExhausted,
                "header.expected_points is " + std::to_string(h.expected_points()) +
                    ", above the server's limit of " + std::to_string(max_points_) + " points");
  }
  info.name = h.name();
  info.expected_points = h.expected_points();
  has_header_ = true;
  expected_points_ = h.expected_points();
  // Memory follows the bytes that arrive, never the header's claim: nothing is reserved.
  ++message_index_;
  return info;
}

std::size_t IngestDecoder::Chunk(const v1::IngestRequest& request) {
  if (!has_header_) {
    Invalid(Where() + "the first Ingest message must carry 'header' (name and parameters)");
  }
  if (request.has_header()) Invalid(Where() + "a second 'header'; only chunks may follow");
  if (!request.has_chunk()) Invalid(Where() + "neither 'header' nor 'chunk' is set");
  const auto& xyz = request.chunk().xyz();
  if (xyz.size() % 3 != 0) {
    Invalid(Where() + "chunk.xyz has " + std::to_string(xyz.size()) +
            " values, not a multiple of 3");
  }
  const std::size_t first = points_.size();
  const std::size_t count = static_cast<std::size_t>(xyz.size()) / 3;
  if (count > max_points_ - first) {
    throw Error(ErrorCode::kResourceExhausted, "the upload exceeds the server's limit of " +
                                                   std::to_string(max_points_) + " points");
  }
  for (int j = 0; j < xyz.size(); ++j) {
    if (!std::isfinite(xyz[j])) {
      const char* axis[] = {"x", "y", "z"};
      Invalid(Where() + "point " + std::to_string(first + j / 3) + " has a non-finite " +
              axis[j % 3] + " coordinate (" + std::to_string(xyz[j]) + ")");
    }
  }
  points_.resize(first + count);
  if (count > 0) {
    std::memcpy(static_cast<void*>(points_[first].data()), xyz.data(), count * 3 * sizeof(double));
  }
  ++message_index_;
  return count * 3 * sizeof(double);
}

Points IngestDecoder::Finish() {
  if (!has_header_) Invalid("the Ingest stream ended before its header");
  const std::size_t n = points_.size();
  if (expected_points_ != 0 && n != expected_points_) {
    Invalid("header.expected_points is " + std::to_string(expected_points_) + " but " +
            std::to_string(n) + " points were received");
  }
  if (n < kMinPoints) {
    Invalid("the cloud has " + std::to_string(n) + " points; at least " +
            std::to_string(kMinPoints) + " are needed");
  }
  return std::move(points_);
}

}  // namespace ptsil::server
