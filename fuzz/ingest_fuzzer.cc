// The Ingest stream's decoding on arbitrary bytes: the input is a sequence of messages, each a
// 2-byte little-endian length and that many bytes of a serialized ptsil.v1.IngestRequest, handed
// to IngestDecoder as the Ingest reactor does. A message that does not parse ends the stream, as
// gRPC would end the call. The decoder returns a cloud that matches what it was sent, or throws
// ptsil::Error.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>

#include "ingest_decoder.h"
#include "ptsil/error.h"
#include "ptsil/v1/ptsil.pb.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // A small limit, so that the fuzzer also reaches the RESOURCE_EXHAUSTED path.
  constexpr std::size_t kMaxPoints = 4096;
  ptsil::server::IngestDecoder decoder(kMaxPoints);
  ptsil::v1::IngestRequest request;
  std::size_t sent = 0;
  try {
    while (size >= 2) {
      const std::size_t length = data[0] | (static_cast<std::size_t>(data[1]) << 8);
      data += 2;
      size -= 2;
      if (length > size || !request.ParseFromArray(data, static_cast<int>(length))) return 0;
      data += length;
      size -= length;
      if (!decoder.has_header()) {
        const ptsil::server::IngestHeaderInfo h = decoder.Header(request);
        if (h.expected_points > kMaxPoints) std::abort();
      } else {
        const std::size_t bytes = decoder.Chunk(request);
        if (bytes != static_cast<std::size_t>(request.chunk().xyz_size()) * sizeof(double)) {
          std::abort();
        }
        sent += request.chunk().xyz_size() / 3;
      }
      if (decoder.points() != sent || sent > kMaxPoints) std::abort();
    }
    const ptsil::Points points = decoder.Finish();
    if (points.size() != sent || points.size() < ptsil::server::IngestDecoder::kMinPoints) {
      std::abort();
    }
    for (const auto& p : points) {
      if (!p.allFinite()) std::abort();
    }
  } catch (const ptsil::Error&) {
  }
  return 0;
}
