// ReadSnapshot on arbitrary bytes: a snapshot whose indices the engine may trust, or
// ptsil::Error(kDataLoss). The input's first 40 bytes get a valid header when the fuzzer's own is
// not (PTSIL_FUZZ_FIX_HEADER), so that mutations reach the payload checks past the checksums.

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "fuzz_util.h"
#include "ptsil/error.h"
#include "ptsil/snapshot.h"

namespace {

// Rewrites the header so that magic, version, size and both checksums match the payload.
void FixHeader(std::vector<std::uint8_t>* bytes) {
  if (bytes->size() < 40) return;
  std::uint8_t* b = bytes->data();
  std::memcpy(b, "PTSILSNP", 8);
  const std::uint32_t version = ptsil::kSnapshotVersion;
  std::memcpy(b + 8, &version, 4);
  std::memset(b + 12, 0, 4);
  const std::uint64_t payload = bytes->size() - 40;
  std::memcpy(b + 16, &payload, 8);
  const std::uint32_t crc = ptsil::Crc32c(b + 40, payload);
  std::memcpy(b + 24, &crc, 4);
  std::memset(b + 28, 0, 4);
  const std::uint32_t header_crc = ptsil::Crc32c(b, 32);
  std::memcpy(b + 32, &header_crc, 4);
  std::memset(b + 36, 0, 4);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // The first byte chooses: as it is (odd) or with a repaired header (even).
  if (size < 1) return 0;
  std::vector<std::uint8_t> bytes(data + 1, data + size);
  if (data[0] % 2 == 0) FixHeader(&bytes);
  const ptsil::fuzz::MemoryFile file(bytes.data(), bytes.size());
  try {
    const ptsil::Snapshot s = ptsil::ReadSnapshot(file.path());
    const std::size_t n = s.points.size();
    if (!s.has_umbrellas) return 0;
    const ptsil::Umbrellas& u = s.umbrellas;
    // What the engine does with a loaded dataset: walk every point's umbrellas and rings.
    for (std::size_t p = 0; p < n; ++p) {
      for (std::size_t k = 0; k < u.umbrella_count[p]; ++k) {
        const std::size_t um = u.first_umbrella[p] + k;
        if (u.owner[um] != p) std::abort();
        for (std::size_t j = u.ring_begin[um]; j < u.ring_begin[um + 1]; ++j) {
          if (u.ring[j] >= n) std::abort();
        }
      }
    }
  } catch (const ptsil::Error& e) {
    if (e.code() != ptsil::ErrorCode::kDataLoss) std::abort();
  }
  return 0;
}
