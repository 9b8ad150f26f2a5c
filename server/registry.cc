#include "registry.h"

#include <fcntl.h>
#include <sys/file.h>
#include <sys/stat.h>
#include <unistd.h>
#ifdef __GLIBC__
#include <malloc.h>
#endif

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstring>
#include <filesystem>
#include <system_error>

#include <spdlog/spdlog.h>

#include "dataset_info.h"
#include "memory_budget.h"
#include "ptsil/error.h"
#include "ptsil/jet_smoothing.h"
#include "ptsil/knn.h"
#include "ptsil/snapshot.h"
#include "ptsil/synthetic.h"
#include "status.h"

namespace ptsil::server {
namespace {

namespace fs = std::filesystem;

constexpr char kSnapshotSuffix[] = ".snap";

double SecondsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

std::size_t ResidentBytes(const SilhouetteEngine& e) {
  return e.points().size() * sizeof(Eigen::Vector3d) + e.umbrellas().MemoryBytes() +
         e.IndexBytes() + e.feature_weights().size() * sizeof(float) +
         e.boundary_arcs().size() * sizeof(Arc);
}

// Serialises snapshot writes against deletes, so a deleted dataset's file never reappears.
std::mutex& PersistMutex() {
  static std::mutex mu;
  return mu;
}

// Opens and flocks <dir>/ptsil.lock, writing our pid into it; returns the descriptor. flock
// locks are released by the kernel when the process dies, so a kill -9 never leaves it stale.
int LockDataDir(const std::string& dir) {
  const std::string path = (fs::path(dir) / kLockFileName).string();
  // Read-only: a descriptor open for writing would keep the file system from being remounted
  // read-only. O_NOFOLLOW and O_NONBLOCK: a symlink or FIFO planted there cannot redirect or hang
  // us.
  const int fd =
      ::open(path.c_str(), O_RDONLY | O_CREAT | O_NOFOLLOW | O_NONBLOCK | O_CLOEXEC, 0600);
  if (fd < 0) {
    throw Error(ErrorCode::kInternal,
                "cannot open lock file " + path + ": " + std::strerror(errno));
  }
  struct stat st {};
  if (::fstat(fd, &st) != 0 || !S_ISREG(st.st_mode)) {
    ::close(fd);
    throw Error(ErrorCode::kInternal, "lock file " + path + " is not a regular file");
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    char pid[32] = {};
    const ssize_t n = ::pread(fd, pid, sizeof pid - 1, 0);
    ::close(fd);
    if (err == EWOULDBLOCK) {
      std::string holder = n > 0 ? std::string(pid, static_cast<std::size_t>(n)) : "";
      while (!holder.empty() && (holder.back() == '\n' || holder.back() == ' ')) holder.pop_back();
      throw Error(ErrorCode::kFailedPrecondition,
                  "data directory " + dir + " is in use by another ptsil-server" +
                      (holder.empty() ? "" : " (pid " + holder + ")") + ", which holds " + path +
                      "; stop it or choose another --data-dir");
    }
    throw Error(ErrorCode::kInternal, "cannot lock " + path + ": " + std::strerror(err));
  }
  const std::string pid = std::to_string(::getpid()) + "\n";
  const int out = ::open(path.c_str(), O_WRONLY | O_TRUNC | O_NOFOLLOW | O_CLOEXEC);
  if (out < 0 || ::write(out, pid.data(), pid.size()) < 0) {
    spdlog::warn("cannot write our pid into {}: {}", path, std::strerror(errno));
  }
  if (out >= 0) ::close(out);
  return fd;
}

}  // namespace

const char* StateName(DatasetState state) {
  switch (state) {
    case DatasetState::kIngesting:
      return "INGESTING";
    case DatasetState::kPreprocessing:
      return "PREPROCESSING";
    case DatasetState::kReady:
      return "READY";
    case DatasetState::kFailed:
      return "FAILED";
  }
  return "UNKNOWN";
}

Dataset::Dataset(std::string name, UmbrellaOptions options, bool builtin)
    : name_(std::move(name)), builtin_(builtin) {
  status_.options = options;
}

DatasetStatus Dataset::status() const {
  std::lock_guard<std::mutex> lock(mu_);
  return status_;
}

std::shared_ptr<const SilhouetteEngine> Dataset::engine() const {
  std::lock_guard<std::mutex> lock(mu_);
  return status_.state == DatasetState::kReady ? engine_ : nullptr;
}

int Dataset::AddListener(std::function<void()> f) {
  std::lock_guard<std::mutex> lock(mu_);
  listeners_.emplace(next_listener_, std::move(f));
  return next_listener_++;
}

void Dataset::RemoveListener(int id) {
  std::lock_guard<std::mutex> lock(mu_);
  listeners_.erase(id);
}

void Dataset::Update(const std::function<void(DatasetStatus&)>& change, bool notify) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    change(status_);
  }
  if (notify) Notify();
}

