#include "ptsil/snapshot.h"

#include <fcntl.h>
#include <sys/random.h>
#include <sys/stat.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <limits>
#include <type_traits>
#include <vector>

#include "ptsil/error.h"
#include "ptsil/sgs.h"

namespace ptsil {
namespace {

static_assert(sizeof(Eigen::Vector3d) == 24 && sizeof(Eigen::Vector3f) == 12,
              "points and normals are stored as packed arrays");

constexpr char kMagic[8] = {'P', 'T', 'S', 'I', 'L', 'S', 'N', 'P'};
constexpr std::size_t kHeaderSize = 40;

bool LittleEndianHost() {
  const std::uint16_t one = 1;
  unsigned char first;
  std::memcpy(&first, &one, 1);
  return first == 1;
}

// Table for the byte-at-a-time CRC-32C (reflected polynomial 0x82F63B78).
struct CrcTable {
  std::array<std::array<std::uint32_t, 256>, 8> t{};
  CrcTable() {
    for (std::uint32_t i = 0; i < 256; ++i) {
      std::uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0x82F63B78u & (0u - (c & 1u)));
      t[0][i] = c;
    }
    for (std::uint32_t i = 0; i < 256; ++i) {
      for (int s = 1; s < 8; ++s) t[s][i] = (t[s - 1][i] >> 8) ^ t[0][t[s - 1][i] & 0xFF];
    }
  }
};

std::uint32_t Crc32cSoftware(const unsigned char* p, std::size_t n, std::uint32_t c) {
  static const CrcTable table;
  const auto& t = table.t;
  while (n >= 8) {  // slicing-by-8
    std::uint64_t word;
    std::memcpy(&word, p, 8);
    word ^= c;
    c = t[7][word & 0xFF] ^ t[6][(word >> 8) & 0xFF] ^ t[5][(word >> 16) & 0xFF] ^
        t[4][(word >> 24) & 0xFF] ^ t[3][(word >> 32) & 0xFF] ^ t[2][(word >> 40) & 0xFF] ^
        t[1][(word >> 48) & 0xFF] ^ t[0][word >> 56];
    p += 8;
    n -= 8;
  }
  while (n--) c = (c >> 8) ^ t[0][(c ^ *p++) & 0xFF];
  return c;
}

#if defined(__x86_64__)
__attribute__((target("sse4.2"))) std::uint32_t Crc32cHardware(const unsigned char* p,
                                                               std::size_t n, std::uint32_t c) {
  std::uint64_t c64 = c;
  while (n >= 8) {
    std::uint64_t word;
    std::memcpy(&word, p, 8);
    c64 = __builtin_ia32_crc32di(c64, word);
    p += 8;
    n -= 8;
  }
  c = static_cast<std::uint32_t>(c64);
  while (n--) c = __builtin_ia32_crc32qi(c, *p++);
  return c;
}
#endif

std::string ErrnoText() { return std::strerror(errno); }

// "<what> <path>: <strerror>", with the code errno calls for; reads errno, so call it first.
Error FileError(const std::string& what, const std::string& path) {
  const int err = errno;
  return Error(ErrorCodeForErrno(err), what + " " + path + ": " + std::strerror(err));
}

// 16 hex digits from the kernel's random source (the clock if that fails).
std::string RandomTag() {
  std::uint64_t r = 0;
  if (::getrandom(&r, sizeof r, 0) != static_cast<ssize_t>(sizeof r)) {
    r = static_cast<std::uint64_t>(std::chrono::steady_clock::now().time_since_epoch().count());
  }
  char tag[17];
  std::snprintf(tag, sizeof tag, "%016llx", static_cast<unsigned long long>(r));
  return tag;
}

// Sequential writer that checksums the payload as it goes.
class Writer {
 public:
  Writer(int fd, const std::string& path) : fd_(fd), path_(path) {}

