#include "ptsil/io.h"

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <memory>
#include <optional>
#include <string_view>
#include <system_error>
#include <utility>

#include <locale.h>
#include <stdlib.h>

#include "ptsil/error.h"

namespace ptsil {
namespace {

constexpr std::size_t kChunkBytes = std::size_t{1} << 20;
// A text line longer than this is not a point cloud line (binary data read as text, most likely).
constexpr std::size_t kMaxLineBytes = std::size_t{1} << 20;
constexpr std::uint64_t kMaxPoints = std::numeric_limits<PointId>::max();

#if defined(__BYTE_ORDER__) && __BYTE_ORDER__ == __ORDER_BIG_ENDIAN__
constexpr bool kHostLittleEndian = false;
#else
constexpr bool kHostLittleEndian = true;
#endif

std::string Where(const char* unit, std::uint64_t n) { return unit + (" " + std::to_string(n)); }

[[noreturn]] void Fail(const std::string& name, const std::string& where, const std::string& what,
                       ErrorCode code = ErrorCode::kInvalidArgument) {
  std::string msg = name;
  if (!where.empty()) msg += ": " + where;
  msg += ": " + what;
  throw Error(code, msg);
}

// Quotes a piece of input for a message: at most 60 characters, non-printables escaped.
std::string Quote(std::string_view s) {
  constexpr std::size_t kMax = 60;
  std::string out = "\"";
  for (std::size_t i = 0; i < s.size() && i < kMax; ++i) {
    const unsigned char c = static_cast<unsigned char>(s[i]);
    if (c >= 0x20 && c < 0x7f && c != '"' && c != '\\') {
      out += static_cast<char>(c);
    } else {
      static const char kHex[] = "0123456789abcdef";
      out += "\\x";
      out += kHex[c >> 4];
      out += kHex[c & 15];
    }
  }
  if (s.size() > kMax) out += "...";
  return out + "\"";
}

// Shortest round-trip text of a double, for messages.
std::string Number(double v) {
  char text[64];
  const auto result = std::to_chars(text, text + sizeof(text), v);
  return std::string(text, result.ptr);
}

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// Splits on runs of whitespace (and commas when `commas`); returns false when none is left.
bool NextToken(std::string_view* rest, std::string_view* token, bool commas = false) {
  auto is_sep = [commas](char c) { return IsSpace(c) || (commas && c == ','); };
  std::size_t i = 0;
  while (i < rest->size() && is_sep((*rest)[i])) ++i;
  if (i == rest->size()) {
    *rest = {};
    return false;
  }
  std::size_t j = i;
  while (j < rest->size() && !is_sep((*rest)[j])) ++j;
  *token = rest->substr(i, j - i);
  rest->remove_prefix(j);
  return true;
}

std::size_t CountTokens(std::string_view s, bool commas = false) {
  std::size_t n = 0;
  std::string_view token;
  while (NextToken(&s, &token, commas)) ++n;
  return n;
}

// Parses a number at the start of [p, end); returns the end of the number or nullptr. Accepts a
// leading '+', "inf" and "nan" (the callers reject non-finite coordinates with a clearer message);
// values beyond double's range become +-inf, tiny values 0 or denormals, as strtod has them.
const char* ParseNumber(const char* p, const char* end, double* value) {
  const char* start = p;
  if (p != end && *p == '+') ++p;
  auto [ptr, ec] = std::from_chars(p, end, *value);
  if (ec == std::errc::result_out_of_range) {
    // strtod in the "C" locale: the process locale may use a decimal comma.
    static const locale_t c_locale = newlocale(LC_ALL_MASK, "C", locale_t{});
    const std::string copy(start, ptr);
    *value = strtod_l(copy.c_str(), nullptr, c_locale);
    return ptr;
  }
  if (ec != std::errc() || (p != start && (*p == '+' || *p == '-'))) return nullptr;
  return ptr;
}

// A whole token as a number.
bool ParseNumberToken(std::string_view token, double* value) {
  const char* end = token.data() + token.size();
  return ParseNumber(token.data(), end, value) == end;
}

bool ParseUInt64(std::string_view token, std::uint64_t* value) {
  if (!token.empty() && token.front() == '+') token.remove_prefix(1);
  const char* end = token.data() + token.size();
  auto [ptr, ec] = std::from_chars(token.data(), end, *value);
  return ec == std::errc() && ptr == end && !token.empty();
}

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) {
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Input: a chunked reader over an istream that hands out lines (text) and byte ranges (binary),
// keeping the line number and the absolute byte offset for error messages.

class Input {
 public:
  Input(std::istream& in, const std::string& name) : in_(in), name_(name) {
    // The total size, when the stream can tell it, bounds what the header counts may reserve.
    const std::istream::pos_type here = in_.tellg();
    if (here != std::istream::pos_type(-1) && in_.seekg(0, std::ios::end)) {
      const std::istream::pos_type last = in_.tellg();
      if (last != std::istream::pos_type(-1) && last >= here) {
        size_ = static_cast<std::uint64_t>(last - here);
      }
      in_.seekg(here);
    }
    in_.clear();
    // A small input gets a small buffer (no megabyte per tiny upload); +1 sees the end at once.
    capacity_ = size_ ? static_cast<std::size_t>(std::min<std::uint64_t>(kChunkBytes, *size_ + 1))
                      : kChunkBytes;
    buf_.reset(new char[capacity_]);  // uninitialised: every byte is read before it is used
  }

  const std::string& name() const { return name_; }
  // The absolute offset of the next unread byte.
  std::uint64_t offset() const { return base_ + begin_; }
  // The number of the last line NextLine returned (1-based).
  std::uint64_t line() const { return line_; }
  // Bytes left to read, if the stream knows its size.
  std::optional<std::uint64_t> remaining() const {
    if (!size_) return std::nullopt;
    return *size_ >= offset() ? *size_ - offset() : 0;
  }

  [[noreturn]] void FailAtLine(std::uint64_t line, const std::string& what) const {
    Fail(name_, Where("line", line), what);
  }
  [[noreturn]] void FailAtByte(std::uint64_t byte, const std::string& what) const {
    Fail(name_, Where("byte", byte), what);
  }

  // The next line without its line ending, not consumed; false at the end of the input.
  bool PeekLine(std::string_view* line) { return FindLine(line) != 0; }

  // The next line without its line ending; false at the end of the input. The view is valid
  // until the next call on this Input.
  bool NextLine(std::string_view* line) {
    const std::size_t consumed = FindLine(line);
    if (consumed == 0) return false;
    begin_ += consumed;
    ++line_;
    return true;
  }

  // Makes at least n bytes available at data() (fewer only at the end of the input) and returns
  // how many are available.
  std::size_t Fill(std::size_t n) {
    while (end_ - begin_ < n && !eof_) {
      if (begin_ > 0) {
        std::memmove(buf_.get(), buf_.get() + begin_, end_ - begin_);
        base_ += begin_;
        end_ -= begin_;
        begin_ = 0;
      }
      if (capacity_ < n) {
        const std::size_t grown = std::max(n, 2 * capacity_);
        std::unique_ptr<char[]> bigger(new char[grown]);
        std::memcpy(bigger.get(), buf_.get(), end_);
        buf_ = std::move(bigger);
        capacity_ = grown;
      }
      const std::size_t want = capacity_ - end_;
      in_.read(buf_.get() + end_, static_cast<std::streamsize>(want));
      const std::size_t got = static_cast<std::size_t>(in_.gcount());
      end_ += got;
      if (got < want) {
        if (in_.bad()) Fail(name_, Where("byte", offset()), "read error", ErrorCode::kDataLoss);
        eof_ = true;
      }
    }
    return end_ - begin_;
  }
  const char* data() const { return buf_.get() + begin_; }
  void Consume(std::size_t n) { begin_ += n; }

  // Discards n bytes; returns how many were discarded (fewer only at the end of the input).
  std::uint64_t Skip(std::uint64_t n) {
    const std::uint64_t buffered = std::min<std::uint64_t>(n, end_ - begin_);
    begin_ += buffered;
    std::uint64_t skipped = buffered;
    while (skipped < n && !eof_) {
      base_ += end_;
      begin_ = end_ = 0;
      const std::uint64_t chunk = std::min<std::uint64_t>(n - skipped, kMaxIgnore);
      in_.ignore(static_cast<std::streamsize>(chunk));
      const std::uint64_t got = static_cast<std::uint64_t>(in_.gcount());
      base_ += got;
      skipped += got;
      if (got < chunk) {
        if (in_.bad()) Fail(name_, Where("byte", offset()), "read error", ErrorCode::kDataLoss);
        eof_ = true;
      }
    }
    return skipped;
  }

  // True when only whitespace is left; `junk_offset` gets the first other byte's offset.
  bool OnlyWhitespaceLeft(std::uint64_t* junk_offset) {
    for (;;) {
      const std::size_t avail = Fill(1);
      if (avail == 0) return true;
      for (std::size_t i = 0; i < avail; ++i) {
        const char c = data()[i];
        if (!IsSpace(c) && c != '\n') {
          *junk_offset = offset() + i;
          return false;
        }
      }
      Consume(avail);
    }
  }

 private:
  static constexpr std::uint64_t kMaxIgnore = std::uint64_t{1} << 30;

  // Finds the next line; returns the bytes it spans including its '\n' (0 at the end of input).
  std::size_t FindLine(std::string_view* line) {
    std::size_t scanned = 0;
    for (;;) {
      const char* start = buf_.get() + begin_;
      const std::size_t avail = end_ - begin_;
      const void* nl = std::memchr(start + scanned, '\n', avail - scanned);
      std::size_t length = 0;
      std::size_t consumed = 0;
      if (nl != nullptr) {
        length = static_cast<std::size_t>(static_cast<const char*>(nl) - start);
        consumed = length + 1;
      } else if (avail > kMaxLineBytes) {
        FailAtLine(line_ + 1, "line longer than " + std::to_string(kMaxLineBytes) +
                                  " bytes (binary data in a text file?)");
      } else if (eof_) {
        if (avail == 0) return 0;
        length = consumed = avail;
      } else {
        scanned = avail;
        Fill(avail + 1);
        continue;
      }
      if (length > 0 && start[length - 1] == '\r') --length;
      *line = std::string_view(start, length);
      return consumed;
    }
  }

  std::istream& in_;
  const std::string& name_;
  std::unique_ptr<char[]> buf_;
  std::size_t capacity_ = 0;
  std::size_t begin_ = 0;   // next unread byte in buf_
  std::size_t end_ = 0;     // end of the valid bytes in buf_
  std::uint64_t base_ = 0;  // stream offset of buf_[0]
  std::uint64_t line_ = 0;  // lines returned by NextLine
  bool eof_ = false;
  std::optional<std::uint64_t> size_;
};

// Reserves room for `count` points, but never more than the rest of the input could hold at
// `min_bytes` per point: a header's count is not trusted before the data is there.
void ReserveBounded(Points* points, std::uint64_t count, std::uint64_t min_bytes, const Input& in) {
  constexpr std::uint64_t kUnknownSizeCap = std::uint64_t{1} << 20;
  std::uint64_t n = count;
  if (auto remaining = in.remaining()) {
    n = std::min(n, *remaining / std::max<std::uint64_t>(min_bytes, 1));
  } else {
    n = std::min(n, kUnknownSizeCap);
  }
  points->reserve(static_cast<std::size_t>(n));
}

std::string PointCountLimit() {
  return "more than " + std::to_string(kMaxPoints) + " points (the limit of a 32-bit point id)";
}

// ---------------------------------------------------------------------------------------------
// PLY

enum class PlyType { kInt8, kUInt8, kInt16, kUInt16, kInt32, kUInt32, kFloat32, kFloat64 };

std::optional<PlyType> ParsePlyType(std::string_view s) {
  static const std::pair<const char*, PlyType> kNames[] = {
      {"char", PlyType::kInt8},      {"int8", PlyType::kInt8},       {"uchar", PlyType::kUInt8},
      {"uint8", PlyType::kUInt8},    {"short", PlyType::kInt16},     {"int16", PlyType::kInt16},
      {"ushort", PlyType::kUInt16},  {"uint16", PlyType::kUInt16},   {"int", PlyType::kInt32},
      {"int32", PlyType::kInt32},    {"uint", PlyType::kUInt32},     {"uint32", PlyType::kUInt32},
      {"float", PlyType::kFloat32},  {"float32", PlyType::kFloat32}, {"double", PlyType::kFloat64},
      {"float64", PlyType::kFloat64}};
  for (const auto& [name, type] : kNames) {
    if (s == name) return type;
  }
  return std::nullopt;
}

std::size_t PlyTypeSize(PlyType t) {
  switch (t) {
    case PlyType::kInt8:
    case PlyType::kUInt8:
      return 1;
    case PlyType::kInt16:
    case PlyType::kUInt16:
      return 2;
    case PlyType::kInt32:
    case PlyType::kUInt32:
    case PlyType::kFloat32:
      return 4;
    case PlyType::kFloat64:
      return 8;
  }
  return 0;
}

bool IsIntegerType(PlyType t) { return t != PlyType::kFloat32 && t != PlyType::kFloat64; }

template <typename T>
T LoadAs(const char* p, bool swap) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, p, sizeof(T));
  if (swap) std::reverse(bytes, bytes + sizeof(T));
  T v;
  std::memcpy(&v, bytes, sizeof(T));
  return v;
}