void Dataset::SetProgress(double progress) {
  bool notify = false;
  {
    std::lock_guard<std::mutex> lock(mu_);
    status_.progress = std::clamp(progress, 0.0, 1.0);
    if (status_.progress >= notified_progress_ + 0.01) {
      notified_progress_ = status_.progress;
      notify = true;
    }
  }
  if (notify) Notify();
}

void Dataset::SetReady(std::shared_ptr<const SilhouetteEngine> engine, const UmbrellaStats& stats,
                       double seconds) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    status_.stats = stats;
    status_.points = engine->points().size();
    status_.bounds = ComputeBounds(engine->points());
    status_.preprocess_seconds = seconds;
    status_.resident_bytes = ResidentBytes(*engine);
    status_.preprocess_bytes = 0;
    status_.progress = 1;
    status_.state = DatasetState::kReady;
    status_.loading = false;
    engine_ = std::move(engine);
  }
  Notify();
}

void Dataset::SetFailed(const std::string& reason) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    status_.state = DatasetState::kFailed;
    status_.loading = false;
    status_.failure_reason = reason;
    status_.resident_bytes = 0;
    status_.preprocess_bytes = 0;
    engine_.reset();
  }
  Notify();
}

void Dataset::Notify() {
  std::vector<std::function<void()>> listeners;
  {
    std::lock_guard<std::mutex> lock(mu_);
    for (const auto& [id, f] : listeners_) listeners.push_back(f);
  }
  for (const auto& f : listeners) f();
}

Registry::Registry(RegistryOptions options)
    : options_(std::move(options)), pool_(1), io_pool_(1), load_pool_(1) {
  if (!options_.store.empty()) {  // the replicas share the store; data_dir is not used
    store_ = std::make_unique<Store>(options_.store);
    return;
  }
  std::error_code ec;
  const bool created = fs::create_directories(options_.data_dir, ec);
  if (ec) {
    throw Error(ErrorCode::kInternal,
                "cannot create data directory " + options_.data_dir + ": " + ec.message());
  }
  if (created) {
    fs::permissions(options_.data_dir, fs::perms::owner_all, ec);  // snapshots are nobody else's
  } else {
    const fs::perms perms = fs::status(options_.data_dir, ec).permissions();
    if (!ec && (perms & (fs::perms::group_write | fs::perms::others_write)) != fs::perms::none) {
      spdlog::warn(
          "data directory {} is writable by group or others, who could replace its "
          "snapshots: chmod 700 {}",
          options_.data_dir, options_.data_dir);
    }
  }
  lock_fd_ = LockDataDir(options_.data_dir);
}

Registry::~Registry() { Shutdown(); }

void Registry::ValidateName(const std::string& name) {
  if (name.empty()) throw Error(ErrorCode::kInvalidArgument, "dataset name is empty");
  if (name.size() > 64) {
    throw Error(ErrorCode::kInvalidArgument,
                "dataset name has " + std::to_string(name.size()) + " characters, at most 64");
  }
  if (name[0] == '.') {
    throw Error(ErrorCode::kInvalidArgument, "dataset name '" + name + "' starts with '.'");
  }
  for (std::size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) {
      throw Error(ErrorCode::kInvalidArgument, "dataset name '" + name + "' has character " +
                                                   std::to_string(i) + " outside [A-Za-z0-9._-]");
    }
  }
}

std::string Registry::SnapshotPath(const std::string& name) const {
  if (store_) return store_->SnapshotPath(name);
  return (fs::path(options_.data_dir) / (name + kSnapshotSuffix)).string();
}

// WriteSnapshot's codes reach clients as they are (a full disk RESOURCE_EXHAUSTED, a read-only
// directory FAILED_PRECONDITION, ...), except a missing directory: the data dir is gone, which
// is UNAVAILABLE, not NOT_FOUND (that would name the dataset).
void Registry::WriteStored(const std::string& path, const Snapshot& snapshot) const {
  try {
    WriteSnapshot(path, snapshot);
  } catch (const Error& e) {
    if (e.code() != ErrorCode::kNotFound) throw;
    throw StatusError(grpc::StatusCode::UNAVAILABLE,
                      std::string(store_ ? "the store " : "the data directory ") +
                          (store_ ? store_->dir() : options_.data_dir) + " is gone: " + e.what());
  }
}

