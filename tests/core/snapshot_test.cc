#include "ptsil/snapshot.h"

#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "ptsil/error.h"

namespace ptsil {
namespace {

std::string TempPath(const std::string& leaf) {
  return ::testing::TempDir() + "/snapshot_test_" + std::to_string(::getpid()) + "_" + leaf;
}

std::vector<char> ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::vector<char>(std::istreambuf_iterator<char>(in), {});
}

void WriteBytes(const std::string& path, const std::vector<char>& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}

// The temporary files of WriteSnapshot(path) present beside it (its fresh names).
std::vector<std::string> TempFilesBeside(const std::string& path) {
  namespace fs = std::filesystem;
  const fs::path p(path);
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(p.parent_path())) {
    const std::string name = e.path().filename().string();
    if (name.rfind(p.filename().string() + ".", 0) == 0 && IsSnapshotTempName(name, ".snap") &&
        name != p.filename().string() + ".tmp") {
      found.push_back(name);
    }
  }
  return found;
}

// A square pyramid: apex 4 over the base 0..3. The apex has one complete umbrella over the base;
// base point 0 has a partial umbrella (two faces and an open slot) and a second one-face umbrella,
// so both multi-umbrella storage and open slots are exercised.
Snapshot MakePyramid() {
  Snapshot s;
  s.name = "pyramid";
  s.options.k = 7;
  s.options.omega = 0.4;
  s.options.omega_t = 0.05;
  s.options.phi = 2.5;
  s.options.gamma = 2.25;
  s.preprocess_seconds = 1.5;
  s.points = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0.5, 0.5, 1}};
  s.has_umbrellas = true;
  Umbrellas& u = s.umbrellas;
  u.first_umbrella = {1, 0, 0, 0, 0};
  u.umbrella_count = {2, 0, 0, 0, 1};
  u.flags = {kTrusted | kMultiUmbrella | kBoundary, 0, 0, 0, kTrusted};
  u.normals = {{0, 0, 1}, {0, 0, 0}, {0, 0, 0}, {0, 0, 0}, {0, 0, 1}};
  // Umbrella 0: apex ring 0 1 2 3 (complete); umbrella 1: point 0 ring 1 4 3 (last slot open);
  // umbrella 2: point 0 ring 1 2 (one face, second slot open).
  u.owner = {4, 0, 0};
  u.ring_begin = {0, 4, 7, 9};
  u.ring = {0, 1, 2, 3, 1, 4, 3, 1, 2};
  u.open = {0, 0, 0, 0, 0, 0, 1, 0, 1};
  return s;
}

void ExpectEqual(const Snapshot& a, const Snapshot& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.options.k, b.options.k);
  EXPECT_EQ(a.options.omega, b.options.omega);
  EXPECT_EQ(a.options.omega_t, b.options.omega_t);
  EXPECT_EQ(a.options.phi, b.options.phi);
  EXPECT_EQ(a.options.gamma, b.options.gamma);
  EXPECT_EQ(a.options.jet_smoothing, b.options.jet_smoothing);
  EXPECT_EQ(a.preprocess_seconds, b.preprocess_seconds);
  EXPECT_EQ(a.points, b.points);
  ASSERT_EQ(a.has_umbrellas, b.has_umbrellas);
  if (!a.has_umbrellas) return;
  EXPECT_EQ(a.umbrellas.first_umbrella, b.umbrellas.first_umbrella);
  EXPECT_EQ(a.umbrellas.umbrella_count, b.umbrellas.umbrella_count);
  EXPECT_EQ(a.umbrellas.flags, b.umbrellas.flags);
  EXPECT_EQ(a.umbrellas.normals, b.umbrellas.normals);
  EXPECT_EQ(a.umbrellas.ring_begin, b.umbrellas.ring_begin);
  EXPECT_EQ(a.umbrellas.owner, b.umbrellas.owner);
  EXPECT_EQ(a.umbrellas.ring, b.umbrellas.ring);
  EXPECT_EQ(a.umbrellas.open, b.umbrellas.open);
  EXPECT_EQ(a.smoothed, b.smoothed);
}

// The pyramid as denoised before its umbrellas were built: two rounds, every point moved a little.
Snapshot MakeSmoothedPyramid() {
  Snapshot s = MakePyramid();
  s.options.jet_smoothing = 2;
  for (const Eigen::Vector3d& p : s.points) s.smoothed.push_back(p + Eigen::Vector3d(0, 0, 0.01));
  return s;
}

