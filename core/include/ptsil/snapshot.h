#pragma once

// A dataset's durable form: a versioned, checksummed binary file holding the points, the umbrella
// parameters and (once preprocessed) the umbrellas, so a restarted server serves it again without
// re-upload and without recomputing umbrellas.

#include <cstdint>
#include <string>

#include "ptsil/cloud.h"
#include "ptsil/umbrella.h"

namespace ptsil {

/// Everything stored for one dataset.
struct Snapshot {
  std::string name;               // the dataset's name (its id)
  UmbrellaOptions options;        // the parameters the umbrellas were (or will be) built with;
                                  // `threads` is not stored and reads back as 0
  Points points;                  // in input order
  bool has_umbrellas = false;     // false: stored right after upload, preprocessing not done
  Umbrellas umbrellas;            // valid when has_umbrellas
  Points smoothed;                // with umbrellas and options.jet_smoothing > 0: the positions
                                  // the umbrellas were built on (JetSmooth's), else empty
  double preprocess_seconds = 0;  // wall time the preprocessing took, for statistics
};

/// Current on-disk format version: 2 adds options.jet_smoothing and the smoothed positions.
/// Version 1 files are read too (as jet_smoothing 0); files of other versions are rejected.
constexpr std::uint32_t kSnapshotVersion = 2;

/// Writes `snapshot` to `path` atomically: to a temporary file of a fresh name
/// (SnapshotTempPath with 16 random hex digits) created with O_CREAT|O_EXCL|O_NOFOLLOW, fsync,
/// rename over `path`, fsync the directory; a crash leaves either the old file or the new one
/// (and perhaps the temporary file). Layout: a 40-byte header (magic "PTSILSNP", version, payload
/// size, CRC-32C of the payload, CRC-32C of the header), then the payload: little-endian fields
/// and arrays, each array preceded by its element count. A failed system call throws
/// Error(ErrorCodeForErrno(errno)) naming the file and the reason: kNotFound if the directory does
/// not exist, kResourceExhausted for a full disk, kFailedPrecondition for a read-only or forbidden
/// directory, kUnavailable for I/O errors; the temporary file is removed.
void WriteSnapshot(const std::string& path, const Snapshot& snapshot);

/// The temporary name WriteSnapshot uses for `path`: "<path>.<tag>.tmp".
std::string SnapshotTempPath(const std::string& path, const std::string& tag);

/// Whether `file_name` (no directory) is a temporary file WriteSnapshot makes for a file ending
/// in `suffix` (e.g. ".snap"): NAME<suffix>.<16 hex digits>.tmp, or NAME<suffix>.tmp as earlier
/// versions named it.
bool IsSnapshotTempName(const std::string& file_name, const std::string& suffix);

/// Reads and verifies a snapshot. Throws Error(kNotFound) for a missing file and Error(kDataLoss)
/// for a bad magic, an unsupported version, a truncated file, a checksum mismatch or contents that
/// are inconsistent (array sizes, ids out of range); the message names the file and what failed.
Snapshot ReadSnapshot(const std::string& path);

/// CRC-32C (Castagnoli) of `size` bytes, continuing from `crc` (0 to start).
std::uint32_t Crc32c(const void* data, std::size_t size, std::uint32_t crc = 0);

}  // namespace ptsil