void Registry::Schedule(const std::shared_ptr<Dataset>& dataset, std::function<void()> job) {
  const bool queued = pool_.Submit([dataset, job = std::move(job)] {
    try {
      job();
    } catch (const std::exception& e) {
      spdlog::error("dataset {}: {}", dataset->name(), e.what());
      dataset->SetFailed(e.what());
    }
  });
  if (!queued) dataset->Update([](DatasetStatus& s) { s.suspended = true; });
}

void Registry::LoadStored() {
  if (store_) {
    store_->RemoveAbandonedTemporaries();
    spdlog::info("store {}: {} dataset(s), each loaded on its first request", store_->dir(),
                 store_->Names().size());
    return;
  }
  std::error_code ec;
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(options_.data_dir, ec)) {
    const fs::path path = entry.path();
    std::error_code type_ec;
    const bool regular = entry.symlink_status(type_ec).type() == fs::file_type::regular;
    if (IsSnapshotTempName(path.filename().string(), kSnapshotSuffix)) {
      // A write of ours that never reached its rename: the previous file (if any) is intact.
      if (!regular) {
        spdlog::warn("skipping {}: not a regular file", path.string());
        continue;
      }
      spdlog::warn("removing unfinished snapshot {}", path.string());
      fs::remove(path, type_ec);
      continue;
    }
    if (path.extension() != kSnapshotSuffix) continue;
    if (!regular) {
      // A FIFO would block the read, a symlink could point anywhere.
      spdlog::warn("skipping {}: not a regular file", path.string());
      continue;
    }
    const std::string name = path.stem().string();
    try {
      ValidateName(name);
    } catch (const Error& e) {
      spdlog::warn("ignoring {}: {}", path.string(), e.what());
      continue;
    }
    names.push_back(name);
  }
  if (ec) spdlog::error("cannot list {}: {}", options_.data_dir, ec.message());
  std::sort(names.begin(), names.end());
  for (const auto& name : names) {
    auto dataset = std::make_shared<Dataset>(name, UmbrellaOptions{}, false);
    dataset->Update([](DatasetStatus& s) { s.state = DatasetState::kPreprocessing; }, false);
    {
      std::lock_guard<std::mutex> lock(mu_);
      datasets_[name] = dataset;
    }
    Schedule(dataset, [this, dataset] { LoadOne(dataset); });
  }
  spdlog::info("{} stored dataset(s) found in {}", names.size(), options_.data_dir);
}

void Registry::LoadOne(const std::shared_ptr<Dataset>& dataset) {
  if (dataset->cancelled()) {
    dataset->Update([](DatasetStatus& s) { s.suspended = true; });
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  const std::string path = SnapshotPath(dataset->name());
  Snapshot s;
  try {
    s = ReadSnapshot(path);
    if (s.name != dataset->name()) {
      throw Error(ErrorCode::kDataLoss,
                  path + ": holds dataset '" + s.name + "', not '" + dataset->name() + "'");
    }
  } catch (const Error& e) {
    spdlog::error("dataset {} not served: {}", dataset->name(), e.what());
    if (e.code() == ErrorCode::kDataLoss) {  // before SetFailed: a watcher told FAILED must see it
      dataset->Update([](DatasetStatus& st) { st.data_loss = true; }, false);
    }
    dataset->SetFailed(std::string("stored snapshot unusable: ") + e.what());
    return;
  }
  dataset->Update([&](DatasetStatus& st) {
    st.options = s.options;
    st.points = s.points.size();
    st.bounds = ComputeBounds(s.points);
  });
  if (!s.has_umbrellas) {
    if (store_) {  // its ingest ended with its replica: preprocess it here, owning the name
      auto name_lock = store_->TryLock(dataset->name());
      std::lock_guard<std::mutex> lock(mu_);
      if (!name_lock) {
        auto it = datasets_.find(dataset->name());
        if (it != datasets_.end() && it->second == dataset) datasets_.erase(it);
        dataset->Update([](DatasetStatus& st) { st.deleted = true; }, false);
        throw Error(ErrorCode::kUnavailable,
                    "dataset '" + dataset->name() + "' is being preprocessed by another replica");
      }
      name_locks_[dataset->name()] = std::move(name_lock);
    }
    dataset->Update([](DatasetStatus& st) { st.loading = false; }, false);
    spdlog::info("dataset {}: stored before preprocessing ended; preprocessing again",
                 dataset->name());
    Preprocess(dataset, std::move(s.points), /*persist=*/true);
    return;
  }
  const UmbrellaStats stats = ComputeStats(s.umbrellas);
  SilhouetteOptions engine_options;
  engine_options.threads = options_.threads;
  if (!s.smoothed.empty()) s.points = std::move(s.smoothed);  // what the umbrellas were built on
  auto engine = std::make_shared<const SilhouetteEngine>(std::move(s.points),
                                                         std::move(s.umbrellas), engine_options);
  dataset->SetReady(std::move(engine), stats, s.preprocess_seconds);
  spdlog::info("dataset {}: loaded from {} in {:.2f} s ({} points)", dataset->name(), path,
               SecondsSince(t0), stats.points);
}

std::shared_ptr<Dataset> Registry::HeldFresh(const std::string& name) const {
  std::shared_ptr<Dataset> dataset;
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = datasets_.find(name);
    if (it == datasets_.end()) return nullptr;
    dataset = it->second;
    if (!store_ || dataset->builtin() || name_locks_.count(name)) return dataset;
  }
  const std::optional<FileId> id =
      store_->Tombstoned(name) ? std::nullopt : store_->SnapshotId(name);
  {
    std::lock_guard<std::mutex> lock(mu_);
    auto it = datasets_.find(name);
    if (it == datasets_.end() || it->second != dataset) return nullptr;
    if (name_locks_.count(name) || (id && dataset->store_id_ == id)) return dataset;
    datasets_.erase(it);
  }
  spdlog::info("dataset {}: {} in the store; dropped from memory", name,
               id ? "replaced" : "deleted");
  dataset->Cancel();
  dataset->Update([](DatasetStatus& s) { s.deleted = true; });
  return nullptr;
}

