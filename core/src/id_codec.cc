#include "ptsil/id_codec.h"

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "ptsil/error.h"

namespace ptsil {
namespace {

constexpr std::uint32_t kEscape = 24;  // unary length at which a code holds its value raw
constexpr int kMaxParameter = 31;

class BitWriter {
 public:
  explicit BitWriter(std::string* out) : out_(out) {}
  void Put(std::uint64_t bits, int count) {  // count ≤ 32
    acc_ |= bits << used_;
    used_ += count;
    while (used_ >= 8) {
      out_->push_back(static_cast<char>(acc_ & 0xff));
      acc_ >>= 8;
      used_ -= 8;
    }
  }
  void Ones(std::uint32_t count) {
    for (; count >= 16; count -= 16) Put(0xffff, 16);
    Put((1u << count) - 1, static_cast<int>(count));
  }
  void Rice(std::uint32_t v, int k) {
    const std::uint32_t q = v >> k;
    if (q >= kEscape) {
      Ones(kEscape);
      Put(v, 32);
      return;
    }
    Ones(q);
    Put(0, 1);
    Put(v & ((std::uint64_t{1} << k) - 1), k);
  }
  void Flush() {
    if (used_ > 0) out_->push_back(static_cast<char>(acc_ & 0xff));
    acc_ = 0;
    used_ = 0;
  }

 private:
  std::string* out_;
  std::uint64_t acc_ = 0;
  int used_ = 0;
};

class BitReader {
 public:
  BitReader(const std::string& bytes, std::size_t pos, const char* field)
      : bytes_(bytes), pos_(pos), field_(field) {}
  std::uint32_t Bit() {
    if (bit_ == 8) {
      if (pos_ >= bytes_.size()) Fail("truncated bit stream");
      byte_ = static_cast<std::uint8_t>(bytes_[pos_++]);
      bit_ = 0;
    }
    return (byte_ >> bit_++) & 1u;
  }
  std::uint32_t Bits(int count) {
    std::uint32_t v = 0;
    for (int i = 0; i < count; ++i) v |= Bit() << i;
    return v;
  }
  std::uint32_t Rice(int k) {
    std::uint32_t q = 0;
    while (q < kEscape && Bit()) ++q;
    if (q == kEscape) return Bits(32);
    const std::uint64_t v = (std::uint64_t{q} << k) | Bits(k);
    if (v > 0xffffffffu) Fail("a code's value is past 2^32 - 1");
    return static_cast<std::uint32_t>(v);
  }
  // The padding of the last byte must be zero and nothing may follow it.
  void End() {
    while (bit_ < 8)
      if (Bit()) Fail("non-zero padding after the last code");
    if (pos_ != bytes_.size()) Fail("trailing bytes after the last code");
  }
  [[noreturn]] void Fail(const std::string& what) const {
    throw Error(ErrorCode::kInvalidArgument, std::string("field '") + field_ + "': " + what);
  }

