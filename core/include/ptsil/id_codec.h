#pragma once

// Compact encodings of sorted id lists for the wire (SilhouetteDelta's *_rice fields, see
// proto/ptsil/v1/ptsil.proto): the gaps between consecutive ids, Rice-coded with one parameter
// per list. A silhouette delta on 10^6 points holds ids spread over the whole range; plain
// varints spend 3 bytes on each, Rice-coded gaps about log2(mean gap) + 1.5 bits.
//
// Layout of an id list (empty list = empty string):
//   varint count (≥ 1, LEB128), one byte k (0..31), then count codes in a bit stream, least
//   significant bit of each byte first, zero-padded to a whole byte. The i-th code holds
//   v_i = id_0 for i = 0 and id_i − id_{i−1} − 1 after it (ids strictly increasing). A code for v
//   with q = v >> k < 24 is q one-bits, a zero-bit and the k low bits of v (least significant
//   first); with q ≥ 24 it is 24 one-bits and then v in 32 bits (an escape for rare large gaps).
// Layout of an arc list (pairs (p, q), p < q, sorted): varint count, byte k_p, byte k_q, then per
// pair two codes in one stream: p_i − p_{i−1} (p_{−1} = 0) with k_p, and q_i − p_i − 1 with k_q.

#include <array>
#include <cstddef>
#include <string>
#include <vector>

#include "ptsil/cloud.h"

namespace ptsil {

/// Encodes strictly increasing ids. Throws Error(kInvalidArgument) if they are not.
std::string EncodeSortedIds(const PointId* ids, std::size_t count);

/// Decodes EncodeSortedIds' layout, appending to `out`. Throws Error(kInvalidArgument) naming
/// `field` for a truncated or malformed list, ids out of order or past 2^32 − 1, or trailing
/// bytes.
void DecodeSortedIds(const std::string& bytes, const char* field, std::vector<PointId>* out);

/// Encodes sorted pairs (p, q) with p < q, strictly increasing lexicographically.
std::string EncodeSortedPairs(const std::array<PointId, 2>* pairs, std::size_t count);

/// Decodes EncodeSortedPairs' layout, appending to `out`; throws as DecodeSortedIds.
void DecodeSortedPairs(const std::string& bytes, const char* field,
                       std::vector<std::array<PointId, 2>>* out);

}  // namespace ptsil