std::shared_ptr<Dataset> Registry::LoadFromStore(const std::string& name) {
  const std::optional<FileId> id =
      store_->Tombstoned(name) ? std::nullopt : store_->SnapshotId(name);
  if (!id) throw Error(ErrorCode::kNotFound, "dataset '" + name + "' not found");
  // A snapshot another replica is still writing (points only until preprocessed) is not ours.
  if (!store_->TryLock(name)) {
    throw StatusError(
        grpc::StatusCode::UNAVAILABLE,
        "dataset '" + name + "' is being ingested or preprocessed by another replica; retry");
  }
  // READY as the store says (GetDataset, WatchDataset and ListDatasets tell the truth about the
  // dataset), though its engine is not here yet: the calls that need it are UNAVAILABLE.
  auto dataset = StoredOnly(name);
  dataset->Update([](DatasetStatus& s) { s.loading = true; }, false);
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (shut_down_) throw StatusError(grpc::StatusCode::UNAVAILABLE, "server is shutting down");
    auto it = datasets_.find(name);
    if (it != datasets_.end()) return it->second;  // another call got here first
    dataset->store_id_ = id;
    datasets_[name] = dataset;
  }
  spdlog::info("dataset {}: loading from the store", name);
  if (!load_pool_.Submit([this, dataset] {
        try {
          LoadOne(dataset);
        } catch (const std::exception& e) {
          spdlog::error("dataset {}: {}", dataset->name(), e.what());
          dataset->SetFailed(e.what());
        }
      })) {
    dataset->SetFailed("server is shutting down");
  }
  return dataset;
}

std::shared_ptr<Dataset> Registry::StoredOnly(const std::string& name) const {
  auto dataset = std::make_shared<Dataset>(name, UmbrellaOptions{}, false);
  const std::optional<std::string> text = store_->ReadInfo(name);
  const std::optional<DatasetStatus> info = text ? DecodeDatasetInfo(*text) : std::nullopt;
  dataset->Update(
      [&](DatasetStatus& s) {
        if (info) {
          s = *info;
        } else {  // its replica has stored the points, not yet the umbrellas
          s.state = DatasetState::kPreprocessing;
        }
      },
      false);
  return dataset;
}

void Registry::SetStoreId(const std::shared_ptr<Dataset>& dataset) {
  const std::optional<FileId> id = store_->SnapshotId(dataset->name());
  std::lock_guard<std::mutex> lock(mu_);
  dataset->store_id_ = id;
}

