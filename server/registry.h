#pragma once

// The server's one registry of resident datasets: it owns them, runs their preprocessing on a
// worker pool, persists them under the data directory and hands out shared read-only handles.

#include <atomic>
#include <cstddef>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include <grpcpp/support/status.h>
#include "ptsil/cloud.h"
#include "ptsil/silhouette.h"
#include "ptsil/snapshot.h"
#include "ptsil/umbrella.h"
#include "store.h"
#include "worker_pool.h"

namespace ptsil::server {

enum class DatasetState { kIngesting, kPreprocessing, kReady, kFailed };

/// "INGESTING", "PREPROCESSING", "READY", "FAILED".
const char* StateName(DatasetState state);

/// A copy of a dataset's mutable state, taken under its lock.
struct DatasetStatus {
  DatasetState state = DatasetState::kIngesting;
  double progress = 0;         // [0, 1]
  std::string failure_reason;  // when kFailed
  bool deleted = false;        // removed from the registry
  bool suspended = false;      // preprocessing stopped by shutdown; resumes after a restart
  bool data_loss = false;      // FAILED because its stored snapshot is corrupt (DATA_LOSS)
  bool loading = false;        // being loaded from the store (UNAVAILABLE to callers meanwhile)
  UmbrellaOptions options;
  std::size_t points = 0;
  UmbrellaStats stats;  // filled when READY
  double preprocess_seconds = 0;
  std::size_t resident_bytes = 0;
  std::size_t preprocess_bytes = 0;  // transient memory held for preprocessing (PreprocessReserve)
  Bounds bounds;
};

/// One dataset. Its engine is immutable once READY and shared by every stream through
/// std::shared_ptr<const SilhouetteEngine>; the rest is guarded by the dataset's mutex.
class Dataset {
 public:
  Dataset(std::string name, UmbrellaOptions options, bool builtin);

  const std::string& name() const { return name_; }
  /// True for the built-in demo, which is generated at start and never persisted.
  bool builtin() const { return builtin_; }
  DatasetStatus status() const;
  /// The engine when READY, else null.
  std::shared_ptr<const SilhouetteEngine> engine() const;

  /// Registers f to be called (on some thread, without locks held) after every state change and
  /// every progress step of at least 1%; returns an id for RemoveListener.
  int AddListener(std::function<void()> f);
  void RemoveListener(int id);

  /// Asks running preprocessing to stop at its next progress report.
  void Cancel() { cancelled_ = true; }
  bool cancelled() const { return cancelled_; }

 private:
  friend class Registry;
  void Update(const std::function<void(DatasetStatus&)>& change, bool notify = true);
  void SetProgress(double progress);
  void SetReady(std::shared_ptr<const SilhouetteEngine> engine, const UmbrellaStats& stats,
                double seconds);
  void SetFailed(const std::string& reason);
  void Notify();

  const std::string name_;
  const bool builtin_;
  std::atomic<bool> cancelled_{false};
  mutable std::mutex mu_;
  DatasetStatus status_;
  double notified_progress_ = -1;
  std::shared_ptr<const SilhouetteEngine> engine_;
  int next_listener_ = 0;
  std::map<int, std::function<void()>> listeners_;
  std::optional<FileId> store_id_;  // the store's snapshot this copy is (guarded by Registry::mu_)
};

struct RegistryOptions {
  std::string data_dir = "./ptsil-data";  // snapshots live here, one <name>.snap per dataset
  /// The shared snapshot store (see store.h). When set, snapshots live there instead, data_dir
  /// is not used, and datasets load from it on their first request.
  std::string store;
  int threads = 0;                      // threads for preprocessing and index builds, 0 = all
  std::size_t max_points = 10'000'000;  // per dataset
  std::size_t max_datasets = 64;
  /// Test hook: runs on the preprocessing thread before a dataset's preprocessing starts
  /// (e.g. to hold a dataset in PREPROCESSING).
  std::function<void(const std::string& name)> before_preprocess;
};

/// Datasets by name. Thread-safe.
class Registry {
 public:
  /// Creates the data directory if needed and takes an exclusive lock on it (flock on
  /// <data_dir>/ptsil.lock, held until Shutdown). Throws Error(kFailedPrecondition) if another
  /// process holds the lock, Error(kInternal) if the directory or lock file cannot be made.
  explicit Registry(RegistryOptions options);
  /// Shutdown().
  ~Registry();
  Registry(const Registry&) = delete;
  Registry& operator=(const Registry&) = delete;

  /// Registers every regular file <name>.snap of the data directory and loads each on the
  /// preprocessing pool: with umbrellas it becomes READY without recomputing them; with points
  /// only it is preprocessed again; a corrupted file makes the dataset FAILED with the reason
  /// (never served, DATA_LOSS to callers). Removes the server's own unfinished writes
  /// (<name>.snap.tmp); anything else that is not a regular file is skipped with a warning.
  void LoadStored();
  /// Adds the built-in `demo` dataset (MakeDemoSolid with about `points` points), unless a stored
  /// dataset of that name was loaded.
  void AddDemo(std::size_t points);