double LoadScalar(const char* p, PlyType t, bool swap) {
  switch (t) {
    case PlyType::kInt8:
      return LoadAs<std::int8_t>(p, swap);
    case PlyType::kUInt8:
      return LoadAs<std::uint8_t>(p, swap);
    case PlyType::kInt16:
      return LoadAs<std::int16_t>(p, swap);
    case PlyType::kUInt16:
      return LoadAs<std::uint16_t>(p, swap);
    case PlyType::kInt32:
      return LoadAs<std::int32_t>(p, swap);
    case PlyType::kUInt32:
      return LoadAs<std::uint32_t>(p, swap);
    case PlyType::kFloat32:
      return LoadAs<float>(p, swap);
    case PlyType::kFloat64:
      return LoadAs<double>(p, swap);
  }
  return 0.0;
}

struct PlyProp {
  std::string name;
  bool is_list = false;
  PlyType type = PlyType::kFloat32;      // the value type (the item type of a list)
  PlyType count_type = PlyType::kUInt8;  // lists only
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProp> props;
  std::uint64_t line = 0;  // header line of its `element` declaration

  bool HasLists() const {
    return std::any_of(props.begin(), props.end(), [](const PlyProp& p) { return p.is_list; });
  }
  // Bytes per instance in binary; only meaningful without lists.
  std::size_t Stride() const {
    std::size_t s = 0;
    for (const auto& p : props) s += PlyTypeSize(p.type);
    return s;
  }
  std::string PropertyNames() const {
    std::string s;
    for (const auto& p : props) s += (s.empty() ? "" : " ") + p.name;
    return s;
  }
};