  void Raw(const void* data, std::size_t size) {
    const auto* p = static_cast<const char*>(data);
    std::size_t left = size;
    while (left > 0) {
      const ssize_t w = ::write(fd_, p, left);
      if (w < 0) {
        if (errno == EINTR) continue;
        throw FileError("cannot write", path_);
      }
      p += w;
      left -= static_cast<std::size_t>(w);
    }
  }
  void Payload(const void* data, std::size_t size) {
    crc_ = Crc32c(data, size, crc_);
    bytes_ += size;
    Raw(data, size);
  }
  template <typename T>
  void Value(T v) {
    static_assert(std::is_trivially_copyable<T>::value, "plain values only");
    Payload(&v, sizeof(T));
  }
  template <typename T>
  void Array(const std::vector<T>& v) {
    Value<std::uint64_t>(v.size());
    Payload(v.data(), v.size() * sizeof(T));
  }
  std::uint32_t crc() const { return crc_; }
  std::uint64_t bytes() const { return bytes_; }

 private:
  int fd_;
  const std::string& path_;
  std::uint32_t crc_ = 0;
  std::uint64_t bytes_ = 0;
};

struct Header {
  std::uint32_t version = 0;
  std::uint64_t payload_size = 0;
  std::uint32_t payload_crc = 0;
};

std::array<unsigned char, kHeaderSize> EncodeHeader(const Header& h) {
  std::array<unsigned char, kHeaderSize> b{};
  std::memcpy(b.data(), kMagic, 8);
  std::memcpy(b.data() + 8, &h.version, 4);
  // bytes 12..15: reserved flags (0)
  std::memcpy(b.data() + 16, &h.payload_size, 8);
  std::memcpy(b.data() + 24, &h.payload_crc, 4);
  // bytes 28..31 reserved (0); 32..35 header CRC over bytes 0..31; 36..39 reserved (0)
  const std::uint32_t header_crc = Crc32c(b.data(), 32);
  std::memcpy(b.data() + 32, &header_crc, 4);
  return b;
}

// Reads the payload in place from a file, bounded by the payload size the header announced, so
// that a corrupted count can never make us allocate more than the file holds.
class Reader {
 public:
  Reader(int fd, const std::string& path, std::uint64_t size) : fd_(fd), path_(path), left_(size) {}

  void Payload(void* data, std::size_t size, const char* what) {
    if (size > left_) Truncated(what);
    auto* p = static_cast<char*>(data);
    std::size_t want = size;
    while (want > 0) {
      const ssize_t r = ::read(fd_, p, want);
      if (r < 0) {
        if (errno == EINTR) continue;
        throw Error(ErrorCode::kDataLoss, "cannot read " + path_ + ": " + ErrnoText());
      }
      if (r == 0) Truncated(what);
      p += r;
      want -= static_cast<std::size_t>(r);
    }
    crc_ = Crc32c(data, size, crc_);
    left_ -= size;
    offset_ += size;
  }
  template <typename T>
  T Value(const char* what) {
    T v;
    Payload(&v, sizeof(T), what);
    return v;
  }
  template <typename T>
  void Array(std::vector<T>* v, const char* what) {
    const std::uint64_t count = Value<std::uint64_t>(what);
    if (count > left_ / sizeof(T)) {
      throw Error(ErrorCode::kDataLoss, path_ + ": " + what + " claims " + std::to_string(count) +
                                            " elements at payload byte " + std::to_string(offset_) +
                                            ", more than the file holds");
    }
    v->resize(count);
    Payload(v->data(), count * sizeof(T), what);
  }
  [[noreturn]] void Truncated(const char* what) const {
    throw Error(ErrorCode::kDataLoss,
                path_ + ": truncated in " + what + " at payload byte " + std::to_string(offset_));
  }
  std::uint32_t crc() const { return crc_; }
  std::uint64_t left() const { return left_; }