  /// Reserves `name` for an upload (state INGESTING). Throws StatusError(ALREADY_EXISTS),
  /// Error(kInvalidArgument) for a bad name or options, Error(kResourceExhausted) when full.
  std::shared_ptr<Dataset> BeginIngest(const std::string& name, const UmbrellaOptions& options);
  /// Ends an upload: the dataset goes to PREPROCESSING, its points are written to disk (off the
  /// caller's thread), then `done` is called with OK once they are durable (or the error, after
  /// which the dataset is gone), and preprocessing is queued.
  void CommitIngest(const std::shared_ptr<Dataset>& dataset, Points points,
                    std::function<void(const grpc::Status&)> done);
  /// Drops a reserved upload that failed or was aborted; nothing is left behind.
  void AbortIngest(const std::shared_ptr<Dataset>& dataset);

  /// Throws Error(kNotFound) naming the dataset. With a store: a dataset this server does not
  /// hold but the store has READY is returned LOADING (status().loading) and loads in the
  /// background; one the store deleted or replaced is dropped first; one another replica is
  /// ingesting throws StatusError(UNAVAILABLE).
  std::shared_ptr<Dataset> Get(const std::string& name) const;
  /// Every dataset, sorted by name. With a store: also those it has and this server does not
  /// hold (READY with the status the store keeps, or PREPROCESSING while another replica
  /// preprocesses them); those are not registered here.
  std::vector<std::shared_ptr<Dataset>> List() const;
  /// The datasets this server holds in memory, sorted by name.
  std::vector<std::shared_ptr<Dataset>> Held() const;
  /// The bytes every dataset holds in memory (DatasetStatus::resident_bytes summed) plus what
  /// preprocessing reserves for its transient memory while it runs (preprocess_bytes).
  std::uint64_t ResidentBytes() const;
  /// Removes a dataset from disk, then from memory, cancelling its preprocessing. Throws
  /// kNotFound, or StatusError (see FileError) if its snapshot cannot be removed: the dataset is
  /// then kept as it was. May wait for a snapshot write of the same dataset to end.
  void Delete(const std::string& name);

  /// Refuses new uploads and cancels preprocessing that has not finished (it resumes from the
  /// stored points after a restart). Streams and READY datasets are unaffected.
  void CancelPreprocessing();
  /// CancelPreprocessing(), then lets queued jobs end, joins the pools and releases the data
  /// directory's lock. Idempotent.
  void Shutdown();

  const RegistryOptions& options() const { return options_; }
  std::size_t max_points() const { return options_.max_points; }

  /// Throws Error(kInvalidArgument) unless name matches [A-Za-z0-9._-]{1,64} and does not start
  /// with '.' (names are file names in the data directory).
  static void ValidateName(const std::string& name);

 private:
  std::string SnapshotPath(const std::string& name) const;
  void Preprocess(const std::shared_ptr<Dataset>& dataset, Points points, bool persist);
  void PersistPoints(const std::shared_ptr<Dataset>& dataset, Points* points);
  void LoadOne(const std::shared_ptr<Dataset>& dataset);
  // Store mode (see Get): the held dataset if it is still the store's, else null (dropping it).
  std::shared_ptr<Dataset> HeldFresh(const std::string& name) const;
  std::shared_ptr<Dataset> LoadFromStore(const std::string& name);
  // Releases NAME.lock if this server holds it, first removing the snapshot if it was deleted.
  void ReleaseName(const std::string& name);
  void DeleteFromStore(const std::string& name);
  std::shared_ptr<Dataset> StoredOnly(const std::string& name) const;
  void SetStoreId(const std::shared_ptr<Dataset>& dataset);
  void BuildDemo(const std::shared_ptr<Dataset>& dataset, std::size_t points);
  bool Registered(const std::shared_ptr<Dataset>& dataset) const;
  void Schedule(const std::shared_ptr<Dataset>& dataset, std::function<void()> job);
  void WriteStored(const std::string& path, const Snapshot& snapshot) const;
  void SyncDirectory() const;

  const RegistryOptions options_;
  std::unique_ptr<Store> store_;
  mutable std::mutex mu_;
  // Mutable: Get drops datasets the store deleted (see HeldFresh).
  mutable std::map<std::string, std::shared_ptr<Dataset>> datasets_;
  // The store's name locks this server holds: while it ingests and preprocesses the dataset.
  std::map<std::string, std::unique_ptr<Store::NameLock>> name_locks_;
  WorkerPool pool_;  // preprocessing: one job at a time; each job is itself parallel
  WorkerPool
      io_pool_;  // persisting uploads, so that acknowledging one never waits for preprocessing
  WorkerPool
      load_pool_;  // loading from the store, so that a failover never waits for preprocessing
  bool shut_down_ = false;
  int lock_fd_ = -1;  // the data directory's lock, see the constructor
};

/// The lock file's name inside the data directory.
inline constexpr char kLockFileName[] = "ptsil.lock";

}  // namespace ptsil::server
