#include "store.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>
#include <system_error>

#include <spdlog/spdlog.h>

#include "ptsil/error.h"
#include "ptsil/snapshot.h"
#include "registry.h"
#include "status.h"

namespace ptsil::server {
namespace {

namespace fs = std::filesystem;

constexpr char kSnap[] = ".snap";
constexpr char kInfo[] = ".info";
constexpr char kLock[] = ".lock";
constexpr char kTombstone[] = ".deleted";

std::string RandomTag() {
  std::random_device device;
  std::mt19937_64 gen((static_cast<std::uint64_t>(device()) << 32) ^ device());
  char tag[17];
  std::snprintf(tag, sizeof tag, "%016llx", static_cast<unsigned long long>(gen()));
  return tag;
}

bool WriteAll(int fd, const std::string& text) {
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(fd, text.data() + done, text.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) return false;
    done += static_cast<std::size_t>(n);
  }
  return true;
}

}  // namespace

Store::NameLock::~NameLock() {
  if (fd_ >= 0) ::close(fd_);  // closing releases the flock
}

Store::Store(std::string dir) : dir_(std::move(dir)) {
  std::error_code ec;
  if (fs::create_directories(dir_, ec)) fs::permissions(dir_, fs::perms::owner_all, ec);
  if (ec) throw Error(ErrorCode::kInternal, "cannot create store " + dir_ + ": " + ec.message());
  const std::string path = (fs::path(dir_) / kLockFileName).string();
  lock_fd_ = ::open(path.c_str(), O_RDONLY | O_CREAT | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC, 0600);
  if (lock_fd_ < 0) {
    throw Error(ErrorCode::kInternal,
                "cannot open lock file " + path + ": " + std::strerror(errno));
  }
  if (::flock(lock_fd_, LOCK_SH | LOCK_NB) != 0) {
    const int err = errno;
    ::close(lock_fd_);
    lock_fd_ = -1;
    if (err == EWOULDBLOCK) {
      throw Error(ErrorCode::kFailedPrecondition,
                  "store " + dir_ + " is a single server's --data-dir (it holds " + path +
                      " exclusively); stop it or choose another --store");
    }
    throw Error(ErrorCode::kInternal, "cannot lock " + path + ": " + std::strerror(err));
  }
}

Store::~Store() {
  if (lock_fd_ >= 0) ::close(lock_fd_);
}

std::string Store::PathOf(const std::string& name, const char* suffix) const {
  return (fs::path(dir_) / (name + suffix)).string();
}

std::string Store::SnapshotPath(const std::string& name) const { return PathOf(name, kSnap); }

std::unique_ptr<Store::NameLock> Store::TryLock(const std::string& name) const {
  const std::string path = PathOf(name, kLock);
  const int fd =
      ::open(path.c_str(), O_RDONLY | O_CREAT | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC, 0600);
  if (fd < 0) throw FileError("cannot lock dataset '" + name + "': cannot open", path, errno);
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(fd);
    if (err == EWOULDBLOCK) return nullptr;
    throw FileError("cannot lock dataset '" + name + "': cannot flock", path, err);
  }
  return std::make_unique<NameLock>(fd);
}

std::optional<FileId> Store::SnapshotId(const std::string& name) const {
  struct stat st {};
  if (::lstat(SnapshotPath(name).c_str(), &st) != 0 || !S_ISREG(st.st_mode)) return std::nullopt;
  FileId id;
  id.device = st.st_dev;
  id.inode = st.st_ino;
  id.size = st.st_size;
  id.mtime_ns = static_cast<long long>(st.st_mtim.tv_sec) * 1'000'000'000LL + st.st_mtim.tv_nsec;
  return id;
}

bool Store::Tombstoned(const std::string& name) const {
  struct stat st {};
  return ::lstat(PathOf(name, kTombstone).c_str(), &st) == 0;
}

void Store::WriteTombstone(const std::string& name) const {
  const std::string path = PathOf(name, kTombstone);
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) throw FileError("cannot delete dataset '" + name + "': cannot create", path, errno);
  const bool synced = ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  if (!synced) throw FileError("cannot delete dataset '" + name + "': cannot sync", path, err);
  SyncDirectory();
}

void Store::RemoveSnapshot(const std::string& name, bool keep_tombstone) const {
  for (const char* suffix : {kSnap, kInfo, kTombstone}) {
    if (keep_tombstone && suffix == kTombstone) continue;
    const std::string path = PathOf(name, suffix);
    if (::unlink(path.c_str()) != 0 && errno != ENOENT) {
      throw FileError("cannot remove dataset '" + name + "' from the store: cannot remove", path,
                      errno);
    }
  }
  SyncDirectory();
}

void Store::WriteInfo(const std::string& name, const std::string& text) const {
  const std::string path = PathOf(name, kInfo);
  const std::string temp = SnapshotTempPath(path, RandomTag());
  const int fd = ::open(temp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0600);
  if (fd < 0) throw FileError("cannot store dataset '" + name + "': cannot create", temp, errno);
  const bool ok = WriteAll(fd, text) && ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  if (!ok || ::rename(temp.c_str(), path.c_str()) != 0) {
    const int e = ok ? errno : err;
    ::unlink(temp.c_str());
    throw FileError("cannot store dataset '" + name + "': cannot write", path, e);
  }
  SyncDirectory();
}

std::optional<std::string> Store::ReadInfo(const std::string& name) const {
  const std::string path = PathOf(name, kInfo);
  struct stat st {};
  // Only a small regular file: a FIFO put there must not hang the call, nor a huge file fill it.
  if (::lstat(path.c_str(), &st) != 0 || !S_ISREG(st.st_mode) || st.st_size > (1 << 16)) {
    return std::nullopt;
  }
  std::ifstream in(path, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in && !in.eof()) return std::nullopt;
  return text.str();
}

std::vector<std::string> Store::Names() const {
  std::vector<std::string> names;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir_, ec)) {
    const fs::path path = entry.path();
    if (path.extension() != kSnap) continue;
    const std::string name = path.stem().string();
    try {
      Registry::ValidateName(name);
    } catch (const Error&) {
      continue;
    }
    if (!Tombstoned(name)) names.push_back(name);
  }
  if (ec) spdlog::error("cannot list store {}: {}", dir_, ec.message());
  std::sort(names.begin(), names.end());
  return names;
}

void Store::RemoveAbandonedTemporaries() const {
  std::error_code ec;
  std::vector<std::pair<fs::path, std::string>> temps;  // the file and its dataset's name
  for (const auto& entry : fs::directory_iterator(dir_, ec)) {
    const std::string file = entry.path().filename().string();
    for (const char* suffix : {kSnap, kInfo}) {
      if (IsSnapshotTempName(file, suffix)) {
        temps.emplace_back(entry.path(), file.substr(0, file.rfind(std::string(suffix) + ".")));
      }
    }
  }
  for (const auto& [temp, name] : temps) {
    std::error_code type_ec;
    if (fs::symlink_status(temp, type_ec).type() != fs::file_type::regular) continue;
    try {
      Registry::ValidateName(name);
      const auto lock = TryLock(name);
      if (!lock) continue;  // a replica is writing it now
      spdlog::warn("removing unfinished write {}", temp.string());
      fs::remove(temp, type_ec);
    } catch (const std::exception& e) {
      spdlog::warn("leaving {}: {}", temp.string(), e.what());
    }
  }
}

void Store::SyncDirectory() const {
  const int fd = ::open(dir_.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    spdlog::warn("cannot sync store {}: {}", dir_, std::strerror(errno));
  }
  if (fd >= 0) ::close(fd);
}

}  // namespace ptsil::server