enum class PlyFormat { kAscii, kBinaryLittleEndian, kBinaryBigEndian };

struct PlyHeader {
  PlyFormat format = PlyFormat::kAscii;
  std::vector<PlyElement> elements;
};

PlyHeader ReadPlyHeader(Input& in) {
  std::string_view line;
  if (!in.NextLine(&line)) in.FailAtLine(1, "empty file (expected \"ply\")");
  if (Trim(line) != "ply") {
    in.FailAtLine(1, "expected \"ply\" as the first line, got " + Quote(line));
  }
  PlyHeader header;
  bool have_format = false;
  for (;;) {
    if (!in.NextLine(&line)) {
      in.FailAtLine(in.line(), "file ends in the header (no \"end_header\" line)");
    }
    const std::uint64_t n = in.line();
    std::string_view rest = line;
    std::string_view keyword;
    if (!NextToken(&rest, &keyword)) continue;  // tolerate blank header lines
    std::vector<std::string_view> args;
    for (std::string_view t; NextToken(&rest, &t);) args.push_back(t);
    if (keyword == "end_header") break;
    if (keyword == "comment" || keyword == "obj_info") continue;
    if (keyword == "format") {
      if (have_format) in.FailAtLine(n, "second \"format\" line");
      if (args.size() != 2) {
        in.FailAtLine(
            n, "expected \"format <ascii|binary_little_endian|binary_big_endian> 1.0\", got " +
                   Quote(line));
      }
      if (args[0] == "ascii") {
        header.format = PlyFormat::kAscii;
      } else if (args[0] == "binary_little_endian") {
        header.format = PlyFormat::kBinaryLittleEndian;
      } else if (args[0] == "binary_big_endian") {
        header.format = PlyFormat::kBinaryBigEndian;
      } else {
        in.FailAtLine(n, "unknown PLY format " + Quote(args[0]) +
                             " (expected ascii, binary_little_endian or binary_big_endian)");
      }
      if (args[1] != "1.0" && args[1] != "1") {
        in.FailAtLine(n, "unsupported PLY version " + Quote(args[1]) + " (expected 1.0)");
      }
      have_format = true;
    } else if (keyword == "element") {
      if (args.size() != 2)
        in.FailAtLine(n, "expected \"element <name> <count>\", got " + Quote(line));
      PlyElement element;
      element.name = std::string(args[0]);
      element.line = n;
      if (!ParseUInt64(args[1], &element.count)) {
        in.FailAtLine(n, "element " + Quote(args[0]) + ": count " + Quote(args[1]) +
                             " is not a non-negative integer");
      }
      header.elements.push_back(std::move(element));
    } else if (keyword == "property") {
      if (header.elements.empty()) in.FailAtLine(n, "\"property\" before any \"element\"");
      PlyElement& element = header.elements.back();
      PlyProp prop;
      std::string_view type_name;
      if (!args.empty() && args[0] == "list") {
        if (args.size() != 4) {
          in.FailAtLine(
              n, "expected \"property list <count type> <item type> <name>\", got " + Quote(line));
        }
        const auto count_type = ParsePlyType(args[1]);
        if (!count_type || !IsIntegerType(*count_type)) {
          in.FailAtLine(n, "list count type " + Quote(args[1]) + " is not an integer PLY type");
        }
        prop.is_list = true;
        prop.count_type = *count_type;
        type_name = args[2];
        prop.name = std::string(args[3]);
      } else {
        if (args.size() != 2)
          in.FailAtLine(n, "expected \"property <type> <name>\", got " + Quote(line));
        type_name = args[0];
        prop.name = std::string(args[1]);
      }
      const auto type = ParsePlyType(type_name);
      if (!type) {
        in.FailAtLine(n, "unknown PLY type " + Quote(type_name) +
                             " (expected char uchar short ushort int uint float double or "
                             "int8 uint8 int16 uint16 int32 uint32 float32 float64)");
      }
      prop.type = *type;
      for (const auto& other : element.props) {
        if (other.name == prop.name) {
          in.FailAtLine(
              n, "element " + Quote(element.name) + " has a second property " + Quote(prop.name));
        }
      }
      element.props.push_back(std::move(prop));
    } else {
      in.FailAtLine(n, "unknown header line " + Quote(line) +
                           " (expected format, comment, obj_info, element, property or "
                           "end_header; is \"end_header\" missing?)");
    }
  }
  if (!have_format) in.FailAtLine(in.line(), "the header has no \"format\" line");
  return header;
}