// Replaces the header of `bytes` by a valid one for `version` and the payload that follows.
void Reheader(std::vector<char>* bytes, std::uint32_t version) {
  unsigned char* b = reinterpret_cast<unsigned char*>(bytes->data());
  std::memcpy(b + 8, &version, 4);
  const std::uint64_t payload = bytes->size() - 40;
  std::memcpy(b + 16, &payload, 8);
  const std::uint32_t payload_crc = Crc32c(b + 40, payload);
  std::memcpy(b + 24, &payload_crc, 4);
  const std::uint32_t header_crc = Crc32c(b, 32);
  std::memcpy(b + 32, &header_crc, 4);
}

ErrorCode ReadCode(const std::string& path, std::string* message = nullptr) {
  try {
    ReadSnapshot(path);
  } catch (const Error& e) {
    if (message) *message = e.what();
    return e.code();
  }
  ADD_FAILURE() << path << " was read without error";
  return ErrorCode::kInternal;
}

TEST(Crc32cTest, MatchesTheStandardCheckValueAndContinues) {
  const std::string check = "123456789";
  EXPECT_EQ(Crc32c(check.data(), check.size()), 0xE3069283u);  // RFC 3720 check value
  // Long input crosses the 8-byte fast path; splitting anywhere gives the same CRC.
  std::string big;
  for (int i = 0; i < 1000; ++i) big.push_back(static_cast<char>(i * 37 + 11));
  const std::uint32_t whole = Crc32c(big.data(), big.size());
  for (std::size_t cut : {0u, 1u, 7u, 8u, 9u, 500u, 999u, 1000u}) {
    EXPECT_EQ(Crc32c(big.data() + cut, big.size() - cut, Crc32c(big.data(), cut)), whole) << cut;
  }
}

TEST(SnapshotTest, RoundTripWithUmbrellas) {
  const std::string path = TempPath("roundtrip.snap");
  const Snapshot s = MakePyramid();
  WriteSnapshot(path, s);
  ExpectEqual(ReadSnapshot(path), s);
  EXPECT_TRUE(TempFilesBeside(path).empty()) << "the temporary file must be renamed away";
  std::remove(path.c_str());
}

TEST(SnapshotTest, RoundTripWithSmoothedPositions) {
  const std::string path = TempPath("smoothed.snap");
  const Snapshot s = MakeSmoothedPyramid();
  WriteSnapshot(path, s);
  ExpectEqual(ReadSnapshot(path), s);
  std::remove(path.c_str());
}

// Files of version 1, before jet smoothing: no jet_smoothing field after gamma and no smoothed
// positions after the umbrellas. They read as jet_smoothing 0.
TEST(SnapshotTest, ReadsVersion1Files) {
  const std::string path = TempPath("version1.snap");
  const Snapshot s = MakePyramid();
  WriteSnapshot(path, s);
  std::vector<char> bytes = ReadBytes(path);
  // Payload: name length (8), name, k (4), omega, omega_t, phi, gamma (4 × 8), jet_smoothing (4).
  const std::size_t jet_at = 40 + 8 + s.name.size() + 4 + 4 * 8;
  std::int32_t jet = -1;
  std::memcpy(&jet, bytes.data() + jet_at, 4);
  ASSERT_EQ(jet, 0);
  bytes.erase(bytes.begin() + jet_at, bytes.begin() + jet_at + 4);
  // The smoothed positions' element count, 0, ends the payload.
  ASSERT_EQ(std::count(bytes.end() - 8, bytes.end(), 0), 8);
  bytes.resize(bytes.size() - 8);
  Reheader(&bytes, 1);
  WriteBytes(path, bytes);
  ExpectEqual(ReadSnapshot(path), s);
  // And a version this build does not know is refused, naming it.
  Reheader(&bytes, 3);
  WriteBytes(path, bytes);
  std::string message;
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("unsupported snapshot version 3"), std::string::npos) << message;
  std::remove(path.c_str());
}

TEST(SnapshotTest, RoundTripPointsOnlyAndOverwrite) {
  const std::string path = TempPath("points.snap");
  WriteSnapshot(path, MakePyramid());
  Snapshot s;
  s.name = "cloud";
  for (int i = 0; i < 1000; ++i) s.points.emplace_back(i * 0.5, -i, 1e300 / (i + 1));
  WriteSnapshot(path, s);  // replaces the first file atomically
  const Snapshot back = ReadSnapshot(path);
  ExpectEqual(back, s);
  EXPECT_FALSE(back.has_umbrellas);
  EXPECT_EQ(back.umbrellas.num_points(), 0u);
  std::remove(path.c_str());
}