void Registry::ReleaseName(const std::string& name) {
  if (!store_) return;
  std::lock_guard<std::mutex> persist(PersistMutex());
  std::lock_guard<std::mutex> lock(mu_);
  auto it = name_locks_.find(name);
  if (it == name_locks_.end()) return;
  if (store_->Tombstoned(name)) {  // deleted while we held it: what we stored goes too
    try {
      store_->RemoveSnapshot(name, /*keep_tombstone=*/true);
    } catch (const std::exception& e) {
      spdlog::error("dataset {}: {}", name, e.what());
    }
  }
  name_locks_.erase(it);
}

void Registry::AddDemo(std::size_t points) {
  std::shared_ptr<Dataset> dataset;
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (datasets_.count("demo")) {
      spdlog::info("a stored dataset named demo exists; not generating the built-in one");
      return;
    }
    dataset = std::make_shared<Dataset>("demo", UmbrellaOptions{}, true);
    dataset->Update([](DatasetStatus& s) { s.state = DatasetState::kPreprocessing; }, false);
    datasets_["demo"] = dataset;
  }
  Schedule(dataset, [this, dataset, points] { BuildDemo(dataset, points); });
}

void Registry::BuildDemo(const std::shared_ptr<Dataset>& dataset, std::size_t points) {
  SyntheticOptions o;
  o.n = points;
  o.seed = 1;
  SyntheticCloud cloud = MakeDemoSolid(o);
  spdlog::info("demo: generated {} points", cloud.points.size());
  Preprocess(dataset, std::move(cloud.points), /*persist=*/false);
}

std::shared_ptr<Dataset> Registry::BeginIngest(const std::string& name,
                                               const UmbrellaOptions& options) {
  ValidateName(name);
  ValidateOptions(options);
  // With a store the name is taken there: its lock for the whole ingest and preprocessing, then
  // its snapshot. A deleted dataset's leftovers (tombstone, snapshot) go once the lock is ours.
  std::unique_ptr<Store::NameLock> name_lock;
  if (store_ && !HeldFresh(name)) {
    name_lock = store_->TryLock(name);
    if (!name_lock) {
      throw StatusError(
          grpc::StatusCode::ALREADY_EXISTS,
          "dataset '" + name + "' is being ingested or deleted by another replica (retry later)");
    }
    if (store_->Tombstoned(name)) {
      store_->RemoveSnapshot(name, /*keep_tombstone=*/false);
    } else if (store_->SnapshotId(name)) {
      throw StatusError(grpc::StatusCode::ALREADY_EXISTS,
                        "dataset '" + name + "' already exists in the store (delete it first)");
    }
  }
  std::lock_guard<std::mutex> lock(mu_);
  if (shut_down_) throw StatusError(grpc::StatusCode::UNAVAILABLE, "server is shutting down");
  if (datasets_.count(name)) {
    throw StatusError(grpc::StatusCode::ALREADY_EXISTS,
                      "dataset '" + name + "' already exists (delete it first)");
  }
  if (datasets_.size() >= options_.max_datasets) {
    throw Error(ErrorCode::kResourceExhausted, "the server holds " +
                                                   std::to_string(datasets_.size()) +
                                                   " datasets, the limit (delete one first)");
  }
  auto dataset = std::make_shared<Dataset>(name, options, false);
  datasets_[name] = dataset;
  if (name_lock) name_locks_[name] = std::move(name_lock);
  return dataset;
}

void Registry::AbortIngest(const std::shared_ptr<Dataset>& dataset) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = datasets_.find(dataset->name());
  const bool ours = it == datasets_.end() || it->second == dataset;  // else a new upload's
  if (it != datasets_.end() && it->second == dataset) datasets_.erase(it);
  if (ours) name_locks_.erase(dataset->name());  // nothing of it was stored
  dataset->Cancel();
  dataset->Update([](DatasetStatus& s) { s.deleted = true; }, false);
}