// Where x, y and z are in the vertex element.
struct XyzLayout {
  int index[3] = {-1, -1, -1};  // property indices
};

XyzLayout FindXyz(const Input& in, const PlyElement& vertex) {
  XyzLayout layout;
  static const char* const kAxes[3] = {"x", "y", "z"};
  for (int axis = 0; axis < 3; ++axis) {
    for (std::size_t i = 0; i < vertex.props.size(); ++i) {
      if (vertex.props[i].name == kAxes[axis]) layout.index[axis] = static_cast<int>(i);
    }
    if (layout.index[axis] < 0) {
      in.FailAtLine(vertex.line, "element \"vertex\" has no property \"" +
                                     std::string(kAxes[axis]) +
                                     "\" (its properties: " + vertex.PropertyNames() + ")");
    }
    if (vertex.props[layout.index[axis]].is_list) {
      in.FailAtLine(vertex.line,
                    "vertex property \"" + std::string(kAxes[axis]) + "\" is a list, not a scalar");
    }
  }
  return layout;
}

void CheckFinite(const Input& in, const Eigen::Vector3d& p, std::uint64_t vertex,
                 const std::string& where) {
  if (!p.allFinite()) {
    Fail(in.name(), where,
         "vertex " + std::to_string(vertex) + ": non-finite coordinate (" + Number(p.x()) + ", " +
             Number(p.y()) + ", " + Number(p.z()) + ")");
  }
}

// ---- ascii PLY

void SkipAsciiElement(Input& in, const PlyElement& element) {
  std::string_view line;
  for (std::uint64_t i = 0; i < element.count;) {
    if (!in.NextLine(&line)) {
      in.FailAtLine(in.line() + 1, "file ends in element " + Quote(element.name) + " after " +
                                       std::to_string(i) + " of " + std::to_string(element.count) +
                                       " entries");
    }
    if (!Trim(line).empty()) ++i;
  }
}

void ReadAsciiVertices(Input& in, const PlyElement& vertex, const XyzLayout& layout,
                       Points* points) {
  std::vector<int> role(vertex.props.size(), -1);
  for (int axis = 0; axis < 3; ++axis) role[layout.index[axis]] = axis;
  const bool has_lists = vertex.HasLists();
  auto fail_count = [&](std::uint64_t v, std::string_view line) {
    std::string what = "vertex " + std::to_string(v) + ": ";
    if (has_lists) {
      what += "the values do not match the properties (" + vertex.PropertyNames() + ")";
    } else {
      what += "expected " + std::to_string(vertex.props.size()) + " values (" +
              vertex.PropertyNames() + "), got " + std::to_string(CountTokens(line));
    }
    in.FailAtLine(in.line(), what + ": " + Quote(line));
  };
  std::string_view line;
  for (std::uint64_t v = 0; v < vertex.count;) {
    if (!in.NextLine(&line)) {
      in.FailAtLine(in.line() + 1, "file ends after " + std::to_string(v) + " of " +
                                       std::to_string(vertex.count) + " vertices");
    }
    if (Trim(line).empty()) continue;
    std::string_view rest = line;
    std::string_view token;
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < vertex.props.size(); ++i) {
      const PlyProp& prop = vertex.props[i];
      if (!NextToken(&rest, &token)) fail_count(v, line);
      double value = 0.0;
      if (!ParseNumberToken(token, &value)) {
        in.FailAtLine(in.line(), "vertex " + std::to_string(v) + ": property " + Quote(prop.name) +
                                     ": " + Quote(token) + " is not a number");
      }
      if (prop.is_list) {
        std::uint64_t count = 0;
        if (!ParseUInt64(token, &count)) {
          in.FailAtLine(in.line(), "vertex " + std::to_string(v) + ": list " + Quote(prop.name) +
                                       ": count " + Quote(token) +
                                       " is not a non-negative integer");
        }
        for (std::uint64_t k = 0; k < count; ++k) {
          if (!NextToken(&rest, &token)) fail_count(v, line);
        }
      } else if (role[i] >= 0) {
        p[role[i]] = value;
      }
    }
    if (NextToken(&rest, &token)) fail_count(v, line);
    CheckFinite(in, p, v, Where("line", in.line()));
    points->push_back(p);
    ++v;
  }
}

// ---- binary PLY

// Reads one list's count at data(); fails naming `what` when the input ends first.
std::uint64_t ReadListCount(Input& in, const PlyProp& prop, bool swap, const std::string& what) {
  const std::size_t size = PlyTypeSize(prop.count_type);
  const std::size_t avail = in.Fill(size);
  if (avail < size) {
    in.FailAtByte(in.offset() + avail, "truncated " + what + " (expected " +
                                           std::to_string(size - avail) + " more bytes)");
  }
  const double count = LoadScalar(in.data(), prop.count_type, swap);
  if (count < 0) {
    in.FailAtByte(in.offset(), what + ": list " + Quote(prop.name) + " has a negative count");
  }
  in.Consume(size);
  return static_cast<std::uint64_t>(count);
}

void SkipBytes(Input& in, std::uint64_t n, const std::string& what) {
  const std::uint64_t skipped = in.Skip(n);
  if (skipped < n) {
    in.FailAtByte(in.offset(), "truncated " + what + " (expected " + std::to_string(n - skipped) +
                                   " more bytes)");
  }
}

// Skips one instance of an element with list properties.
void SkipBinaryInstance(Input& in, const PlyElement& element, bool swap, const std::string& what) {
  for (const auto& prop : element.props) {
    const std::uint64_t size = PlyTypeSize(prop.type);
    if (!prop.is_list) {
      SkipBytes(in, size, what);
      continue;
    }
    const std::uint64_t count = ReadListCount(in, prop, swap, what);
    SkipBytes(in, count * size, what);  // count < 2^32 and size <= 8: no overflow
  }
}

void SkipBinaryElement(Input& in, const PlyElement& element, bool swap) {
  const std::string what = "element " + Quote(element.name);
  if (!element.HasLists()) {
    const std::uint64_t stride = element.Stride();
    if (stride != 0 && element.count > std::numeric_limits<std::uint64_t>::max() / stride) {
      in.FailAtLine(element.line,
                    what + ": count " + std::to_string(element.count) + " is too large");
    }
    SkipBytes(in, element.count * stride, what);
    return;
  }
  for (std::uint64_t i = 0; i < element.count; ++i) {
    SkipBinaryInstance(
        in, element, swap,
        what + " entry " + std::to_string(i) + " of " + std::to_string(element.count));
  }
}