TEST(SnapshotTest, TemporaryNamesAreFreshAndNeverFollowed) {
  // A symlink under the old fixed temporary name redirects nothing: the names are fresh.
  const std::string path = TempPath("planted.snap"), victim = TempPath("victim");
  WriteBytes(victim, {'k', 'e', 'e', 'p'});
  ASSERT_EQ(::symlink(victim.c_str(), (path + ".tmp").c_str()), 0);
  WriteSnapshot(path, MakePyramid());
  WriteSnapshot(path, MakePyramid());
  ExpectEqual(ReadSnapshot(path), MakePyramid());
  EXPECT_EQ(ReadBytes(victim), (std::vector<char>{'k', 'e', 'e', 'p'}));
  EXPECT_TRUE(TempFilesBeside(path).empty());
  std::remove((path + ".tmp").c_str());
  std::remove(path.c_str());
  std::remove(victim.c_str());
}

TEST(SnapshotTest, TemporaryNamesAreRecognisedAndNothingElse) {
  EXPECT_EQ(SnapshotTempPath("/d/a.snap", "0123456789abcdef"), "/d/a.snap.0123456789abcdef.tmp");
  for (const char* ours :
       {"a.snap.0123456789abcdef.tmp", "x.y.snap.ffffffffffffffff.tmp", "a.snap.tmp"}) {
    EXPECT_TRUE(IsSnapshotTempName(ours, ".snap")) << ours;
  }
  for (const char* foreign :
       {"notes.tmp", ".snap.tmp", ".snap.0123456789abcdef.tmp", "a.snap.0123456789ABCDEF.tmp",
        "a.snap.0123456789abcde.tmp", "a.snap.backup.tmp", "a.snap", "a.snap.tmpx",
        "a.snapx.0123456789abcdef.tmp", "a.0123456789abcdef.tmp"}) {
    EXPECT_FALSE(IsSnapshotTempName(foreign, ".snap")) << foreign;
  }
}

TEST(SnapshotTest, FailedWritesReportTheCodeTheirErrnoCallsFor) {
  EXPECT_EQ(ErrorCodeForErrno(ENOSPC), ErrorCode::kResourceExhausted);
  EXPECT_EQ(ErrorCodeForErrno(EDQUOT), ErrorCode::kResourceExhausted);
  EXPECT_EQ(ErrorCodeForErrno(EROFS), ErrorCode::kFailedPrecondition);
  EXPECT_EQ(ErrorCodeForErrno(EACCES), ErrorCode::kFailedPrecondition);
  EXPECT_EQ(ErrorCodeForErrno(ENOENT), ErrorCode::kNotFound);
  EXPECT_EQ(ErrorCodeForErrno(EIO), ErrorCode::kUnavailable);
  // A missing directory: kNotFound naming the temporary file.
  try {
    WriteSnapshot(TempPath("no-such-dir") + "/x.snap", MakePyramid());
    ADD_FAILURE() << "written into a missing directory";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kNotFound);
    EXPECT_NE(std::string(e.what()).find("cannot create " + TempPath("no-such-dir") + "/x.snap."),
              std::string::npos)
        << e.what();
  }
  // A directory where the file should be: the rename fails, no temporary file is left.
  const std::string dir = TempPath("a-directory.snap");
  ::mkdir(dir.c_str(), 0700);
  ::mkdir((dir + "/inside").c_str(), 0700);
  try {
    WriteSnapshot(dir, MakePyramid());
    ADD_FAILURE() << "renamed over a non-empty directory";
  } catch (const Error& e) {
    EXPECT_NE(e.code(), ErrorCode::kInternal) << e.what();
    EXPECT_NE(std::string(e.what()).find("cannot rename"), std::string::npos) << e.what();
  }
  EXPECT_TRUE(TempFilesBeside(dir).empty());
  ::rmdir((dir + "/inside").c_str());
  ::rmdir(dir.c_str());
}

TEST(SnapshotTest, AFifoUnderTheNameIsDataLossNotAHang) {
  const std::string path = TempPath("fifo.snap");
  ASSERT_EQ(::mkfifo(path.c_str(), 0600), 0);
  EXPECT_EQ(ReadCode(path), ErrorCode::kDataLoss);
  std::remove(path.c_str());
}