void Registry::CommitIngest(const std::shared_ptr<Dataset>& dataset, Points points,
                            std::function<void(const grpc::Status&)> done) {
  const std::size_t n = points.size();
  const Bounds bounds = ComputeBounds(points);
  dataset->Update([&](DatasetStatus& s) {
    s.state = DatasetState::kPreprocessing;
    s.points = n;
    s.bounds = bounds;
    s.resident_bytes = n * sizeof(Eigen::Vector3d);
    s.preprocess_bytes = PreprocessReserve(n);  // checked by the upload (see MemoryBudget)
  });
  auto held = std::make_shared<Points>(std::move(points));
  auto job = [this, dataset, held, done] {
    const grpc::Status status = Guard([&] { PersistPoints(dataset, held.get()); });
    if (!status.ok()) {
      spdlog::error("dataset {}: upload not stored: {}", dataset->name(), status.error_message());
      AbortIngest(dataset);
      done(status);
      return;
    }
    done(grpc::Status::OK);
    Schedule(dataset, [this, dataset, held] { Preprocess(dataset, std::move(*held), true); });
  };
  if (!io_pool_.Submit(job)) {
    AbortIngest(dataset);
    done(grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down"));
  }
}

void Registry::PersistPoints(const std::shared_ptr<Dataset>& dataset, Points* points) {
  Snapshot s;
  s.name = dataset->name();
  s.options = dataset->status().options;
  s.points = std::move(*points);
  struct Restore {  // give the points back even if the write throws
    Snapshot& s;
    Points* points;
    ~Restore() { *points = std::move(s.points); }
  } restore{s, points};
  std::lock_guard<std::mutex> lock(PersistMutex());
  if (!Registered(dataset)) throw Error(ErrorCode::kCancelled, "upload cancelled");
  WriteStored(SnapshotPath(dataset->name()), s);
}

// `persist`: the points are already stored; store the umbrellas with them when done.
// Gives the heap that preprocessing freed (the kNN graph, the passes' stages, the index build's
// scratch: several times the dataset's resident size) back to the system; glibc keeps it
// otherwise, and the server's RSS would stay at its peak after every ingest.
struct ReturnFreedMemory {
  ~ReturnFreedMemory() {
#ifdef __GLIBC__
    malloc_trim(0);
#endif
  }
};

// With a store, the name is released when preprocessing ends, whichever way.
struct ReleaseNameAtExit {
  std::function<void()> release;
  ~ReleaseNameAtExit() { release(); }
};

void Registry::Preprocess(const std::shared_ptr<Dataset>& dataset, Points points, bool persist) {
  const ReturnFreedMemory trim_at_exit;
  const ReleaseNameAtExit release_at_exit{[this, dataset] { ReleaseName(dataset->name()); }};
  // Preprocessing's transient memory counts against the budget while it runs (an upload
  // reserved it already; stored datasets and the demo take it here), and is given back after.
  struct Reservation {
    const std::shared_ptr<Dataset>& dataset;
    ~Reservation() {
      dataset->Update([](DatasetStatus& s) { s.preprocess_bytes = 0; }, false);
    }
  } reservation{dataset};
  const std::size_t reserve = PreprocessReserve(points.size());
  dataset->Update([reserve](DatasetStatus& s) { s.preprocess_bytes = reserve; }, false);
  if (dataset->cancelled()) {
    if (Registered(dataset)) dataset->Update([](DatasetStatus& s) { s.suspended = true; });
    return;
  }
  if (options_.before_preprocess) options_.before_preprocess(dataset->name());
  const auto t0 = std::chrono::steady_clock::now();
  UmbrellaOptions options = dataset->status().options;
  options.threads = options_.threads;
  const std::string path = SnapshotPath(dataset->name());
  // Writes under the persist lock, and only while the dataset is alive (see Delete).
  // A failed write leaves the stored points, from which a restart preprocesses again, so the
  // dataset is still served now: the failure is logged, not made the dataset's.
  auto persist_now = [&](Snapshot& s) {
    std::lock_guard<std::mutex> lock(PersistMutex());
    if (store_ && store_->Tombstoned(dataset->name())) {  // deleted through another replica
      std::lock_guard<std::mutex> lock(mu_);
      auto it = datasets_.find(dataset->name());
      if (it != datasets_.end() && it->second == dataset) datasets_.erase(it);
    }
    if (!Registered(dataset)) throw Error(ErrorCode::kCancelled, "dataset deleted");
    try {
      WriteStored(path, s);
      if (store_) {
        DatasetStatus info = dataset->status();
        info.options = s.options;
        info.stats = ComputeStats(s.umbrellas);
        info.preprocess_seconds = s.preprocess_seconds;
        store_->WriteInfo(dataset->name(), EncodeDatasetInfo(info));
        SetStoreId(dataset);
      }
    } catch (const StatusError& e) {
      spdlog::error(
          "dataset {}: umbrellas not stored (served from memory; preprocessed again "
          "after a restart): {}",
          dataset->name(), e.what());
      if (store_) SetStoreId(dataset);  // the stored points are still this dataset's
    }
  };
  try {
    auto stage = [&](double from, double to) -> ProgressFn {
      return [&dataset, from, to](double f) {
        dataset->SetProgress(from + f * (to - from));
        return !dataset->cancelled();
      };
    };
    // Denoising first where the dataset asks for it (parameters.jet_smoothing): the umbrellas,
    // the index and the engine's positions are the smoothed points', the store keeps both. Its
    // rounds peak below the pass after them (no index build), and their one more position array
    // fits kPreprocessBytesPerPoint's margin.
    Points smoothed;
    const double smoothing = options.jet_smoothing > 0 ? 0.6 : 0.0;  // of the progress bar
    if (options.jet_smoothing > 0) {
      JetSmoothingOptions jo;
      jo.iterations = options.jet_smoothing;
      jo.threads = options_.threads;
      smoothed = JetSmooth(points, options, jo, stage(0.0, smoothing));
    }
    const Points& built_on = smoothed.empty() ? points : smoothed;
    const double knn_end = smoothing + 0.3 * (0.9 - smoothing) / 0.9;
    KnnOptions knn_options;
    knn_options.k = options.k;
    knn_options.threads = options_.threads;
    KnnGraph knn = ComputeKnn(built_on, knn_options, stage(smoothing, knn_end));
    Umbrellas umbrellas = BuildUmbrellas(built_on, knn, options, stage(knn_end, 0.9));
    knn = KnnGraph();
    if (dataset->cancelled()) throw Error(ErrorCode::kCancelled, "preprocessing cancelled");
    const UmbrellaStats stats = ComputeStats(umbrellas);
    const double umbrella_seconds = SecondsSince(t0);
    if (persist) {
      Snapshot s;
      s.name = dataset->name();
      s.options = options;
      s.points = std::move(points);
      s.has_umbrellas = true;
      s.umbrellas = std::move(umbrellas);
      s.smoothed = std::move(smoothed);
      s.preprocess_seconds = umbrella_seconds;
      persist_now(s);
      points = std::move(s.points);
      umbrellas = std::move(s.umbrellas);
      smoothed = std::move(s.smoothed);
      ReleaseName(dataset->name());  // stored: the store's copy now, before anyone sees READY
    }
    dataset->SetProgress(0.95);
    SilhouetteOptions engine_options;
    engine_options.threads = options_.threads;
    if (!smoothed.empty()) points = std::move(smoothed);
    auto engine = std::make_shared<const SilhouetteEngine>(std::move(points), std::move(umbrellas),
                                                           engine_options);
    const double seconds = SecondsSince(t0);
    dataset->SetReady(std::move(engine), stats, seconds);
    spdlog::info(
        "dataset {}: READY in {:.2f} s ({} points, {} umbrellas, {} boundary, {} "
        "multi-umbrella)",
        dataset->name(), seconds, stats.points, stats.umbrellas, stats.boundary,
        stats.multi_umbrella);
  } catch (const Error& e) {
    if (e.code() == ErrorCode::kCancelled) {
      if (Registered(dataset)) {  // shutdown: the stored points are preprocessed after a restart
        spdlog::info("dataset {}: preprocessing stopped by shutdown", dataset->name());
        dataset->Update([](DatasetStatus& s) { s.suspended = true; });
      } else {
        spdlog::info("dataset {}: preprocessing cancelled (deleted)", dataset->name());
        dataset->SetFailed("preprocessing cancelled: dataset deleted");
      }
      return;
    }
    spdlog::error("dataset {}: preprocessing failed: {}", dataset->name(), e.what());
    dataset->SetFailed(std::string("preprocessing failed: ") + e.what());
  }
}

std::shared_ptr<Dataset> Registry::Get(const std::string& name) const {
  if (store_) {
    try {
      ValidateName(name);  // names become file names in the store
    } catch (const Error&) {
      throw Error(ErrorCode::kNotFound, "dataset '" + name + "' not found");
    }
    if (auto held = HeldFresh(name)) return held;
    // The registry is a cache of the store here: loading into it changes no caller-visible state.
    return const_cast<Registry*>(this)->LoadFromStore(name);
  }
  std::lock_guard<std::mutex> lock(mu_);
  auto it = datasets_.find(name);
  if (it == datasets_.end()) {
    throw Error(ErrorCode::kNotFound, "dataset '" + name + "' not found");
  }
  return it->second;
}

std::vector<std::shared_ptr<Dataset>> Registry::Held() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<std::shared_ptr<Dataset>> out;
  for (const auto& [name, d] : datasets_) out.push_back(d);
  return out;
}

