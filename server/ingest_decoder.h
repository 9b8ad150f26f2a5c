#pragma once

// The Ingest stream's messages as a cloud: the header first, then chunks of coordinates, checked
// as they arrive. No gRPC call and no registry: the Ingest reactor drives it, and so does the
// fuzz target (fuzz/ingest_fuzzer.cc).

#include <cstddef>
#include <cstdint>
#include <string>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"
#include "ptsil/v1/ptsil.pb.h"

namespace ptsil::server {

/// Umbrella options from the wire parameters: unset fields take the defaults, angles are
/// converted from degrees. Throws Error(kInvalidArgument) naming the field (`parameters.k`, ...).
UmbrellaOptions OptionsFromProto(const v1::UmbrellaParameters& parameters);

/// What the first message of an Ingest stream announced, validated.
struct IngestHeaderInfo {
  std::string name;                   // as sent; the registry checks it
  UmbrellaOptions options;            // defaults for unset fields
  std::uint64_t expected_points = 0;  // 0 = unknown
};

class IngestDecoder {
 public:
  /// `max_points`: the most points one upload may hold (RESOURCE_EXHAUSTED past it).
  explicit IngestDecoder(std::size_t max_points) : max_points_(max_points) {}

  /// The first message: must carry a header with parameters in their ranges and
  /// expected_points within max_points. Throws Error(kInvalidArgument) naming the message and
  /// field, Error(kResourceExhausted) for too many points. Reserves no memory for the claim.
  IngestHeaderInfo Header(const v1::IngestRequest& request);
  /// Every later message: a chunk of finite coordinates, a multiple of 3. Appends its points and
  /// returns the bytes of coordinates it held. Throws as Header does (a second header, a message
  /// with neither field, a non-finite coordinate naming the point, too many points).
  std::size_t Chunk(const v1::IngestRequest& request);
  /// At the end of the stream: the points, if their count matches the header's expected_points
  /// (when not 0) and there are at least kMinPoints; Error(kInvalidArgument) otherwise.
  Points Finish();

  /// Points an upload needs at least.
  static constexpr std::size_t kMinPoints = 4;
  bool has_header() const { return has_header_; }
  std::size_t points() const { return points_.size(); }
  /// The 0-based index of the next message, for error messages.
  std::size_t message_index() const { return message_index_; }

 private:
  std::string Where() const;

  std::size_t max_points_;
  bool has_header_ = false;
  std::uint64_t expected_points_ = 0;
  std::size_t message_index_ = 0;
  Points points_;
};

}  // namespace ptsil::server