std::string TruncatedVertex(std::uint64_t v, std::uint64_t count, std::uint64_t missing) {
  return "truncated vertex " + std::to_string(v) + " of " + std::to_string(count) + " (expected " +
         std::to_string(missing) + " more bytes)";
}

// Decodes n fixed-stride vertices whose x y z all have type T.
template <typename T>
void DecodeSameType(const char* p, std::size_t n, std::size_t stride, const std::size_t off[3],
                    bool swap, Eigen::Vector3d* out) {
  for (std::size_t i = 0; i < n; ++i, p += stride) {
    out[i] = Eigen::Vector3d(static_cast<double>(LoadAs<T>(p + off[0], swap)),
                             static_cast<double>(LoadAs<T>(p + off[1], swap)),
                             static_cast<double>(LoadAs<T>(p + off[2], swap)));
  }
}

void DecodeBlock(const char* p, std::size_t n, std::size_t stride, const std::size_t off[3],
                 const PlyType type[3], bool swap, Eigen::Vector3d* out) {
  if (type[0] == type[1] && type[1] == type[2]) {
    switch (type[0]) {
      case PlyType::kFloat32:
        return DecodeSameType<float>(p, n, stride, off, swap, out);
      case PlyType::kFloat64:
        return DecodeSameType<double>(p, n, stride, off, swap, out);
      default:
        break;
    }
  }
  for (std::size_t i = 0; i < n; ++i, p += stride) {
    out[i] = Eigen::Vector3d(LoadScalar(p + off[0], type[0], swap),
                             LoadScalar(p + off[1], type[1], swap),
                             LoadScalar(p + off[2], type[2], swap));
  }
}

// Every property a scalar: the vertex block is read in bulk, a buffer at a time.
void ReadFixedVertices(Input& in, const PlyElement& vertex, const XyzLayout& layout, bool swap,
                       Points* points) {
  const std::size_t stride = vertex.Stride();
  std::size_t off[3];
  PlyType type[3];
  for (int axis = 0; axis < 3; ++axis) {
    off[axis] = 0;
    for (int i = 0; i < layout.index[axis]; ++i) off[axis] += PlyTypeSize(vertex.props[i].type);
    type[axis] = vertex.props[layout.index[axis]].type;
  }
  const std::size_t batch = std::max<std::size_t>(1, kChunkBytes / stride);
  std::uint64_t v = 0;
  while (v < vertex.count) {
    const std::size_t avail = in.Fill(stride);
    if (avail < stride) {
      in.FailAtByte(in.offset() + avail, TruncatedVertex(v, vertex.count, stride - avail));
    }
    const std::size_t n = static_cast<std::size_t>(
        std::min<std::uint64_t>({avail / stride, vertex.count - v, batch}));
    const std::size_t first = points->size();
    points->resize(first + n);
    DecodeBlock(in.data(), n, stride, off, type, swap, points->data() + first);
    for (std::size_t i = 0; i < n; ++i) {
      if (!(*points)[first + i].allFinite()) {
        CheckFinite(in, (*points)[first + i], v + i, Where("byte", in.offset() + i * stride));
      }
    }
    in.Consume(n * stride);
    v += n;
  }
}

// Some vertex property is a list: each vertex is walked property by property.
void ReadVariableVertices(Input& in, const PlyElement& vertex, const XyzLayout& layout, bool swap,
                          Points* points) {
  std::vector<int> role(vertex.props.size(), -1);
  for (int axis = 0; axis < 3; ++axis) role[layout.index[axis]] = axis;
  for (std::uint64_t v = 0; v < vertex.count; ++v) {
    const std::uint64_t start = in.offset();
    const std::string what = "vertex " + std::to_string(v) + " of " + std::to_string(vertex.count);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    for (std::size_t i = 0; i < vertex.props.size(); ++i) {
      const PlyProp& prop = vertex.props[i];
      const std::size_t size = PlyTypeSize(prop.type);
      if (prop.is_list) {
        SkipBytes(in, ReadListCount(in, prop, swap, what) * size, what);
        continue;
      }
      const std::size_t avail = in.Fill(size);
      if (avail < size) {
        in.FailAtByte(in.offset() + avail, TruncatedVertex(v, vertex.count, size - avail));
      }
      if (role[i] >= 0) p[role[i]] = LoadScalar(in.data(), prop.type, swap);
      in.Consume(size);
    }
    CheckFinite(in, p, v, Where("byte", start));
    points->push_back(p);
  }
}

Points ReadPly(Input& in) {
  const PlyHeader header = ReadPlyHeader(in);
  const PlyElement* vertex = nullptr;
  for (const auto& element : header.elements) {
    if (element.name != "vertex") continue;
    if (vertex != nullptr) in.FailAtLine(element.line, "second \"vertex\" element");
    vertex = &element;
  }
  if (vertex == nullptr) in.FailAtLine(in.line(), "the header declares no \"vertex\" element");
  const XyzLayout layout = FindXyz(in, *vertex);
  if (vertex->count == 0) in.FailAtLine(vertex->line, "no points (element vertex 0)");
  if (vertex->count > kMaxPoints) {
    Fail(in.name(), Where("line", vertex->line), PointCountLimit(), ErrorCode::kResourceExhausted);
  }

  const bool ascii = header.format == PlyFormat::kAscii;
  const bool swap =
      !ascii && ((header.format == PlyFormat::kBinaryLittleEndian) != kHostLittleEndian);
  for (const auto& element : header.elements) {
    if (&element == vertex) break;
    if (ascii) {
      SkipAsciiElement(in, element);
    } else {
      SkipBinaryElement(in, element, swap);
    }
  }

  Points points;
  std::uint64_t min_bytes = 0;
  for (const auto& prop : vertex->props) min_bytes += ascii ? 2 : PlyTypeSize(prop.type);
  ReserveBounded(&points, vertex->count, min_bytes, in);
  if (ascii) {
    ReadAsciiVertices(in, *vertex, layout, &points);
  } else if (vertex->HasLists()) {
    ReadVariableVertices(in, *vertex, layout, swap, &points);
  } else {
    ReadFixedVertices(in, *vertex, layout, swap, &points);
  }

  // With nothing declared after the vertices, leftover data means the count is wrong.
  if (vertex == &header.elements.back()) {
    const std::string what = "data after the last of the " + std::to_string(vertex->count) +
                             " vertices the header declares";
    if (ascii) {
      std::string_view line;
      while (in.NextLine(&line)) {
        if (!Trim(line).empty()) in.FailAtLine(in.line(), what + ": " + Quote(line));
      }
    } else {
      std::uint64_t junk = 0;
      if (!in.OnlyWhitespaceLeft(&junk)) in.FailAtByte(junk, what);
    }
  }
  return points;
}

