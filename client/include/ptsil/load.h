#pragma once

// The load generator behind `ptsil-client load`: many concurrent view streams against one
// dataset, each sending views at a fixed rate, with latency measured from sending a view to
// receiving the delta that answers it, and every stream's reconstructed set checked against
// GetSilhouette when it ends. Bounded: it stops after `duration_s`, whatever happens.

#include <cstdint>
#include <functional>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "ptsil/connection.h"
#include "ptsil/silhouette.h"

namespace ptsil {

/// What a load run does.
struct LoadOptions {
  std::string dataset = "demo";
  int viewers = 16;        // concurrent view streams, [1, kMaxLoadViewers]
  double rate_hz = 60;     // views sent per viewer per second, (0, 1000]
  double duration_s = 10;  // sending time, (0, 86400]
  int channels = 0;        // gRPC channels (TCP connections) the streams share round-robin;
                           // 0 = min(viewers, 4)
  SilhouetteMethod method = SilhouetteMethod::kSgs;
  std::optional<double> threshold;  // for kThreshold, (0, 1); unset = the server's default
  BoundaryMode boundary = BoundaryMode::kNone;  // how boundary edges count (kSgs)
  bool compact_ids = true;  // ask for Rice-coded id lists (ID_ENCODING_RICE); false: plain
  // Views each viewer walks through cyclically, viewer i starting at i·size/viewers. Empty: an
  // orbit around the dataset's bounding box, viewer i at its own phase (2πi/viewers), distance
  // (2–4 half-diagonals from the centre) and elevation (within ±45°).
  std::vector<Eigen::Vector3d> views;
  double orbit_deg_per_s = 30;  // angular speed of the default orbit
  // Viewer churn: when > 0, every stream is closed, checked and replaced by a new one after
  // this many seconds (the first lifetimes are staggered so closes spread over time).
  double churn_s = 0;
  Connection connection;  // TLS and token of every channel
};

constexpr int kMaxLoadViewers = 4096;

/// What a load run measured. Latencies are over the views that were answered (a view the
/// server skipped because a newer one arrived is counted in `coalesced`, not timed).
struct LoadReport {
  int viewers = 0;
  int channels = 0;
  double rate_hz = 0;
  double duration_s = 0;  // measured sending time
  std::uint64_t sent = 0;
  std::uint64_t answered = 0;
  std::uint64_t skipped = 0;    // sends not made because the stream's previous write was still
                                // in flight (client-side backpressure)
  std::uint64_t coalesced = 0;  // views the server skipped (sum of the deltas' `coalesced`)
  double achieved_hz = 0;       // answered views per viewer per second
  double p50_ms = 0, p95_ms = 0, p99_ms = 0, max_ms = 0;  // view sent → delta received
  double server_p50_ms = 0, server_p99_ms = 0;            // the deltas' server_ms
  double mean_set_size = 0;                               // ids per answered delta
  bool compact_ids = false;                               // the deltas were Rice-coded
  // The answered deltas' serialized size (the gRPC message payload, as sent on the wire), in all,
  // per delta and per id carried (added plus removed).
  std::uint64_t delta_bytes = 0;
  double bytes_per_delta = 0, bytes_per_id = 0;
  std::uint64_t streams = 0;           // streams opened (more than viewers with churn)
  std::uint64_t verified_streams = 0;  // streams whose final set equalled GetSilhouette
  std::uint64_t mismatched_streams = 0;
  // Streams that failed Reconnectable()-ly (their replica died, see failover.h) during the run
  // and were replaced by new ones (which are verified); not errors. `verified` then also needs
  // every viewer to end on a stream that was checked.
  std::uint64_t reconnects = 0;
  std::map<std::string, std::uint64_t> errors;  // failed streams and checks by status code name
  bool verified = false;                        // every stream ended OK and its set matched
  std::uint64_t error_count() const;
};

/// Validates `options` (Error(kInvalidArgument) naming the field), connects to `target`, runs the
/// load and returns the report. Throws ClientError if the dataset cannot be looked up; failures
/// of individual streams are counted in the report instead. `progress`, if set, is called about
/// once a second with the seconds elapsed and the report so far.
LoadReport RunLoad(const std::string& target, const LoadOptions& options,
                   const std::function<void(double, const LoadReport&)>& progress = {});

/// The report as one JSON object (keys: viewers, rate_hz, duration_s, answered, achieved_hz,
/// p50_ms, p95_ms, p99_ms, max_ms, coalesced, errors, verified, bytes_per_delta, bytes_per_id,
/// and the other fields above).
std::string LoadReportJson(const LoadReport& report);

}  // namespace ptsil