std::vector<std::shared_ptr<Dataset>> Registry::List() const {
  if (!store_) return Held();
  std::map<std::string, std::shared_ptr<Dataset>> all;
  for (const auto& name : store_->Names()) {
    auto held = HeldFresh(name);
    all[name] = held ? held : StoredOnly(name);
  }
  for (const auto& d : Held()) {  // the built-in demo, uploads not stored yet, and the stale
    if (all.count(d->name())) continue;
    if (auto held = HeldFresh(d->name())) all[d->name()] = held;
  }
  std::vector<std::shared_ptr<Dataset>> out;
  for (auto& [name, d] : all) out.push_back(std::move(d));
  return out;
}

std::uint64_t Registry::ResidentBytes() const {
  std::uint64_t sum = 0;
  for (const auto& d : Held()) {
    const DatasetStatus s = d->status();
    sum += s.resident_bytes + s.preprocess_bytes;
  }
  return sum;
}

// The tombstone first, so that every replica stops serving it even if the snapshot cannot be
// removed now (another replica holding the name removes it when it sees the tombstone).
void Registry::DeleteFromStore(const std::string& name) {
  try {
    ValidateName(name);
  } catch (const Error&) {
    throw Error(ErrorCode::kNotFound, "dataset '" + name + "' not found");
  }
  std::shared_ptr<Dataset> dataset = HeldFresh(name);
  if (dataset && dataset->builtin()) {
    std::lock_guard<std::mutex> lock(mu_);
    datasets_.erase(name);
  } else {
    if (!dataset && (store_->Tombstoned(name) || !store_->SnapshotId(name))) {
      throw Error(ErrorCode::kNotFound, "dataset '" + name + "' not found");
    }
    std::lock_guard<std::mutex> persist(PersistMutex());
    store_->WriteTombstone(name);
    if (auto name_lock = store_->TryLock(name)) store_->RemoveSnapshot(name, true);
    std::lock_guard<std::mutex> lock(mu_);
    auto it = datasets_.find(name);
    if (it != datasets_.end() && it->second == dataset) datasets_.erase(it);
  }
  if (dataset) {
    dataset->Cancel();
    dataset->Update([](DatasetStatus& s) { s.deleted = true; });
  }
  spdlog::info("dataset {}: deleted", name);
}