// ---------------------------------------------------------------------------------------------
// XYZ text

Points ReadXyz(Input& in) {
  Points points;
  std::optional<std::uint64_t> declared;  // a PTS count line
  std::uint64_t declared_line = 0;
  std::string_view line;
  std::uint64_t consumed_at_estimate = 0;
  while (in.NextLine(&line)) {
    if (const std::size_t hash = line.find('#'); hash != std::string_view::npos) {
      line = line.substr(0, hash);
    }
    line = Trim(line);
    if (line.empty() || line.substr(0, 2) == "//") continue;
    const char* p = line.data();
    const char* end = p + line.size();
    double xyz[3];
    int got = 0;
    for (; got < 3; ++got) {
      while (p != end && (IsSpace(*p) || *p == ',')) ++p;
      if (p == end) break;
      const char* next = ParseNumber(p, end, &xyz[got]);
      if (next == nullptr || (next != end && !IsSpace(*next) && *next != ',')) break;
      p = next;
    }
    if (got < 3) {
      std::uint64_t count = 0;
      if (points.empty() && !declared && CountTokens(line, true) == 1 &&
          ParseUInt64(line, &count)) {
        declared = count;
        declared_line = in.line();
        ReserveBounded(&points, count, 6, in);
        continue;
      }
      in.FailAtLine(in.line(), "expected 3 numbers (x y z), got " + Quote(line));
    }
    const Eigen::Vector3d point(xyz[0], xyz[1], xyz[2]);
    if (!point.allFinite()) {
      in.FailAtLine(in.line(), "point " + std::to_string(points.size()) +
                                   ": non-finite coordinate " + Quote(line));
    }
    if (points.size() == kMaxPoints) {
      Fail(in.name(), Where("line", in.line()), PointCountLimit(), ErrorCode::kResourceExhausted);
    }
    points.push_back(point);
    // Once some lines are in, reserve for the rest from their average length.
    if (points.size() == 4096 && !declared && consumed_at_estimate == 0) {
      consumed_at_estimate = in.offset();
      if (auto remaining = in.remaining()) {
        const double per_point = static_cast<double>(in.offset()) / 4096.0;
        points.reserve(points.size() + static_cast<std::size_t>(1.05 * *remaining / per_point) +
                       16);
      }
    }
  }
  if (declared && *declared != points.size()) {
    in.FailAtLine(declared_line, "the count line says " + std::to_string(*declared) +
                                     " points but the file has " + std::to_string(points.size()));
  }
  if (points.empty()) Fail(in.name(), "", "no points (no line with x y z)");
  return points;
}

// ---------------------------------------------------------------------------------------------
// OFF

// The Geomview keyword [ST][C][N][4][n]OFF.
struct OffKeyword {
  bool homogeneous = false;    // "4": x y z w
  bool has_dimension = false;  // "n": a dimension precedes the counts
};

std::optional<OffKeyword> ParseOffKeyword(std::string_view s) {
  OffKeyword k;
  if (s.substr(0, 2) == "ST") s.remove_prefix(2);
  if (s.substr(0, 1) == "C") s.remove_prefix(1);
  if (s.substr(0, 1) == "N") s.remove_prefix(1);
  if (s.substr(0, 1) == "4") {
    k.homogeneous = true;
    s.remove_prefix(1);
  }
  if (s.substr(0, 1) == "n") {
    k.has_dimension = true;
    s.remove_prefix(1);
  }
  if (s != "OFF") return std::nullopt;
  return k;
}

// Strips an OFF comment ('#' to the end of the line) and surrounding space.
std::string_view OffContent(std::string_view line) {
  if (const std::size_t hash = line.find('#'); hash != std::string_view::npos) {
    line = line.substr(0, hash);
  }
  return Trim(line);
}

Points ReadOff(Input& in) {
  std::string_view line;
  std::string_view rest;
  // The keyword is optional in Geomview's OFF; without it the counts come first.
  OffKeyword keyword;
  for (;;) {
    if (!in.NextLine(&line)) Fail(in.name(), "", "empty file (expected \"OFF\")");
    rest = OffContent(line);
    if (!rest.empty()) break;
  }
  std::string_view first;
  std::string_view after = rest;
  NextToken(&after, &first);
  if (first.size() >= 3 && first.substr(first.size() - 3) == "OFF") {
    const auto k = ParseOffKeyword(first);
    if (!k) in.FailAtLine(in.line(), "unknown OFF keyword " + Quote(first));
    keyword = *k;
    rest = after;
  }
  std::string_view second;
  std::string_view check = rest;
  if (NextToken(&check, &second) && second == "BINARY") {
    in.FailAtLine(in.line(), "binary OFF is not supported (expected ascii OFF)");
  }

  // Counts: [dimension] vertices faces [edges], on the keyword line or the next lines.
  const std::size_t needed = keyword.has_dimension ? 3 : 2;
  std::vector<std::uint64_t> counts;
  std::uint64_t count_line = in.line();
  for (;;) {
    std::string_view token;
    while (NextToken(&rest, &token)) {
      std::uint64_t value = 0;
      if (!ParseUInt64(token, &value)) {
        in.FailAtLine(in.line(), "expected the counts (vertices faces edges), got " + Quote(token));
      }
      counts.push_back(value);
    }
    if (counts.size() >= needed) break;
    if (!in.NextLine(&line)) {
      in.FailAtLine(in.line(), "file ends before the counts (vertices faces edges)");
    }
    count_line = in.line();
    rest = OffContent(line);
  }
  if (counts.size() > needed + 1) {
    in.FailAtLine(count_line, "expected the counts (vertices faces edges), got " +
                                  std::to_string(counts.size()) + " numbers");
  }
  std::size_t c = 0;
  if (keyword.has_dimension) {
    if (counts[c] != 3) {
      in.FailAtLine(count_line,
                    "dimension " + std::to_string(counts[c]) + " is not supported (expected 3)");
    }
    ++c;
  }
  const std::uint64_t vertex_count = counts[c];
  if (vertex_count == 0) in.FailAtLine(count_line, "no points (the vertex count is 0)");
  if (vertex_count > kMaxPoints) {
    Fail(in.name(), Where("line", count_line), PointCountLimit(), ErrorCode::kResourceExhausted);
  }

  const int columns = keyword.homogeneous ? 4 : 3;
  const std::string expected =
      keyword.homogeneous ? "expected 4 numbers (x y z w)" : "expected 3 numbers (x y z)";
  Points points;
  ReserveBounded(&points, vertex_count, 2 * columns, in);
  while (points.size() < vertex_count) {
    if (!in.NextLine(&line)) {
      in.FailAtLine(in.line() + 1, "file ends after " + std::to_string(points.size()) + " of " +
                                       std::to_string(vertex_count) + " vertices");
    }
    const std::string_view content = OffContent(line);
    if (content.empty()) continue;
    rest = content;
    double values[4] = {0, 0, 0, 1};
    std::string_view token;
    for (int i = 0; i < columns; ++i) {
      if (!NextToken(&rest, &token) || !ParseNumberToken(token, &values[i])) {
        in.FailAtLine(in.line(), "vertex " + std::to_string(points.size()) + ": " + expected +
                                     ", got " + Quote(content));
      }
    }
    Eigen::Vector3d p(values[0], values[1], values[2]);
    if (keyword.homogeneous) p /= values[3];
    CheckFinite(in, p, points.size(), Where("line", in.line()));
    points.push_back(p);
  }
  return points;
}