 private:
  const std::string& bytes_;
  std::size_t pos_;
  const char* field_;
  std::uint8_t byte_ = 0;
  int bit_ = 8;
};

void PutVarint(std::uint64_t v, std::string* out) {
  for (; v >= 0x80; v >>= 7) out->push_back(static_cast<char>((v & 0x7f) | 0x80));
  out->push_back(static_cast<char>(v));
}

std::uint64_t GetVarint(const std::string& bytes, std::size_t* pos, const char* field) {
  std::uint64_t v = 0;
  for (int shift = 0; shift < 64; shift += 7) {
    if (*pos >= bytes.size())
      throw Error(ErrorCode::kInvalidArgument,
                  std::string("field '") + field + "': truncated count");
    const auto b = static_cast<std::uint8_t>(bytes[(*pos)++]);
    v |= std::uint64_t{b & 0x7fu} << shift;
    if (!(b & 0x80)) return v;
  }
  throw Error(ErrorCode::kInvalidArgument, std::string("field '") + field + "': bad count varint");
}

int GetParameter(const std::string& bytes, std::size_t* pos, const char* field) {
  if (*pos >= bytes.size())
    throw Error(ErrorCode::kInvalidArgument, std::string("field '") + field + "': no parameter");
  const int k = static_cast<std::uint8_t>(bytes[(*pos)++]);
  if (k > kMaxParameter)
    throw Error(ErrorCode::kInvalidArgument, std::string("field '") + field + "': Rice parameter " +
                                                 std::to_string(k) + " is over " +
                                                 std::to_string(kMaxParameter));
  return k;
}

// Bits that Rice coding `values` with parameter k takes.
std::uint64_t CostBits(const std::vector<std::uint32_t>& values, int k) {
  std::uint64_t bits = 0;
  for (const std::uint32_t v : values) {
    const std::uint32_t q = v >> k;
    bits += q >= kEscape ? kEscape + 32 : q + 1 + k;
  }
  return bits;
}

// The parameter that codes `values` in the fewest bits: estimated for every k from a histogram of
// the values' bit widths (robust to a few huge gaps, which skew the mean), then checked exactly
// around the estimate.
int BestParameter(const std::vector<std::uint32_t>& values) {
  std::uint64_t width[33] = {};
  for (const std::uint32_t v : values) ++width[v == 0 ? 0 : 32 - __builtin_clz(v)];
  int guess = 0;
  double guess_bits = 0;
  for (int k = 0; k <= kMaxParameter; ++k) {
    double bits = 0;
    for (int w = 0; w <= 32; ++w) {
      if (width[w] == 0) continue;
      // A value of width w > k has q ≈ 1.5·2^(w−1−k) on average.
      const double q = w > k ? 1.5 * std::ldexp(1.0, w - 1 - k) : 0.0;
      bits += static_cast<double>(width[w]) * (q >= kEscape ? kEscape + 32 : q + 1 + k);
    }
    if (k == 0 || bits < guess_bits) {
      guess = k;
      guess_bits = bits;
    }
  }
  int best = guess;
  std::uint64_t best_bits = CostBits(values, guess);
  for (const int k : {guess - 1, guess + 1}) {
    if (k < 0 || k > kMaxParameter) continue;
    const std::uint64_t bits = CostBits(values, k);
    if (bits < best_bits) {
      best = k;
      best_bits = bits;
    }
  }
  return best;
}

}  // namespace

std::string EncodeSortedIds(const PointId* ids, std::size_t count) {
  std::string out;
  if (count == 0) return out;
  std::vector<std::uint32_t> gaps(count);
  gaps[0] = ids[0];
  for (std::size_t i = 1; i < count; ++i) {
    if (ids[i] <= ids[i - 1])
      throw Error(ErrorCode::kInvalidArgument,
                  "ids are not strictly increasing at index " + std::to_string(i));
    gaps[i] = ids[i] - ids[i - 1] - 1;
  }
  const int k = BestParameter(gaps);
  PutVarint(count, &out);
  out.push_back(static_cast<char>(k));
  BitWriter w(&out);
  for (const std::uint32_t g : gaps) w.Rice(g, k);
  w.Flush();
  return out;
}

void DecodeSortedIds(const std::string& bytes, const char* field, std::vector<PointId>* out) {
  if (bytes.empty()) return;
  std::size_t pos = 0;
  const std::uint64_t count = GetVarint(bytes, &pos, field);
  const int k = GetParameter(bytes, &pos, field);
  BitReader r(bytes, pos, field);
  // Every code takes at least one bit: a count beyond that is malformed, and bounds the memory.
  if (count == 0 || count > 8 * (bytes.size() - pos))
    r.Fail("count " + std::to_string(count) + " does not fit " + std::to_string(bytes.size()) +
           " bytes");
  out->reserve(out->size() + count);
  std::uint64_t id = 0;
  for (std::uint64_t i = 0; i < count; ++i) {
    const std::uint64_t v = r.Rice(k);
    id = i == 0 ? v : id + v + 1;
    if (id > 0xffffffffu) r.Fail("id past 2^32 - 1 at index " + std::to_string(i));
    out->push_back(static_cast<PointId>(id));
  }
  r.End();
}

std::string EncodeSortedPairs(const std::array<PointId, 2>* pairs, std::size_t count) {
  std::string out;
  if (count == 0) return out;
  std::vector<std::uint32_t> dp(count), dq(count);
  for (std::size_t i = 0; i < count; ++i) {
    const PointId p = pairs[i][0], q = pairs[i][1];
    if (q <= p)
      throw Error(ErrorCode::kInvalidArgument, "pair " + std::to_string(i) + " has p ≥ q");
    if (i > 0 && !(pairs[i - 1] < pairs[i]))
      throw Error(ErrorCode::kInvalidArgument,
                  "pairs are not strictly increasing at index " + std::to_string(i));
    dp[i] = p - (i > 0 ? pairs[i - 1][0] : 0);
    dq[i] = q - p - 1;
  }
  const int kp = BestParameter(dp), kq = BestParameter(dq);
  PutVarint(count, &out);
  out.push_back(static_cast<char>(kp));
  out.push_back(static_cast<char>(kq));
  BitWriter w(&out);
  for (std::size_t i = 0; i < count; ++i) {
    w.Rice(dp[i], kp);
    w.Rice(dq[i], kq);
  }
  w.Flush();
  return out;
}

void DecodeSortedPairs(const std::string& bytes, const char* field,
                       std::vector<std::array<PointId, 2>>* out) {
  if (bytes.empty()) return;
  std::size_t pos = 0;
  const std::uint64_t count = GetVarint(bytes, &pos, field);
  const int kp = GetParameter(bytes, &pos, field);
  const int kq = GetParameter(bytes, &pos, field);
  BitReader r(bytes, pos, field);
  if (count == 0 || count > 4 * (bytes.size() - pos))
    r.Fail("count " + std::to_string(count) + " does not fit " + std::to_string(bytes.size()) +
           " bytes");
  out->reserve(out->size() + count);
  std::uint64_t p = 0;
  for (std::uint64_t i = 0; i < count; ++i) {
    const std::uint32_t dp = r.Rice(kp);
    p += dp;
    const std::uint64_t q = p + r.Rice(kq) + 1;
    if (q > 0xffffffffu) r.Fail("id past 2^32 - 1 in pair " + std::to_string(i));
    // p repeats only with a larger q (strict lexicographic order).
    if (i > 0 && dp == 0 && q <= out->back()[1])
      r.Fail("pairs out of order at index " + std::to_string(i));
    out->push_back({static_cast<PointId>(p), static_cast<PointId>(q)});
  }
  r.End();
}

}  // namespace ptsil