void Registry::Delete(const std::string& name) {
  if (store_) {
    DeleteFromStore(name);
    return;
  }
  std::shared_ptr<Dataset> dataset = Get(name);
  {
    // The file goes first and the dataset only once it is gone, so that a failed removal leaves
    // both as they were (and the dataset would not come back after a restart).
    std::lock_guard<std::mutex> persist(PersistMutex());
    if (!dataset->builtin()) {
      const std::string path = SnapshotPath(name);
      if (::unlink(path.c_str()) != 0 && errno != ENOENT) {
        throw FileError("cannot delete dataset '" + name + "': cannot remove", path, errno);
      }
      SyncDirectory();
    }
    std::lock_guard<std::mutex> lock(mu_);
    auto it = datasets_.find(name);
    if (it == datasets_.end() || it->second != dataset) {
      throw Error(ErrorCode::kNotFound, "dataset '" + name + "' not found");
    }
    datasets_.erase(it);
  }
  dataset->Cancel();
  dataset->Update([](DatasetStatus& s) { s.deleted = true; });
  spdlog::info("dataset {}: deleted", name);
}

// A removal is durable only once the directory is synced; failing that is logged, since the
// removal itself happened.
void Registry::SyncDirectory() const {
  const int fd = ::open(options_.data_dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (fd < 0 || ::fsync(fd) != 0) {
    spdlog::warn("cannot sync data directory {}: {}", options_.data_dir, std::strerror(errno));
  }
  if (fd >= 0) ::close(fd);
}

bool Registry::Registered(const std::shared_ptr<Dataset>& dataset) const {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = datasets_.find(dataset->name());
  return it != datasets_.end() && it->second == dataset;
}

void Registry::CancelPreprocessing() {
  std::vector<std::shared_ptr<Dataset>> all;
  {
    std::lock_guard<std::mutex> lock(mu_);
    shut_down_ = true;
    for (const auto& [name, d] : datasets_) all.push_back(d);
  }
  for (const auto& d : all) {
    if (d->status().state == DatasetState::kPreprocessing) d->Cancel();
  }
}

void Registry::Shutdown() {
  CancelPreprocessing();
  pool_.Stop();
  io_pool_.Stop();
  load_pool_.Stop();
  std::lock_guard<std::mutex> lock(mu_);
  if (lock_fd_ >= 0) ::close(lock_fd_);  // closing releases the flock
  lock_fd_ = -1;
}

}  // namespace ptsil::server