// ---------------------------------------------------------------------------------------------

std::string Extension(const std::string& name) {
  const std::size_t slash = name.find_last_of("/\\");
  const std::size_t dot = name.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return "";
  return Lower(std::string_view(name).substr(dot));
}

CloudFormat DetectFormat(Input& in) {
  std::string_view line;
  if (!in.PeekLine(&line)) Fail(in.name(), "", "empty file");
  const std::string_view trimmed = Trim(line);
  if (trimmed == "ply") return CloudFormat::kPly;
  std::string_view rest = trimmed;
  std::string_view first;
  if (NextToken(&rest, &first) && ParseOffKeyword(first)) return CloudFormat::kOff;
  const std::string ext = Extension(in.name());
  if (ext == ".ply") return CloudFormat::kPly;
  if (ext == ".off") return CloudFormat::kOff;
  if (ext == ".xyz" || ext == ".txt" || ext == ".pts" || ext == ".asc" || ext == ".csv") {
    return CloudFormat::kXyz;
  }
  // A name without a known extension (an upload, a pipe): numbers or comments mean XYZ.
  double value = 0.0;
  rest = trimmed;
  if (trimmed.empty() || trimmed.front() == '#' || trimmed.substr(0, 2) == "//" ||
      (NextToken(&rest, &first, true) && ParseNumberToken(first, &value))) {
    return CloudFormat::kXyz;
  }
  in.FailAtLine(1, "unknown format: the first line " + Quote(line) +
                       " is neither \"ply\" nor an OFF keyword, and the name does not end in "
                       ".ply, .off, .xyz, .txt, .pts, .asc or .csv");
}

// ---------------------------------------------------------------------------------------------
// Writing

const char* PlyTypeName(PlyProperty::Type t) {
  switch (t) {
    case PlyProperty::Type::kUChar:
      return "uchar";
    case PlyProperty::Type::kInt:
      return "int";
    case PlyProperty::Type::kUInt:
      return "uint";
    case PlyProperty::Type::kFloat:
      return "float";
    case PlyProperty::Type::kDouble:
      return "double";
  }
  return "?";
}

void ValidateForWrite(const std::string& name, const Points& points,
                      const std::vector<PlyProperty>& properties,
                      const std::vector<std::array<PointId, 3>>& faces,
                      const PlyWriteOptions& options) {
  auto fail = [&name](const std::string& what) { Fail(name, "", what); };
  if (points.size() > kMaxPoints) {
    Fail(name, "", PointCountLimit(), ErrorCode::kResourceExhausted);
  }
  const double float_max = std::numeric_limits<float>::max();
  for (std::size_t i = 0; i < points.size(); ++i) {
    if (!points[i].allFinite()) fail("point " + std::to_string(i) + ": non-finite coordinate");
    if (!options.double_coords && points[i].cwiseAbs().maxCoeff() > float_max) {
      fail("point " + std::to_string(i) + ": coordinate beyond float range (write double)");
    }
  }
  for (std::size_t k = 0; k < properties.size(); ++k) {
    const PlyProperty& prop = properties[k];
    const std::string label = "property " + std::to_string(k) + " " + Quote(prop.name);
    const bool bad_name =
        prop.name.empty() || std::any_of(prop.name.begin(), prop.name.end(), [](char c) {
          return static_cast<unsigned char>(c) <= 0x20 || static_cast<unsigned char>(c) >= 0x7f;
        });
    if (bad_name)
      fail(label + ": a PLY property name must be non-empty printable ASCII, no spaces");
    if (prop.name == "x" || prop.name == "y" || prop.name == "z")
      fail(label + ": reserved for coordinates");
    for (std::size_t j = 0; j < k; ++j) {
      if (properties[j].name == prop.name) fail(label + ": duplicate property name");
    }
    if (prop.values.size() != points.size()) {
      fail(label + ": " + std::to_string(prop.values.size()) + " values for " +
           std::to_string(points.size()) + " points");
    }
    double lo = 0.0;
    double hi = 0.0;
    switch (prop.type) {
      case PlyProperty::Type::kUChar:
        hi = 255.0;
        break;
      case PlyProperty::Type::kInt:
        lo = -2147483648.0;
        hi = 2147483647.0;
        break;
      case PlyProperty::Type::kUInt:
        hi = 4294967295.0;
        break;
      case PlyProperty::Type::kFloat:
      case PlyProperty::Type::kDouble:
        continue;
    }
    for (std::size_t i = 0; i < prop.values.size(); ++i) {
      const double v = prop.values[i];
      if (!(v >= lo && v <= hi && v == std::floor(v))) {
        fail(label + ": point " + std::to_string(i) + ": value " + Number(v) +
             " is not an integer in " + PlyTypeName(prop.type) + " range [" +
             std::to_string(static_cast<long long>(lo)) + ", " +
             std::to_string(static_cast<long long>(hi)) + "]");
      }
    }
  }
  if (!faces.empty() &&
      points.size() > static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max())) {
    Fail(name, "", "faces need point ids within int range", ErrorCode::kResourceExhausted);
  }
  for (std::size_t f = 0; f < faces.size(); ++f) {
    for (PointId id : faces[f]) {
      if (id >= points.size()) {
        fail("face " + std::to_string(f) + ": vertex index " + std::to_string(id) +
             " out of range (" + std::to_string(points.size()) + " points)");
      }
    }
  }
}

