#include "ptsil/id_codec.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "ptsil/error.h"

namespace ptsil {
namespace {

using Pair = std::array<PointId, 2>;

std::vector<PointId> Decode(const std::string& bytes) {
  std::vector<PointId> out;
  DecodeSortedIds(bytes, "added_rice", &out);
  return out;
}

// Sorted distinct ids drawn uniformly from [0, range).
std::vector<PointId> RandomIds(std::mt19937& rng, std::size_t count, PointId range) {
  std::set<PointId> s;
  std::uniform_int_distribution<PointId> d(0, range - 1);
  while (s.size() < count) s.insert(d(rng));
  return {s.begin(), s.end()};
}

std::string Bytes(std::initializer_list<int> b) {
  std::string s;
  for (int x : b) s.push_back(static_cast<char>(x));
  return s;
}

// Worked by hand from the layout in id_codec.h: gaps 3, 0, 5; k = 1 costs 9 bits (k = 0: 11,
// k = 2: 10). Codes (bits in stream order): 3 → 1 0 1; 0 → 0 0; 5 → 1 1 0 1. Stream bits 0..8 =
// 1 0 1 0 0 1 1 0 | 1 → bytes 0x65, 0x01.
TEST(IdCodec, SmallListMatchesTheDocumentedLayoutByHand) {
  const std::vector<PointId> ids = {3, 4, 10};
  const std::string bytes = EncodeSortedIds(ids.data(), ids.size());
  EXPECT_EQ(bytes, Bytes({0x03, 0x01, 0x65, 0x01}));
  EXPECT_EQ(Decode(bytes), ids);
}

TEST(IdCodec, EmptyListIsEmptyBytes) {
  EXPECT_EQ(EncodeSortedIds(nullptr, 0), "");
  EXPECT_TRUE(Decode("").empty());
  EXPECT_EQ(EncodeSortedPairs(nullptr, 0), "");
}

TEST(IdCodec, RoundTripsRandomListsIncludingEscapesAndExtremes) {
  std::mt19937 rng(11);
  for (int trial = 0; trial < 200; ++trial) {
    const std::size_t count = 1 + rng() % 3000;
    const PointId range =
        trial % 3 == 0 ? 0xffffffffu : static_cast<PointId>(count * (1 + rng() % 2000));
    std::vector<PointId> ids = RandomIds(rng, count, std::max<PointId>(range, count));
    if (trial % 7 == 0) ids.back() = 0xffffffffu;  // the largest id, a huge last gap
    if (trial % 5 == 0) ids.front() = 0;
    std::sort(ids.begin(), ids.end());
    ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
    ASSERT_EQ(Decode(EncodeSortedIds(ids.data(), ids.size())), ids) << "trial " << trial;
  }
  // Runs of consecutive ids (all gaps zero) and one id far from the others.
  std::vector<PointId> run(5000);
  for (PointId i = 0; i < run.size(); ++i) run[i] = 1000000 + i;
  run.push_back(4000000000u);
  const std::string bytes = EncodeSortedIds(run.data(), run.size());
  EXPECT_EQ(Decode(bytes), run);
  EXPECT_LT(bytes.size(), run.size() / 8 + 20);  // about one bit per id
}

// Uniformly spread ids (a silhouette delta on a cloud in random order): the gaps are about
// geometric with mean g, whose entropy is log2(g) + 1.44 bits; Rice coding is within a few
// percent of it, while plain varints take 3 bytes per id at 10^6 points.
TEST(IdCodec, SpreadIdsCostCloseToTheGapEntropy) {
  std::mt19937 rng(5);
  for (const PointId n : {100000u, 1000000u, 10000000u}) {
    const std::vector<PointId> ids = RandomIds(rng, 2000, n);
    const double g = static_cast<double>(n) / ids.size();
    const double entropy_bits = std::log2(g) + 1.4427;
    const double bits = 8.0 * EncodeSortedIds(ids.data(), ids.size()).size() / ids.size();
    EXPECT_LT(bits, entropy_bits + 0.25) << "n = " << n;
    EXPECT_GT(bits, entropy_bits - 0.5) << "n = " << n;
  }
}

TEST(IdCodec, PairsRoundTrip) {
  std::mt19937 rng(3);
  for (int trial = 0; trial < 100; ++trial) {
    std::set<Pair> s;
    const std::size_t count = 1 + rng() % 2000;
    const PointId n = trial % 4 == 0 ? 0xffffffffu : 1000000u;
    std::uniform_int_distribution<PointId> d(0, n - 1);
    while (s.size() < count) {
      PointId p = d(rng), q = d(rng);
      if (p == q) continue;
      if (p > q) std::swap(p, q);
      s.insert({p, q});
      if (rng() % 3 == 0 && q + 1 < n) s.insert({p, q + 1});  // repeated p
    }
    const std::vector<Pair> pairs(s.begin(), s.end());
    std::vector<Pair> out;
    DecodeSortedPairs(EncodeSortedPairs(pairs.data(), pairs.size()), "arcs_added_rice", &out);
    ASSERT_EQ(out, pairs) << "trial " << trial;
  }
}

TEST(IdCodec, EncoderRefusesUnsortedInput) {
  const std::vector<PointId> dup = {1, 1};
  EXPECT_THROW(EncodeSortedIds(dup.data(), dup.size()), Error);
  const std::vector<Pair> bad = {{3, 2}};
  EXPECT_THROW(EncodeSortedPairs(bad.data(), bad.size()), Error);
  const std::vector<Pair> unsorted = {{1, 5}, {1, 4}};
  EXPECT_THROW(EncodeSortedPairs(unsorted.data(), unsorted.size()), Error);
}

void ExpectMalformed(const std::string& bytes, const std::string& what) {
  try {
    Decode(bytes);
    ADD_FAILURE() << "accepted: " << what;
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kInvalidArgument) << what;
    EXPECT_NE(std::string(e.what()).find("added_rice"), std::string::npos) << e.what();
  }
}

TEST(IdCodec, MalformedListsAreRejectedNamingTheField) {
  const std::string good = Bytes({0x03, 0x01, 0x65, 0x01});
  ExpectMalformed(good.substr(0, 3), "truncated stream");
  ExpectMalformed(good.substr(0, 1), "no parameter");
  ExpectMalformed(Bytes({0x83}), "truncated count varint");
  ExpectMalformed(good + Bytes({0x00}), "trailing byte");
  ExpectMalformed(Bytes({0x03, 0x01, 0x65, 0x03}), "non-zero padding");
  ExpectMalformed(Bytes({0x00, 0x01}), "count zero in a non-empty list");
  ExpectMalformed(Bytes({0xff, 0xff, 0xff, 0xff, 0x0f, 0x01, 0x00}), "count beyond the bytes");
  ExpectMalformed(Bytes({0x01, 0x20, 0x00}), "parameter 32");
  // Two escaped codes whose ids sum past 2^32 − 1: 24 one-bits, then 0xffffffff, twice.
  std::string overflow = Bytes({0x02, 0x00, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff,
                                0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff});
  ExpectMalformed(overflow, "id overflow");
  // Never more memory than the bytes allow, whatever the count claims.
  ExpectMalformed(Bytes({0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x01}), "huge count");
}

}  // namespace
}  // namespace ptsil
