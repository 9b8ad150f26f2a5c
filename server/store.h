#pragma once

// The shared snapshot store (ptsil-server --store DIR): one directory, in production a shared
// volume (NFSv4, CephFS, a ReadWriteMany claim), that several replicas use at once. Per dataset
// NAME it holds:
//   NAME.snap     the snapshot (core's crash-safe WriteSnapshot: points first, umbrellas once
//                 preprocessed);
//   NAME.info     the READY dataset's status (points, statistics, bounds, parameters), so any
//                 replica lists it without loading it;
//   NAME.lock     flocked by the one replica that ingests or preprocesses NAME: two replicas
//                 racing on one name cannot both hold it (the kernel, or the NFS lock manager,
//                 releases it when the holder dies, so a kill -9 never leaves it stale);
//   NAME.deleted  the tombstone a delete leaves: replicas holding NAME drop it, and a replica
//                 still preprocessing it does not store it.
// The store's own ptsil.lock is held shared by every replica, so a single server with --data-dir
// (which holds its lock exclusively) can never run on a store replicas use, nor the reverse.

#include <sys/types.h>

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace ptsil::server {

/// Which file a snapshot is: a delete and a new ingest of the same name give another one.
struct FileId {
  dev_t device = 0;
  ino_t inode = 0;
  off_t size = 0;
  long long mtime_ns = 0;
  bool operator==(const FileId& o) const {
    return device == o.device && inode == o.inode && size == o.size && mtime_ns == o.mtime_ns;
  }
  bool operator!=(const FileId& o) const { return !(*this == o); }
};

class Store {
 public:
  /// Creates `dir` if needed and takes its lock shared. Throws Error(kFailedPrecondition) if a
  /// --data-dir server holds it, Error(kInternal) if the directory or lock cannot be made.
  explicit Store(std::string dir);
  ~Store();
  Store(const Store&) = delete;
  Store& operator=(const Store&) = delete;

  const std::string& dir() const { return dir_; }
  std::string SnapshotPath(const std::string& name) const;

  /// A held NAME.lock; released when destroyed.
  class NameLock {
   public:
    explicit NameLock(int fd) : fd_(fd) {}
    ~NameLock();
    NameLock(const NameLock&) = delete;
    NameLock& operator=(const NameLock&) = delete;

   private:
    int fd_;
  };
  /// NAME.lock if no one (no other replica, no other call of this one) holds it, else null.
  /// Throws StatusError (FileError) if the lock file cannot be opened.
  std::unique_ptr<NameLock> TryLock(const std::string& name) const;

  /// The snapshot's identity, or nothing if there is none.
  std::optional<FileId> SnapshotId(const std::string& name) const;
  bool Tombstoned(const std::string& name) const;
  /// Creates NAME.deleted and syncs the directory. Throws StatusError (FileError).
  void WriteTombstone(const std::string& name) const;
  /// Removes NAME.snap, NAME.info and NAME.deleted (the caller holds NAME.lock): before a new
  /// ingest of the name, or after a delete. Throws StatusError (FileError).
  void RemoveSnapshot(const std::string& name, bool keep_tombstone) const;

  /// Writes NAME.info atomically (temporary file, fsync, rename, fsync of the directory).
  /// Throws StatusError (FileError).
  void WriteInfo(const std::string& name, const std::string& text) const;
  /// NAME.info's text, or nothing if it is missing or unreadable.
  std::optional<std::string> ReadInfo(const std::string& name) const;

  /// The names that have a snapshot and no tombstone, sorted.
  std::vector<std::string> Names() const;
  /// Removes temporary files (of snapshots and infos) whose dataset no replica holds locked:
  /// what a replica killed during a write left.
  void RemoveAbandonedTemporaries() const;

 private:
  std::string PathOf(const std::string& name, const char* suffix) const;
  void SyncDirectory() const;

  const std::string dir_;
  int lock_fd_ = -1;
};

}  // namespace ptsil::server