template <typename T>
void PutLittleEndian(std::string* out, T v) {
  char bytes[sizeof(T)];
  std::memcpy(bytes, &v, sizeof(T));
  if (!kHostLittleEndian) std::reverse(bytes, bytes + sizeof(T));
  out->append(bytes, sizeof(T));
}

template <typename T>
void PutText(std::string* out, T v) {
  char text[64];
  const auto result = std::to_chars(text, text + sizeof(text), v);
  out->append(text, result.ptr);
}

void PutValue(std::string* out, double v, PlyProperty::Type type, bool ascii) {
  switch (type) {
    case PlyProperty::Type::kUChar: {
      const auto u = static_cast<std::uint8_t>(v);
      return ascii ? PutText(out, static_cast<unsigned>(u)) : PutLittleEndian(out, u);
    }
    case PlyProperty::Type::kInt: {
      const auto i = static_cast<std::int32_t>(v);
      return ascii ? PutText(out, i) : PutLittleEndian(out, i);
    }
    case PlyProperty::Type::kUInt: {
      const auto u = static_cast<std::uint32_t>(v);
      return ascii ? PutText(out, u) : PutLittleEndian(out, u);
    }
    case PlyProperty::Type::kFloat: {
      const auto f = static_cast<float>(v);
      return ascii ? PutText(out, f) : PutLittleEndian(out, f);
    }
    case PlyProperty::Type::kDouble:
      return ascii ? PutText(out, v) : PutLittleEndian(out, v);
  }
}

void WriteUnchecked(std::ostream& out, const std::string& name, const Points& points,
                    const std::vector<PlyProperty>& properties,
                    const std::vector<std::array<PointId, 3>>& faces,
                    const PlyWriteOptions& options) {
  const char* coord_type = options.double_coords ? "double" : "float";
  std::string buf = "ply\nformat ";
  buf += options.ascii ? "ascii" : "binary_little_endian";
  buf += " 1.0\ncomment ptsil\nelement vertex " + std::to_string(points.size()) + "\n";
  for (const char* axis : {"x", "y", "z"})
    buf += std::string("property ") + coord_type + " " + axis + "\n";
  for (const auto& prop : properties) {
    buf += std::string("property ") + PlyTypeName(prop.type) + " " + prop.name + "\n";
  }
  if (!faces.empty()) {
    buf += "element face " + std::to_string(faces.size()) +
           "\nproperty list uchar int vertex_indices\n";
  }
  buf += "end_header\n";

  auto flush_if_full = [&](bool force) {
    if (buf.size() >= kChunkBytes || (force && !buf.empty())) {
      out.write(buf.data(), static_cast<std::streamsize>(buf.size()));
      buf.clear();
    }
  };
  const PlyProperty::Type coord =
      options.double_coords ? PlyProperty::Type::kDouble : PlyProperty::Type::kFloat;
  for (std::size_t i = 0; i < points.size() && out; ++i) {
    for (int axis = 0; axis < 3; ++axis) {
      if (options.ascii && axis > 0) buf += ' ';
      PutValue(&buf, points[i][axis], coord, options.ascii);
    }
    for (const auto& prop : properties) {
      if (options.ascii) buf += ' ';
      PutValue(&buf, prop.values[i], prop.type, options.ascii);
    }
    if (options.ascii) buf += '\n';
    flush_if_full(false);
  }
  for (std::size_t f = 0; f < faces.size() && out; ++f) {
    if (options.ascii) {
      buf += '3';
      for (PointId id : faces[f]) {
        buf += ' ';
        PutText(&buf, id);
      }
      buf += '\n';
    } else {
      buf += '\3';
      for (PointId id : faces[f]) PutLittleEndian(&buf, static_cast<std::int32_t>(id));
    }
    flush_if_full(false);
  }
  flush_if_full(true);
  out.flush();
  if (!out) Fail(name, "", "write failed", ErrorCode::kDataLoss);
}

}  // namespace

Points ReadPointCloud(std::istream& in, const std::string& name, CloudFormat format) {
  Input input(in, name);
  // A UTF-8 byte order mark, as some editors write in front of text files.
  if (input.Fill(3) >= 3 && std::memcmp(input.data(), "\xEF\xBB\xBF", 3) == 0) input.Consume(3);
  if (format == CloudFormat::kAuto) format = DetectFormat(input);
  switch (format) {
    case CloudFormat::kPly:
      return ReadPly(input);
    case CloudFormat::kOff:
      return ReadOff(input);
    case CloudFormat::kXyz:
    case CloudFormat::kAuto:
      break;
  }
  return ReadXyz(input);
}

Points ReadPointCloud(const std::string& path, CloudFormat format) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) {
    Fail(path, "", "cannot open file: it is a directory", ErrorCode::kNotFound);
  }
  std::ifstream in(path, std::ios::binary);
  if (!in)
    Fail(path, "", std::string("cannot open file: ") + std::strerror(errno), ErrorCode::kNotFound);
  return ReadPointCloud(in, path, format);
}

void WritePly(std::ostream& out, const std::string& name, const Points& points,
              const std::vector<PlyProperty>& properties,
              const std::vector<std::array<PointId, 3>>& faces, const PlyWriteOptions& options) {
  ValidateForWrite(name, points, properties, faces, options);
  WriteUnchecked(out, name, points, properties, faces, options);
}

void WritePly(const std::string& path, const Points& points,
              const std::vector<PlyProperty>& properties,
              const std::vector<std::array<PointId, 3>>& faces, const PlyWriteOptions& options) {
  ValidateForWrite(path, points, properties, faces, options);
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) {
    Fail(path, "", std::string("cannot create file: ") + std::strerror(errno),
         ErrorCode::kNotFound);
  }
  try {
    WriteUnchecked(out, path, points, properties, faces, options);
    out.close();
    if (!out) Fail(path, "", "write failed", ErrorCode::kDataLoss);
  } catch (const Error&) {
    out.close();
    std::error_code ec;
    std::filesystem::remove(path, ec);
    throw;
  }
}

void WritePly(const std::string& path, const Points& points,
              const std::vector<PlyProperty>& properties,
              const std::vector<std::array<PointId, 3>>& faces, bool double_coords) {
  PlyWriteOptions options;
  options.double_coords = double_coords;
  WritePly(path, points, properties, faces, options);
}

std::string ReadWholeFile(const std::string& path, const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  std::string contents;
  if (in) contents.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  if (!in || in.bad()) {
    throw Error(ErrorCode::kInvalidArgument,
                "cannot read " + what + " " + path + ": " + std::strerror(errno));
  }
  return contents;
}

}  // namespace ptsil
