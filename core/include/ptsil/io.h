#pragma once

#include <array>
#include <cstdint>
#include <istream>
#include <ostream>
#include <string>
#include <vector>

#include "ptsil/cloud.h"

namespace ptsil {

/// File formats ptsil reads. For meshes (PLY with faces, OFF) the vertices are the cloud.
enum class CloudFormat { kAuto, kPly, kXyz, kOff };

/// Reads the points of a PLY (ascii, binary_little_endian, binary_big_endian; x y z as any PLY
/// scalar type; other properties and elements skipped), XYZ text (3 or more numeric columns per
/// line, '#' comments and blank lines skipped) or OFF (vertices only) file. kAuto picks the format
/// from the magic line ("ply", "OFF"/"COFF"/"NOFF"...) and otherwise from the extension.
/// Throws Error(kNotFound) for a missing or unreadable file or a directory, and
/// Error(kInvalidArgument) for anything malformed, truncated, empty, with wrong counts or NaN/Inf
/// coordinates; the message names the file and the line (text) or byte offset (binary) and what
/// was expected there.
///
/// Details: lines are numbered from 1, byte offsets from 0, vertices/points from 0 (the point id).
/// Text lines may end in LF or CRLF. PLY: one element instance per line in ascii; the elements
/// after `vertex` are not read. XYZ (.xyz .txt .pts .asc .csv): columns split by whitespace or
/// commas, columns after the third are ignored, lines starting with "//" are comments too, and a
/// first line holding a single integer is a point count (PTS) that the file must match. OFF:
/// [ST][C][N][4][n]OFF headers, counts on the keyword line or the next, the first 3 numbers of
/// each vertex line (divided by the 4th for 4OFF). More than 2^32 - 1 points is
/// Error(kResourceExhausted); a read failure of the underlying device is Error(kDataLoss).
/// Memory: the points plus a buffer of about 1 MiB.
Points ReadPointCloud(const std::string& path, CloudFormat format = CloudFormat::kAuto);

/// Same as ReadPointCloud, from a stream; `name` is used in error messages.
Points ReadPointCloud(std::istream& in, const std::string& name, CloudFormat format);

/// One extra per-vertex property for WritePly, stored as the named PLY scalar type.
struct PlyProperty {
  enum class Type { kUChar, kInt, kUInt, kFloat, kDouble };
  std::string name;
  Type type = Type::kFloat;
  std::vector<double> values;  // one per point
};

/// Writes a binary little-endian PLY: vertex x y z (float, or double when `double_coords`), then
/// the extra properties in order, then an optional face element (list uchar int vertex_indices).
/// Throws Error(kInvalidArgument) if a property has the wrong length or a face index is out of
/// range (all checks: the PlyWriteOptions overload), and Error(kNotFound) if the file cannot be
/// created.
void WritePly(const std::string& path, const Points& points,
              const std::vector<PlyProperty>& properties = {},
              const std::vector<std::array<PointId, 3>>& faces = {}, bool double_coords = false);

/// How WritePly encodes the file.
struct PlyWriteOptions {
  bool double_coords = false;  // x y z as double (exact) instead of float
  bool ascii = false;  // ascii instead of binary little-endian: ~2-3x larger and slower to read
};

/// WritePly with options. Integer properties (uchar, int, uint) must hold integers within their
/// type's range and coordinates must be finite (and within float range for float coordinates),
/// else Error(kInvalidArgument) naming the property and point. A failed write (disk full) is
/// Error(kDataLoss) and removes the partial file.
void WritePly(const std::string& path, const Points& points,
              const std::vector<PlyProperty>& properties,
              const std::vector<std::array<PointId, 3>>& faces, const PlyWriteOptions& options);

/// WritePly to a stream; `name` is used in error messages. Nothing is written when the arguments
/// are invalid; a stream failure is Error(kDataLoss).
void WritePly(std::ostream& out, const std::string& name, const Points& points,
              const std::vector<PlyProperty>& properties,
              const std::vector<std::array<PointId, 3>>& faces, const PlyWriteOptions& options);

/// The whole contents of the file at `path` (certificates, keys, token files). Throws
/// Error(kInvalidArgument) "cannot read <what> <path>: <reason>" when it cannot be read.
std::string ReadWholeFile(const std::string& path, const std::string& what);

}  // namespace ptsil