 private:
  int fd_;
  const std::string& path_;
  std::uint64_t left_;
  std::uint64_t offset_ = 0;
  std::uint32_t crc_ = 0;
};

[[noreturn]] void Inconsistent(const std::string& path, const std::string& what) {
  throw Error(ErrorCode::kDataLoss, path + ": inconsistent contents: " + what);
}

// Checks the invariants the engine relies on (the same ValidateUmbrellas the engine runs), so that
// a file that passes its checksum but was written wrongly still cannot make the server index out
// of bounds; a failure is the file's, hence DATA_LOSS.
void CheckUmbrellas(const std::string& path, std::size_t n, const Umbrellas& u) {
  if (u.flags.size() != n || u.normals.size() != n) {
    Inconsistent(path, "per-point umbrella arrays do not have one entry per point");
  }
  try {
    ValidateUmbrellas(u, n);
  } catch (const Error& e) {
    Inconsistent(path, e.what());
  }
}

void FsyncDirectoryOf(const std::string& path) {
  const std::size_t slash = path.find_last_of('/');
  const std::string dir =
      slash == std::string::npos ? "." : (slash == 0 ? "/" : path.substr(0, slash));
  const int fd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0) throw FileError("cannot open directory", dir);
  if (::fsync(fd) != 0) {
    const Error error = FileError("cannot fsync directory", dir);
    ::close(fd);
    throw error;
  }
  ::close(fd);
}

}  // namespace

std::string SnapshotTempPath(const std::string& path, const std::string& tag) {
  return path + "." + tag + ".tmp";
}

bool IsSnapshotTempName(const std::string& file_name, const std::string& suffix) {
  // NAME<suffix>.<16 lowercase hex digits>.tmp, NAME non-empty; or NAME<suffix>.tmp, the single
  // temporary name of earlier versions.
  auto ends_with = [&](const std::string& s, const std::string& end) {
    return s.size() >= end.size() && s.compare(s.size() - end.size(), end.size(), end) == 0;
  };
  if (!ends_with(file_name, ".tmp")) return false;
  const std::string stem = file_name.substr(0, file_name.size() - 4);
  if (ends_with(stem, suffix)) return stem.size() > suffix.size();
  if (stem.size() < 17 + suffix.size() + 1 || stem[stem.size() - 17] != '.') return false;
  for (std::size_t i = stem.size() - 16; i < stem.size(); ++i) {
    const char c = stem[i];
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return ends_with(stem.substr(0, stem.size() - 17), suffix);
}

std::uint32_t Crc32c(const void* data, std::size_t size, std::uint32_t crc) {
  const auto* p = static_cast<const unsigned char*>(data);
  std::uint32_t c = ~crc;
#if defined(__x86_64__)
  static const bool hardware = __builtin_cpu_supports("sse4.2");
  c = hardware ? Crc32cHardware(p, size, c) : Crc32cSoftware(p, size, c);
#else
  c = Crc32cSoftware(p, size, c);
#endif
  return ~c;
}

void WriteSnapshot(const std::string& path, const Snapshot& s) {
  if (!LittleEndianHost()) throw Error(ErrorCode::kInternal, "snapshots need a little-endian host");
  // A fresh name each time, created, never opened: a symlink or any other file planted there
  // fails the creation instead of redirecting the write; a name in use is never reused.
  std::string tmp;
  int fd = -1;
  for (int attempt = 0; attempt < 8 && fd < 0; ++attempt) {
    tmp = SnapshotTempPath(path, RandomTag());
    fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0644);
    if (fd < 0 && errno != EEXIST) break;
  }
  if (fd < 0) throw FileError("cannot create", tmp);
  try {
    Writer w(fd, tmp);
    w.Raw(std::array<unsigned char, kHeaderSize>{}.data(), kHeaderSize);  // placeholder
    w.Value<std::uint64_t>(s.name.size());
    w.Payload(s.name.data(), s.name.size());
    w.Value<std::int32_t>(s.options.k);
    w.Value<double>(s.options.omega);
    w.Value<double>(s.options.omega_t);
    w.Value<double>(s.options.phi);
    w.Value<double>(s.options.gamma);
    w.Value<std::int32_t>(s.options.jet_smoothing);
    w.Value<double>(s.preprocess_seconds);
    w.Array(s.points);
    w.Value<std::uint8_t>(s.has_umbrellas ? 1 : 0);
    if (s.has_umbrellas) {
      const Umbrellas& u = s.umbrellas;
      w.Array(u.first_umbrella);
      w.Array(u.umbrella_count);
      w.Array(u.flags);
      w.Array(u.normals);
      w.Array(u.ring_begin);
      w.Array(u.owner);
      w.Array(u.ring);
      w.Array(u.open);
      w.Array(s.smoothed);
    }
    Header h;
    h.version = kSnapshotVersion;
    h.payload_size = w.bytes();
    h.payload_crc = w.crc();
    const auto header = EncodeHeader(h);
    const ssize_t wrote = ::pwrite(fd, header.data(), kHeaderSize, 0);
    if (wrote != static_cast<ssize_t>(kHeaderSize)) {
      if (wrote >= 0) errno = ENOSPC;  // a short write of 40 bytes: the disk is full
      throw FileError("cannot write the header of", tmp);
    }
    if (::fsync(fd) != 0) throw FileError("cannot fsync", tmp);
  } catch (...) {
    ::close(fd);
    ::unlink(tmp.c_str());
    throw;
  }
  if (::close(fd) != 0) {
    const Error error = FileError("cannot close", tmp);
    ::unlink(tmp.c_str());
    throw error;
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    const Error error = FileError("cannot rename " + tmp + " to", path);
    ::unlink(tmp.c_str());
    throw error;
  }
  FsyncDirectoryOf(path);
}