TEST(SnapshotTest, MissingFileIsNotFound) {
  EXPECT_EQ(ReadCode(TempPath("never-written.snap")), ErrorCode::kNotFound);
  try {
    WriteSnapshot(TempPath("no-such-dir") + "/x.snap", MakePyramid());
    ADD_FAILURE() << "writing into a missing directory succeeded";
  } catch (const Error& e) {
    EXPECT_EQ(e.code(), ErrorCode::kNotFound);
  }
}

TEST(SnapshotTest, EveryTruncationIsDataLoss) {
  const std::string path = TempPath("trunc.snap");
  WriteSnapshot(path, MakePyramid());
  const std::vector<char> bytes = ReadBytes(path);
  ASSERT_GT(bytes.size(), 40u);
  const std::string cut = TempPath("trunc-cut.snap");
  for (std::size_t len = 0; len < bytes.size(); ++len) {
    WriteBytes(cut, std::vector<char>(bytes.begin(), bytes.begin() + len));
    std::string message;
    EXPECT_EQ(ReadCode(cut, &message), ErrorCode::kDataLoss) << "length " << len;
    EXPECT_NE(message.find(cut), std::string::npos) << message;
  }
  std::vector<char> longer = bytes;
  longer.push_back('x');
  WriteBytes(cut, longer);
  EXPECT_EQ(ReadCode(cut), ErrorCode::kDataLoss) << "trailing byte";
  std::remove(path.c_str());
  std::remove(cut.c_str());
}

TEST(SnapshotTest, EverySingleBitFlipIsDataLoss) {
  const std::string path = TempPath("flip.snap");
  WriteSnapshot(path, MakePyramid());
  const std::vector<char> bytes = ReadBytes(path);
  const std::string flipped = TempPath("flip-bad.snap");
  for (std::size_t i = 0; i < bytes.size(); ++i) {
    // Every byte is covered: the header by its CRC (the bytes after it must be zero), the payload
    // by the payload CRC, so every single flip must be caught.
    // All bits of the header; one bit per payload byte (rotating) keeps the test fast.
    for (int bit = 0; bit < 8; ++bit) {
      if (i >= 40 && bit != static_cast<int>(i % 8)) continue;
      std::vector<char> bad = bytes;
      bad[i] = static_cast<char>(bad[i] ^ (1 << bit));
      WriteBytes(flipped, bad);
      EXPECT_EQ(ReadCode(flipped), ErrorCode::kDataLoss) << "byte " << i << " bit " << bit;
    }
  }
  std::remove(path.c_str());
  std::remove(flipped.c_str());
}

TEST(SnapshotTest, InconsistentContentsAreRejectedDespiteAValidChecksum) {
  const std::string path = TempPath("inconsistent.snap");
  Snapshot s = MakePyramid();
  s.umbrellas.ring[3] = 99;  // names no point
  WriteSnapshot(path, s);
  std::string message;
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("ring slot 3"), std::string::npos) << message;

  s = MakePyramid();
  s.umbrellas.ring_begin[3] = 8;  // does not span the ring array
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path), ErrorCode::kDataLoss);

  s = MakePyramid();
  s.umbrellas.owner[2] = 4;  // point 0's second umbrella claims another owner
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("umbrella 2 listed for point 0 is owned by 4"), std::string::npos)
      << message;

  s = MakePyramid();
  s.umbrellas.ring_begin[1] = 0xffffffffu;  // wraps past 2^32 - 1: not increasing after all
  s.umbrellas.ring_begin[2] = 1;
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("fewer than 2 ring slots"), std::string::npos) << message;

  s = MakeSmoothedPyramid();
  s.smoothed.pop_back();  // fewer smoothed positions than points
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("4 smoothed positions for 5 points"), std::string::npos) << message;

  s = MakePyramid();
  s.smoothed = s.points;  // smoothed positions without jet smoothing
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path), ErrorCode::kDataLoss);

  s = MakeSmoothedPyramid();
  s.smoothed[1].x() = std::nan("");
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("smoothed position 1"), std::string::npos) << message;

  s = MakePyramid();
  s.options.jet_smoothing = 99;
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path), ErrorCode::kDataLoss);

  s = MakePyramid();
  s.points[2].y() = std::nan("");
  WriteSnapshot(path, s);
  EXPECT_EQ(ReadCode(path, &message), ErrorCode::kDataLoss);
  EXPECT_NE(message.find("point 2"), std::string::npos) << message;
  std::remove(path.c_str());
}

}  // namespace
}  // namespace ptsil