Snapshot ReadSnapshot(const std::string& path) {
  if (!LittleEndianHost()) throw Error(ErrorCode::kInternal, "snapshots need a little-endian host");
  // O_NONBLOCK: opening a FIFO planted under the name must not wait for a writer.
  const int fd = ::open(path.c_str(), O_RDONLY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const ErrorCode code = errno == ENOENT ? ErrorCode::kNotFound : ErrorCode::kDataLoss;
    throw Error(code, "cannot open " + path + ": " + ErrnoText());
  }
  struct Closer {
    int fd;
    ~Closer() { ::close(fd); }
  } closer{fd};

  struct stat st {};
  if (::fstat(fd, &st) != 0) throw Error(ErrorCode::kDataLoss, "cannot stat " + path);
  if (!S_ISREG(st.st_mode)) throw Error(ErrorCode::kDataLoss, path + ": not a regular file");
  std::array<unsigned char, kHeaderSize> hb{};
  std::size_t got = 0;
  while (got < kHeaderSize) {
    const ssize_t r = ::read(fd, hb.data() + got, kHeaderSize - got);
    if (r < 0 && errno == EINTR) continue;
    if (r <= 0) {
      throw Error(ErrorCode::kDataLoss, path + ": truncated header (" + std::to_string(got) +
                                            " of " + std::to_string(kHeaderSize) + " bytes)");
    }
    got += static_cast<std::size_t>(r);
  }
  if (std::memcmp(hb.data(), kMagic, 8) != 0) {
    throw Error(ErrorCode::kDataLoss, path + ": not a ptsil snapshot (bad magic at byte 0)");
  }
  std::uint32_t header_crc;
  std::memcpy(&header_crc, hb.data() + 32, 4);
  const bool reserved_zero = hb[36] == 0 && hb[37] == 0 && hb[38] == 0 && hb[39] == 0;
  if (Crc32c(hb.data(), 32) != header_crc || !reserved_zero) {
    throw Error(ErrorCode::kDataLoss, path + ": header checksum mismatch");
  }
  Header h;
  std::memcpy(&h.version, hb.data() + 8, 4);
  std::memcpy(&h.payload_size, hb.data() + 16, 8);
  std::memcpy(&h.payload_crc, hb.data() + 24, 4);
  if (h.version != kSnapshotVersion && h.version != 1) {
    throw Error(ErrorCode::kDataLoss, path + ": unsupported snapshot version " +
                                          std::to_string(h.version) + " (this build reads " +
                                          std::to_string(kSnapshotVersion) + ")");
  }
  const std::uint64_t file_size = static_cast<std::uint64_t>(st.st_size);
  if (file_size != kHeaderSize + h.payload_size) {
    throw Error(ErrorCode::kDataLoss,
                path + ": size " + std::to_string(file_size) + " bytes, header announces " +
                    std::to_string(kHeaderSize + h.payload_size) + " (truncated or trailing data)");
  }

  Snapshot s;
  Reader r(fd, path, h.payload_size);
  const auto name_size = r.Value<std::uint64_t>("name length");
  if (name_size > 4096) Inconsistent(path, "name length " + std::to_string(name_size));
  s.name.resize(name_size);
  r.Payload(s.name.data(), name_size, "name");
  s.options.k = r.Value<std::int32_t>("options.k");
  s.options.omega = r.Value<double>("options.omega");
  s.options.omega_t = r.Value<double>("options.omega_t");
  s.options.phi = r.Value<double>("options.phi");
  s.options.gamma = r.Value<double>("options.gamma");
  if (h.version >= 2) s.options.jet_smoothing = r.Value<std::int32_t>("options.jet_smoothing");
  s.options.threads = 0;
  s.preprocess_seconds = r.Value<double>("preprocess_seconds");
  r.Array(&s.points, "points");
  const auto has = r.Value<std::uint8_t>("has_umbrellas");
  if (has > 1) Inconsistent(path, "has_umbrellas flag " + std::to_string(has));
  s.has_umbrellas = has == 1;
  if (s.has_umbrellas) {
    Umbrellas& u = s.umbrellas;
    r.Array(&u.first_umbrella, "first_umbrella");
    r.Array(&u.umbrella_count, "umbrella_count");
    r.Array(&u.flags, "flags");
    r.Array(&u.normals, "normals");
    r.Array(&u.ring_begin, "ring_begin");
    r.Array(&u.owner, "owner");
    r.Array(&u.ring, "ring");
    r.Array(&u.open, "open");
    if (h.version >= 2) r.Array(&s.smoothed, "smoothed");
  }
  if (r.left() != 0) {
    throw Error(ErrorCode::kDataLoss,
                path + ": " + std::to_string(r.left()) + " unexpected bytes after the payload");
  }
  if (r.crc() != h.payload_crc) {
    throw Error(ErrorCode::kDataLoss, path + ": payload checksum mismatch (the file is corrupted)");
  }
  // The checksum passed; still verify what the engine indexes with.
  for (std::size_t i = 0; i < s.points.size(); ++i) {
    if (!s.points[i].allFinite())
      Inconsistent(path, "point " + std::to_string(i) + " is not finite");
  }
  if (s.points.size() > std::numeric_limits<PointId>::max()) Inconsistent(path, "too many points");
  if (s.has_umbrellas) CheckUmbrellas(path, s.points.size(), s.umbrellas);
  if (s.options.jet_smoothing < 0 || s.options.jet_smoothing > kMaxJetSmoothing)
    Inconsistent(path, "jet_smoothing " + std::to_string(s.options.jet_smoothing));
  const bool want_smoothed = s.has_umbrellas && s.options.jet_smoothing > 0;
  if (s.smoothed.size() != (want_smoothed ? s.points.size() : 0))
    Inconsistent(path, std::to_string(s.smoothed.size()) + " smoothed positions for " +
                           std::to_string(s.points.size()) + " points");
  for (std::size_t i = 0; i < s.smoothed.size(); ++i) {
    if (!s.smoothed[i].allFinite())
      Inconsistent(path, "smoothed position " + std::to_string(i) + " is not finite");
  }
  return s;
}

}  // namespace ptsil
